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
const NONE: u32 = u32::MAX;

/// Upper bound on the vertices visited around one vertex; a walk that gets
/// longer means a corrupt structure, and stopping beats looping forever.
const MAX_VALENCE: usize = 4096;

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

/// Classification of a vertex, fixed at creation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// Inside a patch: moves in its tangent plane, projected onto its patch.
    Smooth,
    /// On a feature curve: slides along it, projected onto that curve.
    Curve,
    /// Fixed.
    Corner,
}

/// The half-edge mesh being remeshed.
struct HalfEdgeMesh {
    pos: Vec<DVec3>,
    /// One outgoing halfedge (a boundary one if the vertex is on the boundary), NONE once deleted.
    vh: Vec<u32>,
    kind: Vec<Kind>,
    /// Smooth: dense patch label; Curve: curve id; Corner: unused.
    target: Vec<u32>,
    /// Ideal valence (6 inside, 4 on the boundary, from the angle sum at corners).
    ideal: Vec<u8>,
    /// Edge length the input asks for at the vertex (curvature bounds).
    raw: Vec<f64>,
    /// `raw` after grading: the local target edge length.
    size: Vec<f64>,
    to: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
    /// Face of a halfedge, NONE for a boundary halfedge.
    hf: Vec<u32>,
    /// Curve id of a feature edge, NONE for a smooth edge.
    curve: Vec<u32>,
    edel: Vec<bool>,
    fh: Vec<u32>,
    label: Vec<u32>,
    fdel: Vec<bool>,
}

/// Outgoing halfedges of a vertex, rotating with `next(opposite(h))`.
struct Outgoing<'a> {
    m: &'a HalfEdgeMesh,
    start: u32,
    cur: u32,
    left: usize,
}

impl Iterator for Outgoing<'_> {
    type Item = u32;
    #[inline]
    fn next(&mut self) -> Option<u32> {
        if self.left == 0 || self.cur == NONE {
            return None;
        }
        let h = self.cur;
        let n = self.m.next[(h ^ 1) as usize];
        self.cur = if n == self.start { NONE } else { n };
        self.left -= 1;
        Some(h)
    }
}

/// Twice the signed area vector of a triangle.
#[inline]
fn cross3(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a)
}

/// Angle at `a` in triangle (a, b, c), radians (0 for a degenerate corner).
#[inline]
fn angle_at(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (u, v) = (b - a, c - a);
    u.cross(v).length().atan2(u.dot(v))
}

/// Smallest angle of triangle (a, b, c), radians.
#[inline]
fn min_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    angle_at(a, b, c)
        .min(angle_at(b, c, a))
        .min(angle_at(c, a, b))
}

impl HalfEdgeMesh {
    #[inline]
    fn tail(&self, h: u32) -> u32 {
        self.to[(h ^ 1) as usize]
    }

    #[inline]
    fn is_boundary_h(&self, h: u32) -> bool {
        self.hf[h as usize] == NONE
    }

    #[inline]
    fn is_boundary_e(&self, e: u32) -> bool {
        self.hf[(2 * e) as usize] == NONE || self.hf[(2 * e + 1) as usize] == NONE
    }

    #[inline]
    fn is_boundary_v(&self, v: u32) -> bool {
        let h = self.vh[v as usize];
        h != NONE && self.hf[h as usize] == NONE
    }

    #[inline]
    fn is_feature_e(&self, e: u32) -> bool {
        self.curve[e as usize] != NONE
    }

    #[inline]
    fn outgoing(&self, v: u32) -> Outgoing<'_> {
        let start = self.vh[v as usize];
        Outgoing {
            m: self,
            start,
            cur: start,
            left: MAX_VALENCE,
        }
    }

    fn valence(&self, v: u32) -> usize {
        self.outgoing(v).count()
    }

    fn find_halfedge(&self, a: u32, b: u32) -> Option<u32> {
        self.outgoing(a).find(|&h| self.to[h as usize] == b)
    }

    #[inline]
    fn set_next(&mut self, h: u32, n: u32) {
        self.next[h as usize] = n;
        self.prev[n as usize] = h;
    }

    /// Makes the vertex's stored halfedge a boundary one when it has any, which
    /// keeps `is_boundary_v` O(1).
    fn adjust_outgoing(&mut self, v: u32) {
        if self.vh[v as usize] == NONE {
            return;
        }
        if let Some(h) = self.outgoing(v).find(|&h| self.is_boundary_h(h)) {
            self.vh[v as usize] = h;
        }
    }

    fn new_edge(&mut self, a: u32, b: u32, curve: u32) -> u32 {
        let h = self.to.len() as u32;
        self.to.extend_from_slice(&[b, a]);
        self.next.extend_from_slice(&[NONE, NONE]);
        self.prev.extend_from_slice(&[NONE, NONE]);
        self.hf.extend_from_slice(&[NONE, NONE]);
        self.curve.push(curve);
        self.edel.push(false);
        h
    }

    fn new_face(&mut self, label: u32) -> u32 {
        self.fh.push(NONE);
        self.label.push(label);
        self.fdel.push(false);
        (self.fh.len() - 1) as u32
    }

    fn new_vertex(&mut self, p: DVec3, kind: Kind, target: u32, ideal: u8, raw: f64) -> u32 {
        self.pos.push(p);
        self.vh.push(NONE);
        self.kind.push(kind);
        self.target.push(target);
        self.ideal.push(ideal);
        self.raw.push(raw);
        self.size.push(raw);
        (self.pos.len() - 1) as u32
    }

    /// Builds the structure from a manifold, consistently oriented face list.
    fn build(mesh: &TriMesh, topo: &Topology) -> Result<Self, RemeshError> {
        let nv = mesh.positions.len();
        let ne = topo.num_edges();
        let mut m = HalfEdgeMesh {
            pos: mesh.positions.clone(),
            vh: vec![NONE; nv],
            kind: vec![Kind::Smooth; nv],
            target: vec![0; nv],
            ideal: vec![6; nv],
            raw: vec![0.0; nv],
            size: vec![0.0; nv],
            to: Vec::with_capacity(2 * ne),
            next: vec![NONE; 2 * ne],
            prev: vec![NONE; 2 * ne],
            hf: vec![NONE; 2 * ne],
            curve: vec![NONE; ne],
            edel: vec![false; ne],
            fh: Vec::with_capacity(mesh.faces.len()),
            label: vec![0; mesh.faces.len()],
            fdel: vec![false; mesh.faces.len()],
        };
        for &[a, b] in topo.edges() {
            m.to.extend_from_slice(&[b, a]);
        }
        for (f, tri) in mesh.faces.iter().enumerate() {
            let edges = topo.face_edges(f);
            let mut hs = [0u32; 3];
            for i in 0..3 {
                let e = edges[i];
                let from = tri[i];
                let h = if topo.edge(e as usize)[0] == from {
                    2 * e
                } else {
                    2 * e + 1
                };
                if m.hf[h as usize] != NONE {
                    return Err(RemeshError::InconsistentOrientation(
                        topo.inconsistent_edges().len().max(1),
                    ));
                }
                m.hf[h as usize] = f as u32;
                hs[i] = h;
                m.vh[from as usize] = h;
            }
            for i in 0..3 {
                m.set_next(hs[i], hs[(i + 1) % 3]);
            }
            m.fh.push(hs[0]);
        }
        // Boundary halfedges: the one leaving the end of a boundary halfedge is
        // the next one along the boundary loop; a vertex with two of them
        // joins two fans and cannot be represented.
        let mut bnd_out = vec![NONE; nv];
        let mut bad_vertices = 0usize;
        for h in 0..(2 * ne) as u32 {
            if m.hf[h as usize] == NONE {
                let v = m.tail(h) as usize;
                if bnd_out[v] != NONE {
                    bad_vertices += 1;
                }
                bnd_out[v] = h;
            }
        }
        if bad_vertices > 0 {
            return Err(RemeshError::NonManifoldVertices(bad_vertices));
        }
        for h in 0..(2 * ne) as u32 {
            if m.hf[h as usize] == NONE {
                let w = m.to[h as usize] as usize;
                let n = bnd_out[w];
                if n == NONE {
                    return Err(RemeshError::NonManifoldVertices(1));
                }
                m.set_next(h, n);
                let v = m.tail(h) as usize;
                m.vh[v] = h;
            }
        }
        // A vertex whose rotation does not reach all its edges joins fans
        // that touch only there (e.g. two cones tip to tip).
        let bad = (0..nv as u32)
            .filter(|&v| {
                m.vh[v as usize] != NONE && m.valence(v) != topo.vertex_neighbors(v as usize).len()
            })
            .count();
        if bad > 0 {
            return Err(RemeshError::NonManifoldVertices(bad));
        }
        Ok(m)
    }

    fn num_edges(&self) -> u32 {
        (self.to.len() / 2) as u32
    }

    #[inline]
    fn edge_length(&self, e: u32) -> f64 {
        let h = 2 * e;
        self.pos[self.to[h as usize] as usize]
            .distance(self.pos[self.to[(h + 1) as usize] as usize])
    }

    /// Area-weighted vertex normal (unit; zero if all faces are degenerate).
    fn vertex_normal(&self, v: u32) -> DVec3 {
        let p = self.pos[v as usize];
        let mut n = DVec3::ZERO;
        for h in self.outgoing(v) {
            if self.hf[h as usize] != NONE {
                let a = self.pos[self.to[h as usize] as usize];
                let b = self.pos[self.to[self.next[h as usize] as usize] as usize];
                n += cross3(p, a, b);
            }
        }
        n.normalize_or_zero()
    }

    /// Splits edge `e` at `p`, the new vertex having `kind` / `target`
    /// (pmp-library's `SurfaceMesh::split(Edge, Vertex)` for triangles).
    fn split(&mut self, e: u32, p: DVec3, kind: Kind, target: u32, raw: f64) -> u32 {
        let ideal = if self.is_boundary_e(e) { 4 } else { 6 };
        let h0 = 2 * e;
        let o0 = h0 + 1;
        let v2 = self.to[o0 as usize];
        let mean = 0.5 * (self.size[v2 as usize] + self.size[self.to[h0 as usize] as usize]);
        let v = self.new_vertex(p, kind, target, ideal, raw);
        self.size[v as usize] = raw.min(mean);
        let e1 = self.new_edge(v, v2, self.curve[e as usize]);
        let t1 = e1 + 1;
        let f0 = self.hf[h0 as usize];
        let f3 = self.hf[o0 as usize];
        self.vh[v as usize] = h0;
        self.to[o0 as usize] = v;

        if f0 != NONE {
            let h1 = self.next[h0 as usize];
            let h2 = self.next[h1 as usize];
            let v1 = self.to[h1 as usize];
            let e0 = self.new_edge(v, v1, NONE);
            let t0 = e0 + 1;
            let f1 = self.new_face(self.label[f0 as usize]);
            self.fh[f0 as usize] = h0;
            self.fh[f1 as usize] = h2;
            self.hf[h1 as usize] = f0;
            self.hf[t0 as usize] = f0;
            self.hf[h0 as usize] = f0;
            self.hf[h2 as usize] = f1;
            self.hf[t1 as usize] = f1;
            self.hf[e0 as usize] = f1;
            self.set_next(h0, h1);
            self.set_next(h1, t0);
            self.set_next(t0, h0);
            self.set_next(e0, h2);
            self.set_next(h2, t1);
            self.set_next(t1, e0);
        } else {
            let p0 = self.prev[h0 as usize];
            self.set_next(p0, t1);
            self.set_next(t1, h0);
        }

        if f3 != NONE {
            let o1 = self.next[o0 as usize];
            let o2 = self.next[o1 as usize];
            let v3 = self.to[o1 as usize];
            let e2 = self.new_edge(v, v3, NONE);
            let t2 = e2 + 1;
            let f2 = self.new_face(self.label[f3 as usize]);
            self.fh[f2 as usize] = o1;
            self.fh[f3 as usize] = o0;
            self.hf[o1 as usize] = f2;
            self.hf[t2 as usize] = f2;
            self.hf[e1 as usize] = f2;
            self.hf[o2 as usize] = f3;
            self.hf[o0 as usize] = f3;
            self.hf[e2 as usize] = f3;
            self.set_next(e1, o1);
            self.set_next(o1, t2);
            self.set_next(t2, e1);
            self.set_next(o0, e2);
            self.set_next(e2, o2);
            self.set_next(o2, o0);
        } else {
            let n0 = self.next[o0 as usize];
            self.set_next(e1, n0);
            self.set_next(o0, e1);
            self.vh[v as usize] = e1;
        }

        if self.vh[v2 as usize] == h0 {
            self.vh[v2 as usize] = t1;
        }
        v
    }

    /// pmp-library's link condition: collapsing `h` (its start into its end)
    /// keeps the mesh a manifold of the same topology.
    fn is_collapse_topologically_ok(&self, h: u32) -> bool {
        let o = h ^ 1;
        let v0 = self.to[o as usize];
        let v1 = self.to[h as usize];
        let mut vl = NONE;
        let mut vr = NONE;
        if !self.is_boundary_h(h) {
            let h1 = self.next[h as usize];
            let h2 = self.next[h1 as usize];
            vl = self.to[h1 as usize];
            if self.is_boundary_h(h1 ^ 1) && self.is_boundary_h(h2 ^ 1) {
                return false;
            }
            // A valence-3 neighbour would be left with two edges.
            if self.valence(vl) <= 3 {
                return false;
            }
        }
        if !self.is_boundary_h(o) {
            let o1 = self.next[o as usize];
            let o2 = self.next[o1 as usize];
            vr = self.to[o1 as usize];
            if self.is_boundary_h(o1 ^ 1) && self.is_boundary_h(o2 ^ 1) {
                return false;
            }
            if self.valence(vr) <= 3 {
                return false;
            }
        }
        if vl == vr {
            return false;
        }
        if self.is_boundary_v(v0)
            && self.is_boundary_v(v1)
            && !self.is_boundary_h(h)
            && !self.is_boundary_h(o)
        {
            return false;
        }
        for g in self.outgoing(v0) {
            let w = self.to[g as usize];
            if w != v1 && w != vl && w != vr && self.find_halfedge(w, v1).is_some() {
                return false;
            }
        }
        true
    }

    /// Collapses `h`: its start vertex is removed, its end vertex stays where
    /// it is (pmp-library's `collapse`). A feature flag on a removed edge moves
    /// to the edge it merges with, so no feature edge is lost.
    fn collapse(&mut self, h: u32) {
        let h0 = h;
        let h1 = self.prev[h0 as usize];
        let o0 = h0 ^ 1;
        let o1 = self.next[o0 as usize];
        self.remove_edge(h0);
        if self.next[self.next[h1 as usize] as usize] == h1 {
            self.remove_loop(h1);
        }
        if self.next[self.next[o1 as usize] as usize] == o1 {
            self.remove_loop(o1);
        }
    }

    fn remove_edge(&mut self, h: u32) {
        let hn = self.next[h as usize];
        let hp = self.prev[h as usize];
        let o = h ^ 1;
        let on = self.next[o as usize];
        let op = self.prev[o as usize];
        let fh = self.hf[h as usize];
        let fo = self.hf[o as usize];
        let vh = self.to[h as usize];
        let vo = self.to[o as usize];
        // Every halfedge arriving at `vo` now arrives at `vh`.
        let mut g = self.vh[vo as usize];
        let start = g;
        for _ in 0..MAX_VALENCE {
            self.to[(g ^ 1) as usize] = vh;
            g = self.next[(g ^ 1) as usize];
            if g == start {
                break;
            }
        }
        self.set_next(hp, hn);
        self.set_next(op, on);
        if fh != NONE {
            self.fh[fh as usize] = hn;
        }
        if fo != NONE {
            self.fh[fo as usize] = on;
        }
        if self.vh[vh as usize] == o {
            self.vh[vh as usize] = hn;
        }
        self.adjust_outgoing(vh);
        self.vh[vo as usize] = NONE;
        self.edel[(h / 2) as usize] = true;
    }

    fn remove_loop(&mut self, h: u32) {
        let h0 = h;
        let h1 = self.next[h0 as usize];
        let o0 = h0 ^ 1;
        let o1 = h1 ^ 1;
        let v0 = self.to[h0 as usize];
        let v1 = self.to[h1 as usize];
        let fh = self.hf[h0 as usize];
        let fo = self.hf[o0 as usize];
        let (e_removed, e_kept) = ((h0 / 2) as usize, (h1 / 2) as usize);
        if self.curve[e_kept] == NONE {
            self.curve[e_kept] = self.curve[e_removed];
        }
        let on = self.next[o0 as usize];
        let op = self.prev[o0 as usize];
        self.set_next(h1, on);
        self.set_next(op, h1);
        self.hf[h1 as usize] = fo;
        self.vh[v0 as usize] = h1;
        self.adjust_outgoing(v0);
        self.vh[v1 as usize] = o1;
        self.adjust_outgoing(v1);
        if fo != NONE && self.fh[fo as usize] == o0 {
            self.fh[fo as usize] = h1;
        }
        if fh != NONE {
            self.fdel[fh as usize] = true;
        }
        self.edel[e_removed] = true;
    }

    /// pmp-library's flip test: interior edge whose flipped diagonal is new.
    fn is_flip_topologically_ok(&self, e: u32) -> bool {
        if self.is_boundary_e(e) {
            return false;
        }
        let h0 = 2 * e;
        let h1 = h0 + 1;
        let v0 = self.to[self.next[h0 as usize] as usize];
        let v1 = self.to[self.next[h1 as usize] as usize];
        v0 != v1 && self.find_halfedge(v0, v1).is_none()
    }

    fn flip(&mut self, e: u32) {
        let a0 = 2 * e;
        let b0 = a0 + 1;
        let a1 = self.next[a0 as usize];
        let a2 = self.next[a1 as usize];
        let b1 = self.next[b0 as usize];
        let b2 = self.next[b1 as usize];
        let va0 = self.to[a0 as usize];
        let va1 = self.to[a1 as usize];
        let vb0 = self.to[b0 as usize];
        let vb1 = self.to[b1 as usize];
        let fa = self.hf[a0 as usize];
        let fb = self.hf[b0 as usize];
        self.to[a0 as usize] = va1;
        self.to[b0 as usize] = vb1;
        self.set_next(a0, a2);
        self.set_next(a2, b1);
        self.set_next(b1, a0);
        self.set_next(b0, b2);
        self.set_next(b2, a1);
        self.set_next(a1, b0);
        self.hf[a1 as usize] = fb;
        self.hf[b1 as usize] = fa;
        self.fh[fa as usize] = a0;
        self.fh[fb as usize] = b0;
        if self.vh[va0 as usize] == b0 {
            self.vh[va0 as usize] = a1;
        }
        if self.vh[vb0 as usize] == a0 {
            self.vh[vb0 as usize] = b1;
        }
    }

    /// Drops deleted elements and renumbers the rest (order kept), so
    /// later sweeps do not walk the debris of the first iteration, which on
    /// raw input deletes most of what it creates.
    // In-place compaction reads slot `v` and writes slot `n <= v` of the same
    // vectors, which index loops say more plainly than iterators.
    #[allow(clippy::needless_range_loop)]
    fn compact(&mut self) {
        let mut vmap = vec![NONE; self.pos.len()];
        let mut nv = 0usize;
        for v in 0..self.pos.len() {
            if self.vh[v] != NONE {
                vmap[v] = nv as u32;
                self.pos[nv] = self.pos[v];
                self.vh[nv] = self.vh[v];
                self.kind[nv] = self.kind[v];
                self.target[nv] = self.target[v];
                self.ideal[nv] = self.ideal[v];
                self.raw[nv] = self.raw[v];
                self.size[nv] = self.size[v];
                nv += 1;
            }
        }
        let mut fmap = vec![NONE; self.fh.len()];
        let mut nf = 0usize;
        for f in 0..self.fh.len() {
            if !self.fdel[f] {
                fmap[f] = nf as u32;
                self.fh[nf] = self.fh[f];
                self.label[nf] = self.label[f];
                nf += 1;
            }
        }
        let ne_old = self.edel.len();
        let mut emap = vec![NONE; ne_old];
        let mut ne = 0usize;
        for (slot, &deleted) in emap.iter_mut().zip(&self.edel) {
            if !deleted {
                *slot = ne as u32;
                ne += 1;
            }
        }
        let hmap = |h: u32| -> u32 {
            if h == NONE {
                NONE
            } else {
                2 * emap[(h / 2) as usize] + (h & 1)
            }
        };
        for e in 0..ne_old {
            let n = emap[e];
            if n == NONE {
                continue;
            }
            for side in 0..2u32 {
                let (old, new) = ((2 * e as u32 + side) as usize, (2 * n + side) as usize);
                self.to[new] = vmap[self.to[old] as usize];
                self.next[new] = hmap(self.next[old]);
                self.prev[new] = hmap(self.prev[old]);
                self.hf[new] = match self.hf[old] {
                    NONE => NONE,
                    f => fmap[f as usize],
                };
            }
            self.curve[n as usize] = self.curve[e];
        }
        for v in 0..nv {
            self.vh[v] = hmap(self.vh[v]);
        }
        for f in 0..nf {
            self.fh[f] = hmap(self.fh[f]);
        }
        self.vh.truncate(nv);
        self.pos.truncate(nv);
        self.kind.truncate(nv);
        self.target.truncate(nv);
        self.ideal.truncate(nv);
        self.raw.truncate(nv);
        self.size.truncate(nv);
        self.fh.truncate(nf);
        self.label.truncate(nf);
        self.fdel.clear();
        self.fdel.resize(nf, false);
        self.to.truncate(2 * ne);
        self.next.truncate(2 * ne);
        self.prev.truncate(2 * ne);
        self.hf.truncate(2 * ne);
        self.curve.truncate(ne);
        self.edel.clear();
        self.edel.resize(ne, false);
    }

    /// Live faces as vertex triples with their labels, vertices renumbered.
    fn to_faces(&self) -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<u32>) {
        let mut index = vec![NONE; self.pos.len()];
        let mut positions = Vec::new();
        for (v, &h) in self.vh.iter().enumerate() {
            if h != NONE {
                index[v] = positions.len() as u32;
                positions.push(self.pos[v]);
            }
        }
        let mut faces = Vec::new();
        let mut labels = Vec::new();
        for (f, &h) in self.fh.iter().enumerate() {
            if self.fdel[f] {
                continue;
            }
            let h1 = self.next[h as usize];
            let h2 = self.next[h1 as usize];
            faces.push([
                index[self.to[h2 as usize] as usize],
                index[self.to[h as usize] as usize],
                index[self.to[h1 as usize] as usize],
            ]);
            labels.push(self.label[f]);
        }
        (positions, faces, labels)
    }
}

/// The input surface the remeshed vertices are projected back onto.
struct Reference {
    /// Triangles of each dense patch label.
    patches: Vec<TriangleProjector>,
    /// Edge length asked for on each triangle of `patches`.
    patch_size: Vec<Vec<f64>>,
    /// Segments of each feature curve.
    curves: Vec<SegmentProjector>,
    /// Edge length asked for on each segment of `curves`.
    curve_size: Vec<Vec<f64>>,
    /// The exact primitive of each dense patch label, if it has one.
    patch_shape: Vec<Option<Shape>>,
    /// The primitives of the patches that meet at each curve (those that have one).
    curve_shapes: Vec<Vec<Shape>>,
    /// How far a point may be from a primitive and count as on it (model units).
    primitive_tolerance: f64,
    /// Longest move from the input triangles onto each label's primitive
    /// (model units); a longer one means the primitive is not the surface
    /// there.
    patch_snap: Vec<f64>,
    /// The same for each curve: the largest of its labels'.
    curve_snap: Vec<f64>,
    /// Whether projections go on to the primitives yet: the iterations work on
    /// the input triangles, where every split midpoint has a nearby
    /// projection, and the primitives take over once the mesh is fine.
    snap: bool,
}

impl Reference {
    /// `p` projected onto label `label`: onto its primitive when it has one
    /// and snapping is on, else onto the input point `q` nearest to `p`. The
    /// primitive is projected onto directly, not through `q`: points outside
    /// a convex chord polygon near one of its corners all have that corner as
    /// their nearest point, and would bunch up there.
    fn onto_patch(&self, label: usize, p: DVec3, q: DVec3) -> DVec3 {
        if !self.snap {
            return q;
        }
        self.patch_shape[label]
            .filter(is_curved)
            .and_then(|s| s.closest_point(p))
            .filter(|r| r.distance(q) <= self.patch_snap[label])
            .unwrap_or(q)
    }

    /// `p` projected onto curve `curve`: onto the intersection of its
    /// patches' primitives when one of them is curved and snapping is on,
    /// else onto the input polyline's point `q` nearest to `p`.
    fn onto_curve(&self, curve: usize, p: DVec3, q: DVec3) -> DVec3 {
        let shapes = &self.curve_shapes[curve];
        if !self.snap || !shapes.iter().any(is_curved) {
            return q;
        }
        project_onto_all(shapes, p, self.primitive_tolerance)
            .filter(|r| r.distance(q) <= self.curve_snap[curve])
            .unwrap_or(q)
    }
}

/// Edge lengths the input asks for: per face, per feature edge, per vertex.
struct InputSizes {
    face: Vec<f64>,
    edge: Vec<f64>,
    vertex: Vec<f64>,
}

/// The edge-length bounds for a curvature `kappa` (1 / model units).
struct SizeRule {
    target: f64,
    min: f64,
    angle: f64,
    max_deviation: f64,
}

impl SizeRule {
    fn size(&self, kappa: f64) -> f64 {
        let mut h = self.target;
        if kappa > 0.0 && kappa.is_finite() {
            // An edge of length h on radius 1/kappa turns by h * kappa ...
            h = h.min(self.angle / kappa);
            // ... and its chord leaves the arc by h^2 kappa / 8.
            if self.max_deviation > 0.0 {
                h = h.min((8.0 * self.max_deviation / kappa).sqrt());
            }
        }
        h.max(self.min)
    }
}

/// Curvature-bounded edge lengths of the input. A patch's curvature across
/// a smooth edge is its dihedral angle over the distance between the two
/// faces' far corners measured across the edge (their heights over it),
/// which is right for the needle strips of raw cylinder and cone
/// tessellations; a curve's is its turning angle over the mean adjacent
/// segment length. Feature edges do not count for the patch curvature: a
/// crease is not a small radius.
fn input_sizes(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    sliver: &[bool],
    rule: &SizeRule,
) -> InputSizes {
    let nf = mesh.faces.len();
    let mut kappa = vec![0.0f64; nf];
    for e in 0..topo.num_edges() {
        if features.edge_curve[e] != NONE {
            continue;
        }
        let [f, g] = topo.edge_faces(e) else {
            continue;
        };
        let (f, g) = (*f as usize, *g as usize);
        let (nf_, ng) = (mesh.face_cross(f), mesh.face_cross(g));
        let [a, b] = topo.edge(e);
        let len = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
        if len <= 0.0 {
            continue;
        }
        let theta = nf_.cross(ng).length().atan2(nf_.dot(ng));
        // The fold between a merged sliver strip and the patch it joined is
        // a crease at the remesher's resolution, not a radius to resolve.
        if sliver[f] || sliver[g] {
            continue;
        }
        let across = 0.5 * (nf_.length() + ng.length()) / len;
        if across > 0.0 && theta > 0.0 {
            let k = theta / across;
            kappa[f] = kappa[f].max(k);
            kappa[g] = kappa[g].max(k);
        }
    }
    let face: Vec<f64> = kappa.iter().map(|&k| rule.size(k)).collect();
    let nv = mesh.positions.len();
    let mut vertex = vec![rule.target; nv];
    for (f, tri) in mesh.faces.iter().enumerate() {
        for &v in tri {
            vertex[v as usize] = vertex[v as usize].min(face[f]);
        }
    }
    // Curve curvature at each non-corner vertex with two feature edges.
    let mut curve_size = vec![rule.target; nv];
    for (v, slot) in curve_size.iter_mut().enumerate() {
        if features.corner[v] {
            continue;
        }
        let p = mesh.positions[v];
        let mut ends = [DVec3::ZERO; 2];
        let mut k = 0;
        for &w in topo.vertex_neighbors(v) {
            if let Some(e) = topo.find_edge(v as u32, w)
                && features.edge_curve[e] != NONE
            {
                if k < 2 {
                    ends[k] = mesh.positions[w as usize];
                }
                k += 1;
            }
        }
        if k == 2 {
            let (d1, d2) = (p - ends[0], ends[1] - p);
            let turn = d1.cross(d2).length().atan2(d1.dot(d2));
            let mean = 0.5 * (d1.length() + d2.length());
            if mean > 0.0 {
                *slot = rule.size(turn / mean);
            }
        }
    }
    let mut edge = vec![rule.target; topo.num_edges()];
    for (e, slot) in edge.iter_mut().enumerate() {
        if features.edge_curve[e] == NONE {
            continue;
        }
        let [a, b] = topo.edge(e);
        let mut h = curve_size[a as usize].min(curve_size[b as usize]);
        for &f in topo.edge_faces(e) {
            h = h.min(face[f as usize]);
        }
        *slot = h;
        for v in [a, b] {
            vertex[v as usize] = vertex[v as usize].min(h);
        }
    }
    InputSizes { face, edge, vertex }
}

/// Everything known about the input's features.
struct Features {
    /// Curve id per input edge (NONE: not a feature).
    edge_curve: Vec<u32>,
    /// Whether each input vertex is a fixed corner.
    corner: Vec<bool>,
    /// Dense patch label per input face.
    face_label: Vec<u32>,
    /// Patch id of each dense label (the input's ids, or region numbers).
    label_ids: Vec<u32>,
    num_curves: usize,
    num_feature_edges: usize,
}

/// Dense labels: the patch ids when present, else the regions bounded by
/// feature edges, so every smooth vertex has one surface to project onto.
fn face_labels(mesh: &TriMesh, topo: &Topology, feature: &[bool]) -> (Vec<u32>, Vec<u32>) {
    let nf = mesh.faces.len();
    if let Some(p) = mesh.patches.as_deref().filter(|p| p.len() == nf) {
        let mut ids: Vec<u32> = p.to_vec();
        ids.sort_unstable();
        ids.dedup();
        let labels = p
            .iter()
            .map(|id| ids.binary_search(id).map_or(0, |i| i as u32))
            .collect();
        return (labels, ids);
    }
    let mut label = vec![NONE; nf];
    let mut next = 0u32;
    let mut queue = Vec::new();
    for seed in 0..nf {
        if label[seed] != NONE {
            continue;
        }
        label[seed] = next;
        queue.clear();
        queue.push(seed as u32);
        while let Some(f) = queue.pop() {
            for e in topo.face_edges(f as usize) {
                if feature[e as usize] {
                    continue;
                }
                if let Some(g) = topo.opposite_face(e as usize, f)
                    && label[g as usize] == NONE
                {
                    label[g as usize] = next;
                    queue.push(g);
                }
            }
        }
        next += 1;
    }
    let ids = (0..next).collect();
    (label, ids)
}

/// Finds feature edges, corners and curves of the input.
fn find_features(
    mesh: &TriMesh,
    topo: &Topology,
    options: &RemeshOptions,
) -> Result<Features, RemeshError> {
    let kinds = classify_edges(mesh, topo, options.feature_angle);
    let nm = kinds
        .iter()
        .filter(|&&k| k == EdgeKind::NonManifold)
        .count();
    if nm > 0 {
        return Err(RemeshError::NonManifoldEdges(nm));
    }
    let feature: Vec<bool> = kinds
        .iter()
        .map(|&k| matches!(k, EdgeKind::Feature | EdgeKind::Boundary))
        .collect();
    let nv = mesh.positions.len();
    // Feature edges per vertex, and for degree-2 vertices their two ends.
    let mut degree = vec![0u32; nv];
    let mut ends = vec![[NONE; 2]; nv];
    for (e, _) in feature.iter().enumerate().filter(|(_, f)| **f) {
        let [a, b] = topo.edge(e);
        for (v, w) in [(a, b), (b, a)] {
            let d = degree[v as usize] as usize;
            if d < 2 {
                ends[v as usize][d] = w;
            }
            degree[v as usize] += 1;
        }
    }
    let cos_corner = options.corner_angle.to_radians().cos();
    let corner: Vec<bool> = (0..nv)
        .map(|v| match degree[v] {
            0 => false,
            2 => {
                let p = mesh.positions[v];
                let [a, b] = ends[v];
                let d1 = (p - mesh.positions[a as usize]).normalize_or_zero();
                let d2 = (mesh.positions[b as usize] - p).normalize_or_zero();
                d1.dot(d2) < cos_corner
            }
            _ => true,
        })
        .collect();
    // Curves: walk feature edges through non-corner vertices.
    let mut edge_curve = vec![NONE; topo.num_edges()];
    let mut num_curves = 0u32;
    let mut stack = Vec::new();
    for start in 0..topo.num_edges() {
        if !feature[start] || edge_curve[start] != NONE {
            continue;
        }
        edge_curve[start] = num_curves;
        stack.clear();
        stack.push(start);
        while let Some(e) = stack.pop() {
            for v in topo.edge(e) {
                if corner[v as usize] {
                    continue;
                }
                for &w in topo.vertex_neighbors(v as usize) {
                    if let Some(g) = topo.find_edge(v, w)
                        && feature[g]
                        && edge_curve[g] == NONE
                    {
                        edge_curve[g] = num_curves;
                        stack.push(g);
                    }
                }
            }
        }
        num_curves += 1;
    }
    let (face_label, label_ids) = face_labels(mesh, topo, &feature);
    Ok(Features {
        edge_curve,
        corner,
        face_label,
        label_ids,
        num_curves: num_curves as usize,
        num_feature_edges: feature.iter().filter(|&&f| f).count(),
    })
}

/// Projection index for each patch label and each curve of the input.
fn build_reference(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    sizes: &InputSizes,
    tolerance: f64,
    max_snap: f64,
) -> Reference {
    let np = features.label_ids.len();
    let mut per_patch: Vec<Vec<[DVec3; 3]>> = vec![Vec::new(); np];
    let mut patch_size: Vec<Vec<f64>> = vec![Vec::new(); np];
    for f in 0..mesh.faces.len() {
        let l = features.face_label[f] as usize;
        per_patch[l].push(mesh.triangle(f));
        patch_size[l].push(sizes.face[f]);
    }
    let mut per_curve: Vec<Vec<[DVec3; 2]>> = vec![Vec::new(); features.num_curves];
    let mut curve_size: Vec<Vec<f64>> = vec![Vec::new(); features.num_curves];
    for (e, &c) in features.edge_curve.iter().enumerate() {
        if c != NONE {
            let [a, b] = topo.edge(e);
            per_curve[c as usize].push([mesh.positions[a as usize], mesh.positions[b as usize]]);
            curve_size[c as usize].push(sizes.edge[e]);
        }
    }
    let (patch_shape, curve_labels) = primitives(mesh, topo, features, tolerance);
    // A move onto a primitive may be as long as the input's own chords are
    // from it: a groove tessellated by two chords over 270 degrees is 0.67 of
    // its radius off them, far more than half a target edge.
    let mut patch_snap = vec![max_snap; np];
    for f in 0..mesh.faces.len() {
        let l = features.face_label[f] as usize;
        if let Some(shape) = patch_shape[l].filter(is_curved) {
            let [a, b, c] = mesh.triangle(f);
            let sag = [
                0.5 * (a + b),
                0.5 * (b + c),
                0.5 * (c + a),
                (a + b + c) / 3.0,
            ]
            .into_iter()
            .map(|m| shape.distance(m))
            .fold(0.0, f64::max);
            patch_snap[l] = patch_snap[l].max(SNAP_SLACK * sag);
        }
    }
    let curve_snap = curve_labels
        .iter()
        .map(|ls| {
            ls.iter()
                .map(|&l| patch_snap[l as usize])
                .fold(max_snap, f64::max)
        })
        .collect();
    let curve_shapes = curve_labels
        .iter()
        .map(|ls| ls.iter().filter_map(|&l| patch_shape[l as usize]).collect())
        .collect();
    Reference {
        patches: per_patch.into_iter().map(TriangleProjector::new).collect(),
        patch_size,
        curves: per_curve.into_iter().map(SegmentProjector::new).collect(),
        curve_size,
        patch_shape,
        curve_shapes,
        primitive_tolerance: tolerance,
        patch_snap,
        curve_snap,
        snap: false,
    }
}

/// Whether snapping onto `shape` can move a point of its chords: the input
/// triangles of a plane already lie on it, and the lines where planes meet
/// are their input polylines.
fn is_curved(shape: &Shape) -> bool {
    !matches!(shape, Shape::Plane { .. })
}

/// A move onto a primitive may exceed the input chords' largest distance
/// from it by this factor: a split midpoint or relaxed vertex lies on the
/// chords, not only at the points the sag was measured at.
const SNAP_SLACK: f64 = 1.25;

/// The exact primitive of each dense label (none when `tolerance` is 0), and
/// for each curve the (at most two) labels with a primitive along it.
fn primitives(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    tolerance: f64,
) -> (Vec<Option<Shape>>, Vec<Vec<u32>>) {
    let np = features.label_ids.len();
    if tolerance <= 0.0 {
        return (vec![None; np], vec![Vec::new(); features.num_curves]);
    }
    let members: Vec<(u32, Members)> = patch_members(mesh, &features.face_label)
        .into_iter()
        .collect();
    let found: Vec<(u32, Option<Shape>)> = members
        .par_iter()
        .map(|(l, (faces, vertices))| (*l, exact_primitive(mesh, faces, vertices, tolerance)))
        .collect();
    let mut shapes: Vec<Option<Shape>> = vec![None; np];
    for (l, shape) in found {
        shapes[l as usize] = shape;
    }

    let mut labels: Vec<Vec<u32>> = vec![Vec::new(); features.num_curves];
    for (e, &c) in features.edge_curve.iter().enumerate() {
        if c != NONE {
            for &f in topo.edge_faces(e) {
                let l = features.face_label[f as usize];
                if !labels[c as usize].contains(&l) {
                    labels[c as usize].push(l);
                }
            }
        }
    }
    // A rim between a primitive and a patch without one (free-form, or
    // joined by a merged sliver) goes onto the primitive alone: its input
    // vertices lie on both, and the chord sag it removes dwarfs what it moves
    // off the other patch.
    let curves = labels
        .iter()
        .map(|ls| {
            if ls.len() > 2 {
                return Vec::new();
            }
            ls.iter()
                .copied()
                .filter(|&l| shapes[l as usize].is_some())
                .collect()
        })
        .collect();
    (shapes, curves)
}

/// The remeshing state: the mesh, the reference, bounds, counters, scratch.
struct Remesher {
    m: HalfEdgeMesh,
    reference: Reference,
    gradation: f64,
    /// Shortest edge the size rule asks for; a feature edge between two
    /// corners that is shorter still is collapsed (see `collapse_allowed`).
    min_edge: f64,
    stats: RemeshStats,
    stack: Vec<u32>,
    heap: BinaryHeap<(Reverse<u64>, u32)>,
    /// Vertex budget (live and deleted) and whether splitting hit it.
    max_vertices: usize,
    exhausted: bool,
}

/// Remeshing iterations that run on the primitives (see `snap_to_primitives`);
/// the ones before work on the input triangles.
const SNAPPED_ITERATIONS: usize = 3;

/// How far, in multiples of its own length, a vertex's snap onto a primitive
/// pushes the unmoved vertices around it.
const PUSH_REACH: f64 = 3.0;

/// Split above this multiple of the local target (Botsch & Kobbelt).
const SPLIT_FACTOR: f64 = 4.0 / 3.0;
/// Collapse below this multiple of the local target (Botsch & Kobbelt).
const COLLAPSE_FACTOR: f64 = 4.0 / 5.0;
/// The finishing passes (Delaunay flips, angle improvement) may lengthen an
/// edge up to this multiple of its target, not beyond: a little slack over
/// the split bound buys angle, more would starve the field of vertices.
const FINISH_FACTOR: f64 = 1.5;

impl Remesher {
    /// Where `p` lands when a vertex of `kind` / `target` is projected onto
    /// the input, and the edge length the input asks for there.
    fn project(&mut self, kind: Kind, target: u32, p: DVec3) -> Option<(DVec3, f64)> {
        let t = target as usize;
        match kind {
            Kind::Smooth => self.reference.patches[t]
                .closest(p, &mut self.stack)
                .map(|(i, q)| {
                    (
                        self.reference.onto_patch(t, p, q),
                        self.reference.patch_size[t][i],
                    )
                }),
            Kind::Curve => self.reference.curves[t]
                .closest(p, &mut self.stack)
                .map(|(i, q)| {
                    (
                        self.reference.onto_curve(t, p, q),
                        self.reference.curve_size[t][i],
                    )
                }),
            Kind::Corner => None,
        }
    }

    /// Moves every vertex of a patch with an exact primitive onto it (curve
    /// vertices onto the intersection of their patches' primitives), all at
    /// once: the vertices sit on the primitive's chords, and moving them all
    /// along the primitive's normals maps the chords onto it without folding
    /// the faces between them. The vertices of the patches next to them
    /// that have no curved primitive are pushed along ([`Self::push_neighbours`]).
    /// Projections snap from then on.
    fn snap_to_primitives(&mut self) {
        self.reference.snap = true;
        let old = self.m.pos.clone();
        for v in 0..self.m.pos.len() {
            if self.m.vh[v] == NONE {
                continue;
            }
            let (t, p) = (self.m.target[v] as usize, self.m.pos[v]);
            self.m.pos[v] = match self.m.kind[v] {
                Kind::Smooth => self.reference.onto_patch(t, p, p),
                Kind::Curve => self.reference.onto_curve(t, p, p),
                Kind::Corner => p,
            };
        }
        self.push_neighbours(&old);
    }

    /// Carries the snap's moves (`old`: positions before it) over to the
    /// smooth vertices that did not move, fading out within `PUSH_REACH`
    /// times the move: a rim snapped outward by the chords' sag pushes the
    /// plane's vertices next to it ahead of it, instead of passing them.
    /// Each vertex takes the move of the source that reaches it with the
    /// most left (multi-source Dijkstra on distance / reach), then is
    /// projected onto its patch.
    fn push_neighbours(&mut self, old: &[DVec3]) {
        let n = self.m.pos.len();
        let mut key = vec![f64::INFINITY; n];
        let mut source = vec![NONE; n];
        self.heap.clear();
        for v in 0..n {
            if self.m.vh[v] != NONE && self.m.pos[v] != old[v] {
                key[v] = 0.0;
                source[v] = v as u32;
                self.heap.push((Reverse(0f64.to_bits()), v as u32));
            }
        }
        while let Some((Reverse(bits), v)) = self.heap.pop() {
            let k = f64::from_bits(bits);
            if k > key[v as usize] {
                continue;
            }
            let s = source[v as usize] as usize;
            let reach = PUSH_REACH * self.m.pos[s].distance(old[s]);
            for h in self.m.outgoing(v) {
                let w = self.m.to[h as usize] as usize;
                let cand = k + old[v as usize].distance(old[w]) / reach;
                if cand < 1.0 && cand < key[w] {
                    key[w] = cand;
                    source[w] = s as u32;
                    self.heap.push((Reverse(cand.to_bits()), w as u32));
                }
            }
        }
        for v in 0..n {
            let s = source[v];
            if s == NONE || key[v] == 0.0 || self.m.kind[v] != Kind::Smooth {
                continue;
            }
            let s = s as usize;
            let p = old[v] + (self.m.pos[s] - old[s]) * (1.0 - key[v]);
            if let Some((q, raw)) = self.project(Kind::Smooth, self.m.target[v], p)
                && q.is_finite()
            {
                self.m.pos[v] = q;
                self.m.raw[v] = raw;
            }
        }
    }

    /// Local target length of the edge between `a` and `b`.
    #[inline]
    fn target(&self, a: u32, b: u32) -> f64 {
        0.5 * (self.m.size[a as usize] + self.m.size[b as usize])
    }

    /// Grades the size field: no vertex asks for more than its neighbour's
    /// size plus `gradation` times their distance (Dijkstra over the edges),
    /// so short edges near small features blend into the target smoothly.
    fn grade(&mut self) {
        let m = &mut self.m;
        self.heap.clear();
        for v in 0..m.pos.len() {
            if m.vh[v] != NONE {
                m.size[v] = m.raw[v];
                // Positive floats order like their bit patterns.
                self.heap.push((Reverse(m.size[v].to_bits()), v as u32));
            }
        }
        while let Some((Reverse(bits), v)) = self.heap.pop() {
            let s = f64::from_bits(bits);
            if s > m.size[v as usize] {
                continue;
            }
            let p = m.pos[v as usize];
            let mut h = m.vh[v as usize];
            let start = h;
            for _ in 0..MAX_VALENCE {
                let w = m.to[h as usize];
                let cand = s + self.gradation * p.distance(m.pos[w as usize]);
                if cand < m.size[w as usize] {
                    m.size[w as usize] = cand;
                    self.heap.push((Reverse(cand.to_bits()), w));
                }
                h = m.next[(h ^ 1) as usize];
                if h == start {
                    break;
                }
            }
        }
    }

    /// Splits every edge longer than its split bound at its (projected)
    /// midpoint, longest first, until none is. Longest-first bisection
    /// (Rivara) cuts the needles of raw tessellations across instead of
    /// fanning them out, which creates several times fewer vertices than
    /// splitting in edge order, and later collapses have less to undo.
    fn split_long_edges(&mut self) {
        let mut queue: BinaryHeap<(u64, u32)> = BinaryHeap::new();
        for e in 0..self.m.num_edges() {
            if !self.m.edel[e as usize] {
                let len = self.m.edge_length(e);
                if len > SPLIT_FACTOR * self.edge_target(e) {
                    queue.push((len.to_bits(), e));
                }
            }
        }
        while let Some((bits, e)) = queue.pop() {
            let len = self.m.edge_length(e);
            // Entries go stale when a split shortens their edge.
            if self.m.edel[e as usize]
                || len.to_bits() != bits
                || len <= SPLIT_FACTOR * self.edge_target(e)
            {
                continue;
            }
            let h = 2 * e;
            let (a, b) = (self.m.to[(h + 1) as usize], self.m.to[h as usize]);
            let mid = 0.5 * (self.m.pos[a as usize] + self.m.pos[b as usize]);
            let (kind, target) = match self.m.curve[e as usize] {
                NONE => {
                    let f = match self.m.hf[h as usize] {
                        NONE => self.m.hf[(h + 1) as usize],
                        f => f,
                    };
                    (Kind::Smooth, self.m.label[f as usize])
                }
                c => (Kind::Curve, c),
            };
            let fallback = self.target(a, b);
            let (mut p, mut raw) = self.project(kind, target, mid).unwrap_or((mid, fallback));
            // Where the edge is far from its patch (it spans a fold, or a
            // patch thinner than the edge) the projection can land next to an
            // end or off to the side; splitting there would not shorten
            // anything and could repeat forever, so such an edge is split at
            // its midpoint and relaxation projects that later.
            if p.distance(mid) > 0.25 * len {
                (p, raw) = (mid, fallback);
            }
            if self.m.pos.len() >= self.max_vertices {
                self.exhausted = true;
                return;
            }
            let first_new = self.m.num_edges();
            self.m.split(e, p, kind, target, raw);
            self.stats.splits += 1;
            for g in std::iter::once(e).chain(first_new..self.m.num_edges()) {
                let len = self.m.edge_length(g);
                if len > SPLIT_FACTOR * self.edge_target(g) {
                    queue.push((len.to_bits(), g));
                }
            }
        }
    }

    /// Local target length of edge `e`.
    #[inline]
    fn edge_target(&self, e: u32) -> f64 {
        let h = (2 * e) as usize;
        self.target(self.m.to[h], self.m.to[h + 1])
    }

    /// Whether moving vertex `v` to `p` keeps every face around it (except
    /// those containing `skip`) facing the same way and not degenerate.
    fn move_keeps_faces(&self, v: u32, p: DVec3, skip: u32, min_dot: f64) -> bool {
        let old = self.m.pos[v as usize];
        for h in self.m.outgoing(v) {
            if self.m.is_boundary_h(h) {
                continue;
            }
            let a = self.m.to[h as usize];
            let b = self.m.to[self.m.next[h as usize] as usize];
            if a == skip || b == skip {
                continue;
            }
            let (pa, pb) = (self.m.pos[a as usize], self.m.pos[b as usize]);
            let n_old = cross3(old, pa, pb).normalize_or_zero();
            let n_new = cross3(p, pa, pb);
            let len = n_new.length();
            // Degenerate within rounding of the edge lengths involved.
            let scale = (pa - p).length_squared().max((pb - p).length_squared());
            if len <= 1e-10 * scale || n_old.dot(n_new) <= min_dot * len {
                return false;
            }
        }
        true
    }

    /// Feature rules on top of the link condition for collapsing `h`.
    fn collapse_allowed(&self, h: u32) -> bool {
        let v0 = self.m.tail(h);
        let v1 = self.m.to[h as usize];
        let e = h / 2;
        match self.m.kind[v0 as usize] {
            // Two corners joined by a feature edge shorter than any edge the
            // size rule asks for (the end of a merged sliver strip) can only
            // be met by slivers: they become one corner, moving by less than
            // that length.
            Kind::Corner => {
                if !(self.m.is_feature_e(e)
                    && self.m.kind[v1 as usize] == Kind::Corner
                    && self.m.edge_length(e) < self.min_edge)
                {
                    return false;
                }
            }
            // A curve vertex only slides along its curve.
            Kind::Curve => {
                if !self.m.is_feature_e(e) {
                    return false;
                }
            }
            Kind::Smooth => {}
        }
        // Both other edges of an adjacent face feature: collapsing would merge
        // two feature edges (a feature curve of three edges around one face).
        for g in [h, h ^ 1] {
            if self.m.is_boundary_h(g) {
                continue;
            }
            let g1 = self.m.next[g as usize];
            let g2 = self.m.next[g1 as usize];
            if self.m.is_feature_e(g1 / 2) && self.m.is_feature_e(g2 / 2) {
                return false;
            }
        }
        if !self.m.is_collapse_topologically_ok(h) {
            return false;
        }
        let p1 = self.m.pos[v1 as usize];
        if self.m.outgoing(v0).any(|g| {
            let w = self.m.to[g as usize];
            self.m.pos[w as usize].distance(p1) > SPLIT_FACTOR * self.target(v1, w)
        }) {
            return false;
        }
        self.move_keeps_faces(v0, p1, v1, 0.2)
    }

    /// Collapses every edge shorter than its collapse bound whose collapse
    /// is allowed, removing the endpoint of lower valence.
    fn collapse_short_edges(&mut self) {
        for _ in 0..16 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] {
                    continue;
                }
                let h01 = 2 * e;
                let h10 = h01 + 1;
                let v0 = self.m.tail(h01);
                let v1 = self.m.to[h01 as usize];
                if self.m.edge_length(e) >= COLLAPSE_FACTOR * self.target(v0, v1) {
                    continue;
                }
                let ok01 = self.collapse_allowed(h01);
                let ok10 = self.collapse_allowed(h10);
                let h = match (ok01, ok10) {
                    (true, true) => {
                        if self.m.valence(v0) < self.m.valence(v1) {
                            h01
                        } else {
                            h10
                        }
                    }
                    (true, false) => h01,
                    (false, true) => h10,
                    (false, false) => continue,
                };
                self.m.collapse(h);
                self.stats.collapses += 1;
                any = true;
            }
            if !any {
                break;
            }
        }
    }

    /// Whether flipping interior smooth edge `e` is allowed geometrically:
    /// no new face inverted or degenerate, and no sharper fold than before
    /// (beyond 60 degrees) on curved patches.
    fn flip_geometry_ok(&self, e: u32) -> bool {
        let a0 = 2 * e;
        let b0 = a0 + 1;
        let p = self.m.pos[self.m.to[b0 as usize] as usize];
        let q = self.m.pos[self.m.to[a0 as usize] as usize];
        let c = self.m.pos[self.m.to[self.m.next[a0 as usize] as usize] as usize];
        let d = self.m.pos[self.m.to[self.m.next[b0 as usize] as usize] as usize];
        let na = cross3(p, q, c).normalize_or_zero();
        let nb = cross3(q, p, d).normalize_or_zero();
        let n = (na + nb).normalize_or_zero();
        let n1 = cross3(c, p, d);
        let n2 = cross3(d, q, c);
        let scale = (c - d).length_squared();
        let (l1, l2) = (n1.length(), n2.length());
        if l1 <= 1e-10 * scale || l2 <= 1e-10 * scale {
            return false;
        }
        let (n1, n2) = (n1 / l1, n2 / l2);
        if n1.dot(n) <= 0.1 || n2.dot(n) <= 0.1 {
            return false;
        }
        n1.dot(n2) >= na.dot(nb).min(0.5)
    }

    fn flip_allowed(&self, e: u32) -> bool {
        !self.m.is_feature_e(e)
            && self.m.is_flip_topologically_ok(e)
            && {
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let v0 = self.m.to[a0 as usize];
                let v1 = self.m.to[b0 as usize];
                self.m.valence(v0) > 3 && self.m.valence(v1) > 3
            }
            && self.flip_geometry_ok(e)
    }

    /// Flips edges that bring the four vertices' valences closer to ideal.
    fn equalize_valences(&mut self) {
        for _ in 0..32 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] || self.m.is_feature_e(e) || self.m.is_boundary_e(e) {
                    continue;
                }
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let vs = [
                    self.m.to[a0 as usize],
                    self.m.to[b0 as usize],
                    self.m.to[self.m.next[a0 as usize] as usize],
                    self.m.to[self.m.next[b0 as usize] as usize],
                ];
                let dev = |v: u32, delta: i64| {
                    let d = self.m.valence(v) as i64 + delta - i64::from(self.m.ideal[v as usize]);
                    d * d
                };
                let before = dev(vs[0], 0) + dev(vs[1], 0) + dev(vs[2], 0) + dev(vs[3], 0);
                let after = dev(vs[0], -1) + dev(vs[1], -1) + dev(vs[2], 1) + dev(vs[3], 1);
                if after < before && self.flip_allowed(e) {
                    self.m.flip(e);
                    self.stats.flips += 1;
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
    }

    /// Delaunay flips on smooth edges: flip where the two opposite angles
    /// sum to more than pi and the flip raises the pair's smallest angle,
    /// which maximises the smallest angle of a planar triangulation.
    fn delaunay_flips(&mut self) {
        for _ in 0..32 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] || self.m.is_feature_e(e) || self.m.is_boundary_e(e) {
                    continue;
                }
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let p = self.m.pos[self.m.to[b0 as usize] as usize];
                let q = self.m.pos[self.m.to[a0 as usize] as usize];
                let c = self.m.pos[self.m.to[self.m.next[a0 as usize] as usize] as usize];
                let d = self.m.pos[self.m.to[self.m.next[b0 as usize] as usize] as usize];
                let sum = angle_at(c, p, q) + angle_at(d, q, p);
                if sum > std::f64::consts::PI + 1e-9 {
                    // Only when it actually improves the worst angle of the pair,
                    // so curved quads cannot flip back and forth.
                    let before = min_angle(p, q, c).min(min_angle(q, p, d));
                    let after = min_angle(c, p, d).min(min_angle(d, q, c));
                    let (vc, vd) = (
                        self.m.to[self.m.next[a0 as usize] as usize],
                        self.m.to[self.m.next[b0 as usize] as usize],
                    );
                    let short_enough =
                        c.distance(d) <= p.distance(q).max(FINISH_FACTOR * self.target(vc, vd));
                    if after > before && short_enough && self.flip_allowed(e) {
                        self.m.flip(e);
                        self.stats.flips += 1;
                        any = true;
                    }
                }
            }
            if !any {
                break;
            }
        }
    }

    /// Whether `v` at `p` keeps its edges within the finishing bound (or no
    /// longer than they are now).
    fn edges_short_enough(&self, v: u32, p: DVec3) -> bool {
        let old = self.m.pos[v as usize];
        self.m.outgoing(v).all(|h| {
            let w = self.m.to[h as usize];
            let pw = self.m.pos[w as usize];
            p.distance(pw) <= old.distance(pw).max(FINISH_FACTOR * self.target(v, w))
        })
    }

    /// The smallest angle of the faces around `v` if `v` were at `p`.
    fn ring_min_angle(&self, v: u32, p: DVec3) -> f64 {
        let mut worst = std::f64::consts::PI;
        for h in self.m.outgoing(v) {
            if self.m.is_boundary_h(h) {
                continue;
            }
            let a = self.m.pos[self.m.to[h as usize] as usize];
            let b = self.m.pos[self.m.to[self.m.next[h as usize] as usize] as usize];
            worst = worst.min(min_angle(p, a, b));
        }
        worst
    }

    /// Where relaxation would move `v` (before projection), or `None` when it stays.
    fn relaxed_position(&self, v: u32) -> Option<DVec3> {
        let p = self.m.pos[v as usize];
        match self.m.kind[v as usize] {
            Kind::Corner => None,
            Kind::Smooth => {
                let (mut c, mut n) = (DVec3::ZERO, 0usize);
                for h in self.m.outgoing(v) {
                    c += self.m.pos[self.m.to[h as usize] as usize];
                    n += 1;
                }
                if n == 0 || self.m.is_boundary_v(v) {
                    return None;
                }
                let u = c / n as f64 - p;
                let normal = self.m.vertex_normal(v);
                Some(p + (u - normal * normal.dot(u)))
            }
            Kind::Curve => {
                let ([w0, w1], k) = self.curve_neighbours(v);
                if k != 2 {
                    return None;
                }
                let (e0, e1) = (self.m.pos[w0 as usize], self.m.pos[w1 as usize]);
                let t = ((e0 - p).normalize_or_zero() - (e1 - p).normalize_or_zero())
                    .normalize_or_zero();
                // Toward the point that splits the chord in the ratio of the
                // neighbours' targets, i.e. equal edges in target units.
                let (s0, s1) = (self.m.size[w0 as usize], self.m.size[w1 as usize]);
                let u = (e0 * s1 + e1 * s0) / (s0 + s1) - p;
                Some(p + t * t.dot(u))
            }
        }
    }

    /// The far ends of the feature edges at `v` (the first two) and their count.
    fn curve_neighbours(&self, v: u32) -> ([u32; 2], usize) {
        let mut ends = [NONE; 2];
        let mut k = 0;
        for h in self.m.outgoing(v) {
            if self.m.is_feature_e(h / 2) {
                if k < 2 {
                    ends[k] = self.m.to[h as usize];
                }
                k += 1;
            }
        }
        (ends, k)
    }

    /// Moves `v` to the projection of `p` when that folds no face; returns
    /// whether it moved.
    fn try_move(&mut self, v: u32, p: DVec3) -> bool {
        let kind = self.m.kind[v as usize];
        let target = self.m.target[v as usize];
        let Some((q, raw)) = self.project(kind, target, p) else {
            return false;
        };
        if q.is_finite() && self.move_keeps_faces(v, q, NONE, 0.0) {
            self.m.pos[v as usize] = q;
            self.m.raw[v as usize] = raw;
            true
        } else {
            false
        }
    }

    /// Tangential relaxation sweeps: smooth vertices move toward the centroid
    /// of their neighbours within their tangent plane, curve vertices toward
    /// the midpoint of their two curve neighbours along the curve; each is
    /// projected back onto the input and kept only if no face folds.
    fn relax(&mut self, steps: usize) {
        for _ in 0..steps {
            for v in 0..self.m.pos.len() as u32 {
                if self.m.vh[v as usize] == NONE {
                    continue;
                }
                if let Some(p) = self.relaxed_position(v) {
                    self.try_move(v, p);
                }
            }
        }
    }

    /// Raises the smallest angles left: every vertex of a face below
    /// `threshold` (radians) tries the relaxed position and a pattern search
    /// of tangential steps (along its curve, for curve vertices), projected
    /// back onto the input, and keeps whichever raises the smallest angle
    /// of its faces the most. Returns the number of moves.
    fn improve_angles(&mut self, threshold: f64) -> usize {
        let mut moves = 0;
        for v in 0..self.m.pos.len() as u32 {
            if self.m.vh[v as usize] == NONE || self.m.kind[v as usize] == Kind::Corner {
                continue;
            }
            let p = self.m.pos[v as usize];
            let mut best = self.ring_min_angle(v, p);
            if best >= threshold {
                continue;
            }
            let mut scale = 0.0;
            let mut n = 0;
            for h in self.m.outgoing(v) {
                scale += p.distance(self.m.pos[self.m.to[h as usize] as usize]);
                n += 1;
            }
            if n == 0 {
                continue;
            }
            scale /= n as f64;
            // Search directions: the curve tangent, or a tangent-plane basis.
            let mut dirs = [DVec3::ZERO; 8];
            let nd = match self.m.kind[v as usize] {
                Kind::Curve => {
                    let ([w0, w1], k) = self.curve_neighbours(v);
                    if k != 2 {
                        continue;
                    }
                    let t = (self.m.pos[w0 as usize] - self.m.pos[w1 as usize]).normalize_or_zero();
                    dirs[0] = t;
                    dirs[1] = -t;
                    2
                }
                _ => {
                    let normal = self.m.vertex_normal(v);
                    let (t1, t2) = normal.any_orthonormal_pair();
                    let s = std::f64::consts::FRAC_1_SQRT_2;
                    dirs = [
                        t1,
                        -t1,
                        t2,
                        -t2,
                        (t1 + t2) * s,
                        -(t1 + t2) * s,
                        (t1 - t2) * s,
                        -(t1 - t2) * s,
                    ];
                    8
                }
            };
            let mut improved = false;
            if let Some(r) = self.relaxed_position(v)
                && let Some((q, raw)) =
                    self.project(self.m.kind[v as usize], self.m.target[v as usize], r)
            {
                let a = self.ring_min_angle(v, q);
                if a > best
                    && self.edges_short_enough(v, q)
                    && self.move_keeps_faces(v, q, NONE, 0.0)
                {
                    self.m.pos[v as usize] = q;
                    self.m.raw[v as usize] = raw;
                    best = a;
                    improved = true;
                }
            }
            let mut step = 0.2 * scale;
            for _ in 0..5 {
                let cur = self.m.pos[v as usize];
                let mut pick: Option<(DVec3, f64, f64)> = None;
                for d in &dirs[..nd] {
                    let kind = self.m.kind[v as usize];
                    let target = self.m.target[v as usize];
                    let Some((q, raw)) = self.project(kind, target, cur + *d * step) else {
                        continue;
                    };
                    let a = self.ring_min_angle(v, q);
                    if a > pick.map_or(best, |x| x.1)
                        && self.edges_short_enough(v, q)
                        && self.move_keeps_faces(v, q, NONE, 0.0)
                    {
                        pick = Some((q, a, raw));
                    }
                }
                match pick {
                    Some((q, a, raw)) => {
                        self.m.pos[v as usize] = q;
                        self.m.raw[v as usize] = raw;
                        best = a;
                        improved = true;
                    }
                    None => step *= 0.5,
                }
            }
            moves += usize::from(improved);
        }
        moves
    }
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
