//! Isotropic, feature-preserving remeshing (Botsch & Kobbelt 2004, as in
//! pmp-library's uniform remeshing): split long edges, collapse short ones,
//! flip toward valence 6, relax tangentially, and repeat.
//!
//! Features are kept exactly: feature edges (patch boundaries, or dihedral
//! angles above a threshold, plus open boundaries) are never flipped or
//! collapsed across; vertices on a feature curve only slide along it and are
//! projected back onto the *input* polyline of that curve; corners (feature
//! vertices with other than two feature edges, or where the curve turns
//! sharply) never move. Every other vertex is projected back onto the input
//! faces of its own patch, so faces keep their patch and lie on it. Where a
//! patch's vertices lie on an exact plane, sphere, cylinder or cone (a B-rep
//! face), the projection goes on to that surface (`primitive_snap`).
//!
//! The mutable structure is a half-edge mesh private to this file: halfedges
//! come in pairs (`h`, `h ^ 1`, edge `h / 2`), deleted elements are flagged
//! and compacted once at the end, and all per-element data lives in flat
//! vectors, so one operation costs no allocation.

mod features;
mod halfedge;
mod operations;
mod reference;
mod sizing;
mod smoothing;

use features::*;
use halfedge::*;
use operations::*;
use reference::*;
use sizing::*;

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::DVec3;

use rayon::prelude::*;

use super::patches::{Members, patch_members};
use super::primitive_snap::{exact_primitive, project_onto_all};
use super::quadric_fit::Shape;
use super::sliver_patches::{MergedSliver, merge_sliver_patches};
use super::{EdgeKind, Topology, TriMesh, classify_edges};
use crate::spatial::{SegmentProjector, TriangleProjector};

/// "No element" marker for halfedge, face and curve indices.
pub(super) const NONE: u32 = u32::MAX;

/// Upper bound on the vertices visited around one vertex; a walk that gets
/// longer means a corrupt structure, and stopping beats looping forever.
pub(super) const MAX_VALENCE: usize = 4096;

/// Default of [`RemeshOptions::curvature_angle`], degrees: half the
/// default feature angle, so no remeshed edge on a curved patch turns far
/// enough to look like a crease.
pub const DEFAULT_CURVATURE_ANGLE: f64 = 15.0;

/// Settings of [`remesh`].
#[derive(Clone, Debug, PartialEq)]
pub struct RemeshOptions {
    /// Target edge length, model units. Edges longer than 4/3 of it are
    /// split and shorter than 4/5 of it are collapsed (Botsch & Kobbelt's
    /// bounds, which leave the mean edge close to the target).
    pub target_edge: f64,
    /// Outer iterations of split / collapse / flip / relax; 10 is what
    /// pmp-library uses and suffices even from edges 100x too long.
    pub iterations: usize,
    /// Tangential relaxation sweeps per iteration.
    pub relaxation_steps: usize,
    /// Dihedral angle (degrees) above which an edge is a feature edge when
    /// the mesh has no patch ids (with patch ids their boundaries are used).
    pub feature_angle: f64,
    /// A feature vertex with two feature edges becomes a fixed corner when
    /// its curve turns by more than this angle (degrees) there, so that
    /// sliding along the curve never cuts a designed corner off.
    pub corner_angle: f64,
    /// Largest angle (degrees) one edge may turn through on a curved patch
    /// or feature curve: edges get shorter than the target where the input
    /// curvature is high, so small holes and fillets stay round and no new
    /// edge becomes sharp enough to look like a feature (default 15, half
    /// the default feature angle).
    pub curvature_angle: f64,
    /// Largest chordal deviation (model units) of an edge from a curved
    /// input surface; 0 disables this bound (default).
    pub max_deviation: f64,
    /// Shortest edge the curvature bounds may ask for, as a fraction of
    /// the target (default 1/20), so tiny features cannot explode the count.
    pub min_edge_fraction: f64,
    /// How fast the edge length may grow with distance from a curved region
    /// (default 0.5: a length-h region blends into the target within
    /// 2 (target - h)), which keeps the transition triangles well shaped.
    pub gradation: f64,
    /// Quality pass: vertices of faces with a smaller angle (degrees) are
    /// moved to raise their worst angle; 0 disables it (default 35).
    pub quality_angle: f64,
    /// Patches narrower than this (model units, `2 area / perimeter`) are
    /// merged into a neighbour first ([`merge_sliver_patches`]); 0 (the
    /// default) keeps every patch.
    pub sliver_width: f64,
    /// Patches whose input vertices lie on a plane, sphere, cylinder or cone
    /// (RMS distance up to this, model units) are remeshed onto that surface
    /// rather than onto their triangles, which are only its chords; their
    /// feature curves go onto the intersection of those surfaces. 0 (the
    /// default) projects onto the input triangles everywhere.
    pub primitive_tolerance: f64,
    /// Give up (with [`RemeshError::TooManyVertices`]) when splitting would
    /// create more vertices than this (default 5 million, about 2 GB).
    pub max_vertices: usize,
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            target_edge: 1.0,
            iterations: 10,
            relaxation_steps: 5,
            feature_angle: 30.0,
            corner_angle: 30.0,
            curvature_angle: DEFAULT_CURVATURE_ANGLE,
            max_deviation: 0.0,
            min_edge_fraction: 0.05,
            gradation: 0.5,
            quality_angle: 35.0,
            max_vertices: 5_000_000,
            sliver_width: 0.0,
            primitive_tolerance: 0.0,
        }
    }
}

/// What [`remesh`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RemeshStats {
    /// Outer iterations run.
    pub iterations: usize,
    /// Edge splits.
    pub splits: usize,
    /// Edge collapses.
    pub collapses: usize,
    /// Edge flips (valence and Delaunay passes together).
    pub flips: usize,
    /// Feature edges of the input (patch boundaries or sharp, plus boundary edges).
    pub feature_edges: usize,
    /// Feature curves: chains of feature edges between corners, or closed loops.
    pub feature_curves: usize,
    /// Fixed corner vertices.
    pub corners: usize,
    /// Sliver patches merged into a neighbour before remeshing.
    pub merged_slivers: Vec<MergedSliver>,
    /// Curved patch regions remeshed onto an exact sphere, cylinder or cone
    /// (see [`RemeshOptions::primitive_tolerance`]).
    pub primitive_patches: usize,
}

/// A remeshed surface with what was done to it.
#[derive(Clone, Debug)]
pub struct Remeshed {
    /// The new mesh; it has patch ids exactly when the input had them.
    pub mesh: TriMesh,
    /// Operation counts.
    pub stats: RemeshStats,
}

/// Why a mesh cannot be remeshed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RemeshError {
    /// The target edge length is not a positive finite number.
    #[error("the target edge length {0} is not a positive finite length")]
    BadTarget(f64),
    /// The mesh has no faces.
    #[error("the mesh has no faces")]
    Empty,
    /// A face index is out of range or a face repeats a vertex.
    #[error("face {0} has a repeated or out-of-range vertex index")]
    BadFace(usize),
    /// Some edges have more than two faces.
    #[error("{0} edges have more than two faces; remeshing needs a manifold surface")]
    NonManifoldEdges(usize),
    /// Some vertices join surface sheets that share no edge.
    #[error(
        "{0} vertices are non-manifold (several fans of faces meet there); \
         remeshing needs a manifold surface"
    )]
    NonManifoldVertices(usize),
    /// Neighbouring faces disagree about orientation.
    #[error("{0} edges are inconsistently oriented; re-orient the mesh first")]
    InconsistentOrientation(usize),
    /// Splitting needed more vertices than allowed.
    #[error(
        "remeshing needed more than {0} vertices; choose a longer target edge \
         (or a larger sigma)"
    )]
    TooManyVertices(usize),
}

/// Remeshes `mesh` to near-equilateral triangles with edges close to
/// `options.target_edge` (shorter where curvature asks for it), keeping its
/// feature edges, corners, patches and topology (see the module docs).
///
/// The mesh must be manifold and consistently oriented (as after
/// [`crate::mesh::validate`]); degenerate faces should be removed first.
pub fn remesh(mesh: &TriMesh, options: &RemeshOptions) -> Result<Remeshed, RemeshError> {
    let target = options.target_edge;
    if !(target.is_finite() && target > 0.0) {
        return Err(RemeshError::BadTarget(target));
    }
    if mesh.faces.is_empty() {
        return Err(RemeshError::Empty);
    }
    let nv = mesh.positions.len();
    if let Some(f) = mesh
        .faces
        .iter()
        .position(|&[a, b, c]| a == b || b == c || c == a || a.max(b).max(c) as usize >= nv)
    {
        return Err(RemeshError::BadFace(f));
    }
    let topo = Topology::new(mesh);
    let merged_input;
    let mut sliver = vec![false; mesh.faces.len()];
    let mut merged_slivers = Vec::new();
    let mesh = match &mesh.patches {
        Some(before) if options.sliver_width > 0.0 => {
            let mut m = mesh.clone();
            merged_slivers = merge_sliver_patches(&mut m, &topo, options.sliver_width);
            for (s, id) in sliver.iter_mut().zip(before) {
                *s = merged_slivers.iter().any(|g| g.patch == *id);
            }
            merged_input = m;
            &merged_input
        }
        _ => mesh,
    };
    if !topo.is_manifold() {
        return Err(RemeshError::NonManifoldEdges(
            topo.non_manifold_edges().len(),
        ));
    }
    if !topo.is_consistently_oriented() {
        return Err(RemeshError::InconsistentOrientation(
            topo.inconsistent_edges().len(),
        ));
    }
    let features = find_features(mesh, &topo, options)?;
    let rule = SizeRule {
        target,
        min: (options.min_edge_fraction * target).clamp(0.0, target),
        angle: options.curvature_angle.to_radians(),
        max_deviation: options.max_deviation.max(0.0),
    };
    let sizes = input_sizes(mesh, &topo, &features, &sliver, &rule);
    // A chord's sag is far below half a target edge; a longer move onto a
    // primitive means the fit is not the surface there.
    let reference = build_reference(
        mesh,
        &topo,
        &features,
        &sizes,
        options.primitive_tolerance.max(0.0),
        0.5 * target,
    );
    let primitive_patches = reference
        .patch_shape
        .iter()
        .flatten()
        .filter(|s| is_curved(s))
        .count();
    let mut m = HalfEdgeMesh::build(mesh, &topo)?;

    // Vertex kinds and targets from the input features.
    for (f, &l) in features.face_label.iter().enumerate() {
        m.label[f] = l;
        for &v in &mesh.faces[f] {
            m.target[v as usize] = l;
        }
    }
    for (e, &c) in features.edge_curve.iter().enumerate() {
        m.curve[e] = c;
        if c != NONE {
            for v in topo.edge(e) {
                if !features.corner[v as usize] {
                    m.kind[v as usize] = Kind::Curve;
                    m.target[v as usize] = c;
                }
            }
        }
    }
    m.raw.copy_from_slice(&sizes.vertex);
    m.size.copy_from_slice(&sizes.vertex);
    let mut corners = 0;
    for v in 0..nv as u32 {
        if m.vh[v as usize] == NONE {
            continue;
        }
        let boundary = m.is_boundary_v(v);
        m.ideal[v as usize] = if boundary { 4 } else { 6 };
        if features.corner[v as usize] {
            m.kind[v as usize] = Kind::Corner;
            corners += 1;
            // About one triangle per 60 degrees of angle around the corner.
            let p = m.pos[v as usize];
            let mut sum = 0.0;
            for h in m.outgoing(v) {
                if !m.is_boundary_h(h) {
                    let a = m.pos[m.to[h as usize] as usize];
                    let b = m.pos[m.to[m.next[h as usize] as usize] as usize];
                    sum += angle_at(p, a, b);
                }
            }
            let triangles = (sum / (std::f64::consts::PI / 3.0)).round().max(1.0);
            m.ideal[v as usize] = (triangles as u8).saturating_add(u8::from(boundary)).max(3);
        }
    }

    let mut r = Remesher {
        m,
        reference,
        gradation: options.gradation.max(0.0),
        min_edge: rule.min,
        stats: RemeshStats {
            feature_edges: features.num_feature_edges,
            feature_curves: features.num_curves,
            corners,
            merged_slivers,
            primitive_patches,
            ..RemeshStats::default()
        },
        stack: Vec::with_capacity(64),
        heap: BinaryHeap::new(),
        max_vertices: options.max_vertices,
        exhausted: false,
    };
    // Delaunay flips on the input first: on planar patches they turn fans of
    // needles into the best triangles those vertices allow, so the splits
    // that follow cut fewer, shorter edges.
    r.delaunay_flips();
    for i in 0..options.iterations {
        // The primitives take over for the last iterations, which even out
        // the triangles the move onto them squeezed (next to a hole's rim).
        if i + SNAPPED_ITERATIONS == options.iterations {
            r.snap_to_primitives();
        }
        r.grade();
        r.split_long_edges();
        if r.exhausted {
            return Err(RemeshError::TooManyVertices(options.max_vertices));
        }
        r.grade();
        r.collapse_short_edges();
        r.equalize_valences();
        r.relax(options.relaxation_steps);
        // The first iteration on raw input deletes most of what it creates.
        r.m.compact();
        r.stats.iterations += 1;
    }
    if !r.reference.snap {
        r.snap_to_primitives();
    }
    // Finishing: Delaunay flips lift the slivers valence flips leave behind
    // and relaxation evens out what the flips changed ...
    for _ in 0..3 {
        r.delaunay_flips();
        r.relax(options.relaxation_steps);
    }
    // ... then the angle pass moves the vertices of the last poor faces. It
    // slides vertices, which can bunch curve vertices up, and relaxation may
    // have stretched edges, so it alternates with the split / collapse
    // bounds a few times and has the last word.
    for _ in 0..3 {
        r.grade();
        r.split_long_edges();
        if r.exhausted {
            return Err(RemeshError::TooManyVertices(options.max_vertices));
        }
        r.collapse_short_edges();
        r.delaunay_flips();
        if options.quality_angle > 0.0 {
            let threshold = options.quality_angle.to_radians();
            for _ in 0..10 {
                let moved = r.improve_angles(threshold);
                r.delaunay_flips();
                if moved == 0 {
                    break;
                }
            }
        }
    }

    let (positions, faces, labels) = r.m.to_faces();
    let patches = mesh.patches.as_ref().map(|_| {
        labels
            .iter()
            .map(|&l| features.label_ids[l as usize])
            .collect()
    });
    Ok(Remeshed {
        mesh: TriMesh {
            positions,
            faces,
            patches,
        },
        stats: r.stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{box_mesh, icosphere};

    #[test]
    fn sphere_remesh_keeps_topology_and_radius() {
        // Fine input facets: remeshed vertices lie on them, within their
        // sagitta (under 1e-3) of the sphere.
        let mesh = icosphere(4, 1.0);
        let out = remesh(
            &mesh,
            &RemeshOptions {
                target_edge: 0.15,
                ..RemeshOptions::default()
            },
        )
        .unwrap();
        let topo = Topology::new(&out.mesh);
        assert!(topo.is_closed() && topo.is_manifold() && topo.is_consistently_oriented());
        assert_eq!(topo.genus(), Some(0));
        assert!(out.mesh.num_faces() < mesh.num_faces());
        for p in &out.mesh.positions {
            assert!((p.length() - 1.0).abs() < 1e-3, "{}", p.length());
        }
        let worst = (0..out.mesh.num_faces())
            .map(|f| {
                let [a, b, c] = out.mesh.triangle(f);
                min_angle(a, b, c)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(worst.to_degrees() > 30.0, "{}", worst.to_degrees());
    }

    #[test]
    fn box_keeps_corners() {
        let mesh = box_mesh(DVec3::ZERO, DVec3::new(2.0, 1.0, 1.0), 1);
        let out = remesh(
            &mesh,
            &RemeshOptions {
                target_edge: 0.2,
                ..RemeshOptions::default()
            },
        )
        .unwrap();
        assert_eq!(out.stats.corners, 8);
        for c in &mesh.positions {
            assert!(out.mesh.positions.iter().any(|p| p == c));
        }
        let topo = Topology::new(&out.mesh);
        assert_eq!(topo.genus(), Some(0));
    }
}
