//! The signed dihedral angle of an edge: convex and concave creases of equal
//! opening differ, `theta = atan2((n_f x n_g) . e_f, n_f . n_g)` with `e_f`
//! the shared edge as it runs in face `f`.

use crate::mesh::{Topology, TriMesh};

/// Signed dihedral angle of interior edge `e` in degrees, in (-180, 180]
/// (0 = flat); `None` for boundary or non-manifold edges or degenerate faces.
pub fn signed_dihedral_angle(mesh: &TriMesh, topo: &Topology, e: usize) -> Option<f64> {
    let (f, g, dir) = edge_frame(mesh, topo, e)?;
    signed_angle_deg(mesh.face_normal(f), mesh.face_normal(g), dir)
}

/// The two faces `(f, g)` of interior edge `e` and the edge's direction as
/// it runs in `f` (not normalised); `None` for boundary or non-manifold
/// edges and indices out of range.
pub(crate) fn edge_frame(
    mesh: &TriMesh,
    topo: &Topology,
    e: usize,
) -> Option<(usize, usize, glam::DVec3)> {
    let ([f, g], [forward, _]) = (topo.edge_faces(e), topo.edge_face_forward(e)) else {
        return None;
    };
    let [f, g] = [*f as usize, *g as usize];
    if f.max(g) >= mesh.num_faces() {
        return None;
    }
    let [a, b] = topo.edge(e);
    let (a, b) = (
        *mesh.positions.get(a as usize)?,
        *mesh.positions.get(b as usize)?,
    );
    Some((f, g, if *forward { b - a } else { a - b }))
}

/// The signed angle in degrees from unit normal `nf` to `ng` about the edge
/// direction `dir` (as the edge runs in the first face), in (-180, 180];
/// `None` when any of them is zero.
pub(crate) fn signed_angle_deg(nf: glam::DVec3, ng: glam::DVec3, dir: glam::DVec3) -> Option<f64> {
    let dir = dir.normalize_or_zero();
    if nf == glam::DVec3::ZERO || ng == glam::DVec3::ZERO || dir == glam::DVec3::ZERO {
        return None;
    }
    Some(nf.cross(ng).dot(dir).atan2(nf.dot(ng)).to_degrees())
}
