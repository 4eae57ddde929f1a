//! Which creases of the input an exact offset keeps (ours).
//!
//! An offset by `t` moves each face plane by `t` along its normal; a crease
//! between faces `f` and `g` then lies at the miter point
//! `m = mid + t (n_f + n_g) / (1 + n_f . n_g)` of its midpoint `mid`, where
//! both moved planes meet. The crease exists in the exact offset only where
//! no other part of the input comes closer to `m` than `|t|`: otherwise the
//! offset of the rest of the surface swallows it. A chamfer narrower than the
//! offset, a slot narrower than twice it, or the tip of a chamfer that
//! tapers to nothing lose their creases there; a mesh that keeps its
//! connectivity has to squeeze their faces to no width, and their dihedral
//! angles turn freely. Why measure it: the dihedral deviation over the kept
//! creases is what the offset could have achieved, and the edges it leaves
//! out say where the input's topology had to change. A crease also counts as
//! swallowed where it only gets shorter: the ends of a box's edges within
//! `|t|` of a corner, offset inward; their faces keep some area there.
//!
//! On an open surface a face's offset can also end short of the miter
//! point: where the offset moves into the crease's wedge (a convex crease
//! offset inward), each face's moved plane reaches the miter point at the
//! foot `m - t n_f`, inside the face by `|t| tan(theta / 2)`; if that foot
//! lies past a free border of the surface, the face's offset stops at the
//! border's offset first and the crease has no room. The ABC nut without its
//! top face, offset inward by 2%: its chamfer runs out to nothing where the
//! top circle touched each hex side, and within 9.6 degrees of those points
//! the hex side's offset plane meets the chamfer's beyond the chamfer's free
//! border (`1 / cos phi < (a - d / sqrt 2) / (a - d)` for apothem `a` and
//! depth `d`). No other part of the input comes near, so only this test sees
//! it.
//!
//! Where the offset moves away from the wedge, each face's moved plane
//! runs from its own offset of the crease, `mid + t n_f`, out to the miter
//! point, and its sheet must be there beside the miter point too: a wall
//! meeting another wall in a concave corner (or bending tighter than the
//! offset, as featuretype's S-shaped step does at +2%) has its moved sheet
//! end where the other wall's begins, so its rim within `|t|` of the corner
//! is no crease of the offset, while the miter point, `|t|` above the top,
//! stays clear of the other wall. The test point is halfway from the miter
//! point to `mid + t n_f`, not `mid + t n_f` itself: a counterbore's floor
//! narrower than the offset has that point within `|t|` of the counterbore's
//! wall, yet its moved floor still reaches the hole's rim.

use super::dihedral::{DeviationSummary, DihedralDeviation};
use super::error::MetricsError;
use super::quality::{AngleQuality, angle_quality_where};
use crate::mesh::{Topology, TriMesh};
use crate::spatial::{SurfaceLocator, closest_point_on_segment};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashSet;

/// Faces within this many edges of a swallowed crease's vertex are the
/// squeezed faces (`faces_beside_swallowed`). Why 1: on the nut at -2% all
/// 186 faces below 10 degrees have a vertex on a swallowed crease (178) or
/// next to one (8); the smallest angle beyond is 13.4.
pub const SQUEEZED_RINGS: usize = 1;

/// A crease whose miter point is closer to the input than this share of
/// `|t|` is swallowed. Why not 1: beside a crease, curved or finely
/// tessellated neighbours come within a few tenths of a percent of `|t|` of
/// the miter point without taking it.
pub const KEPT_CREASE_TOLERANCE: f64 = 0.02;

/// For each of `edges` (indices into `topo`, the topology of `input`),
/// whether the exact offset of `input` by `target` (model units, signed: > 0
/// along the face normals) keeps that crease: its miter point is no closer
/// than `(1 - KEPT_CREASE_TOLERANCE) |target|` to `input`, and where the
/// offset moves into the crease's wedge, neither face's foot of it lies
/// past a free border, and where it moves away, the point of each face's
/// moved plane halfway from the miter point to that face's own offset of
/// the crease's midpoint is as far from `input` (module doc). A boundary or
/// non-manifold edge, a degenerate face, a fold back onto itself
/// (`n_f . n_g` near -1) and a zero `target` count as not kept.
pub fn kept_creases(input: &TriMesh, topo: &Topology, edges: &[u32], target: f64) -> Vec<bool> {
    if target == 0.0 || !target.is_finite() {
        return vec![false; edges.len()];
    }
    let locator = SurfaceLocator::new(input);
    let reach = (1.0 - KEPT_CREASE_TOLERANCE) * target.abs();
    let border_tolerance = BORDER_TOLERANCE * input.major_axis();
    edges
        .par_iter()
        .map(|&e| {
            let e = e as usize;
            let [f, g] = topo.edge_faces(e) else {
                return false;
            };
            let (nf, ng) = (
                input.face_normal(*f as usize),
                input.face_normal(*g as usize),
            );
            let cos = nf.dot(ng);
            if nf == glam::DVec3::ZERO || ng == glam::DVec3::ZERO || cos < -0.99 {
                return false;
            }
            let [a, b] = topo.edge(e);
            let (Some(a), Some(b)) = (
                input.positions.get(a as usize),
                input.positions.get(b as usize),
            ) else {
                return false;
            };
            let mid = 0.5 * (*a + *b);
            let miter = mid + (nf + ng) * (target / (1.0 + cos));
            if !locator.closest(miter).is_some_and(|c| c.distance >= reach) {
                return false;
            }
            [(*f, nf), (*g, ng)].into_iter().all(|(face, n)| {
                let foot = miter - n * target;
                // A foot beyond the crease (away from the face's opposite
                // corner) belongs to a crease the offset moves away from,
                // whose moved planes always reach the miter point.
                let inside = opposite_corner(input, topo, face as usize, e)
                    .is_some_and(|c| (foot - mid).dot(c - mid) > 0.0);
                if inside {
                    locator.closest(foot).is_none_or(|c| {
                        c.distance <= KEPT_CREASE_TOLERANCE * target.abs()
                            || !on_border(input, topo, c.face, c.point, border_tolerance)
                    })
                } else {
                    let beside = 0.5 * (miter + mid + n * target);
                    locator.closest(beside).is_some_and(|c| c.distance >= reach)
                }
            })
        })
        .collect()
}

/// Closest points this share of the major axis from a free border are on
/// it: the closest-point routine clamps onto the edge, so only rounding
/// separates them.
const BORDER_TOLERANCE: f64 = 1e-9;

/// The corner of `face` (of `topo`, over `input`) opposite its edge `e`.
fn opposite_corner(input: &TriMesh, topo: &Topology, face: usize, e: usize) -> Option<glam::DVec3> {
    let corner = topo.opposite_vertex(face, e)?;
    input.positions.get(corner as usize).copied()
}

/// Whether `point` (on `face`) lies within `tolerance` of one of the face's
/// edges that border no other face.
fn on_border(
    input: &TriMesh,
    topo: &Topology,
    face: usize,
    point: glam::DVec3,
    tolerance: f64,
) -> bool {
    topo.face_edges(face).iter().any(|&e| {
        let e = e as usize;
        let [a, b] = topo.edge(e);
        topo.is_boundary_edge(e)
            && match (
                input.positions.get(a as usize),
                input.positions.get(b as usize),
            ) {
                (Some(&pa), Some(&pb)) => {
                    closest_point_on_segment(point, pa, pb).distance(point) <= tolerance
                }
                _ => false,
            }
    })
}

/// Triangle angles over the faces the exact offset leaves room for.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UnsqueezedQuality {
    /// Faces left out: those with a vertex within `rings` edges of a
    /// swallowed crease ([`faces_beside_swallowed`]).
    pub squeezed_faces: usize,
    /// The `rings` of the above ([`SQUEEZED_RINGS`]).
    pub rings: usize,
    /// The angles of the other faces.
    pub quality: AngleQuality,
}

/// The figures over what the exact offset keeps ([`kept_crease_figures`]).
#[derive(Clone, Debug, PartialEq)]
pub struct KeptCreaseFigures {
    /// The dihedral deviation over the kept creases, against the input's angles.
    pub deviation: DeviationSummary,
    /// The same against the exact offset's angles.
    pub vs_offset: DeviationSummary,
    /// The output's triangle angles away from the swallowed creases.
    pub unsqueezed: UnsqueezedQuality,
    /// Per entry of the deviation's `per_edge`, in its order: whether the
    /// exact offset keeps that crease.
    pub flags: Vec<bool>,
}

/// `deviation` (measured on `input`'s feature edges, `topo` its topology)
/// over the creases that the exact offset by `target` keeps
/// ([`kept_creases`]), against the input's angles and against the exact
/// offset's, and the triangle angles of `output` (same connectivity) away
/// from the creases it swallows. Errors: a malformed `output`.
pub fn kept_crease_figures(
    input: &TriMesh,
    output: &TriMesh,
    topo: &Topology,
    deviation: &DihedralDeviation,
    target: f64,
) -> Result<KeptCreaseFigures, MetricsError> {
    let edges: Vec<u32> = deviation.per_edge.iter().map(|p| p.0).collect();
    let flags = kept_creases(input, topo, &edges, target);
    let (kept, swallowed) = kept_and_swallowed(&edges, &flags);
    let kept: HashSet<u32> = kept.into_iter().collect();
    let squeezed = faces_beside_swallowed(topo, &swallowed, SQUEEZED_RINGS);
    Ok(KeptCreaseFigures {
        deviation: deviation.summary_where(|e| kept.contains(&e)),
        vs_offset: deviation.vs_offset_where(|e| kept.contains(&e)),
        unsqueezed: UnsqueezedQuality {
            squeezed_faces: squeezed.iter().filter(|s| **s).count(),
            rings: SQUEEZED_RINGS,
            quality: angle_quality_where(output, |f| !squeezed[f])?,
        },
        flags,
    })
}

/// Per face of `topo`: whether one of its vertices is within `rings` edges
/// of a vertex of the edges `swallowed`. Those faces lie where the exact
/// offset has no surface left for them (a swallowed chamfer or slot): a
/// mesh that keeps its connectivity squeezes them to no width, so their
/// angles say nothing about the offset's quality.
pub fn faces_beside_swallowed(topo: &Topology, swallowed: &[u32], rings: usize) -> Vec<bool> {
    let mut near = vec![false; topo.num_vertices()];
    for &e in swallowed {
        for v in topo.edge(e as usize) {
            near[v as usize] = true;
        }
    }
    topo.grow_rings(&mut near, rings);
    (0..topo.num_faces())
        .map(|f| {
            topo.face_edges(f)
                .iter()
                .any(|&e| topo.edge(e as usize).iter().any(|&v| near[v as usize]))
        })
        .collect()
}

/// The feature edges among `edges` that the exact offset by `target` does
/// not keep ([`kept_creases`]).
pub fn swallowed_creases(input: &TriMesh, topo: &Topology, edges: &[u32], target: f64) -> Vec<u32> {
    kept_and_swallowed(edges, &kept_creases(input, topo, edges, target)).1
}

/// `edges` split by `kept` (one flag per edge) into the kept and the swallowed.
fn kept_and_swallowed(edges: &[u32], kept: &[bool]) -> (Vec<u32>, Vec<u32>) {
    let (kept, swallowed): (Vec<(&u32, &bool)>, Vec<_>) =
        edges.iter().zip(kept).partition(|(_, k)| **k);
    (
        kept.into_iter().map(|(e, _)| *e).collect(),
        swallowed.into_iter().map(|(e, _)| *e).collect(),
    )
}
