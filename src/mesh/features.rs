//! Feature edges: the creases an offset must keep sharp.
//!
//! With patch ids (B-rep faces, OBJ groups, painted patches) the features are
//! exactly the patch boundaries, since CAD patches meet at the designed
//! creases and a fillet between them can be smooth yet still a boundary.
//! Without patches, a dihedral-angle threshold decides.

use super::{Topology, TriMesh};

/// How an edge takes part in the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Interior edge inside a smooth region.
    Smooth,
    /// Interior edge on a crease (patch boundary or sharp dihedral angle).
    Feature,
    /// Edge with a single face.
    Boundary,
    /// Edge with more than two faces.
    NonManifold,
}

/// Angle in degrees between the normals of the two faces of edge `e`
/// (0 = flat, 90 = right-angle crease); `None` unless `e` has exactly two faces
/// or when a face is degenerate.
pub fn dihedral_angle(mesh: &TriMesh, topo: &Topology, e: usize) -> Option<f64> {
    let [f, g] = topo.edge_faces(e) else {
        return None;
    };
    let (n1, n2) = (mesh.face_normal(*f as usize), mesh.face_normal(*g as usize));
    if n1 == glam::DVec3::ZERO || n2 == glam::DVec3::ZERO {
        return None;
    }
    // atan2 of |n1 x n2| and n1 . n2 stays accurate near 0 and 180 degrees,
    // where acos of the dot product loses half its digits.
    Some(n1.cross(n2).length().atan2(n1.dot(n2)).to_degrees())
}

/// Classifies every edge: interior edges are features when their faces have
/// different patch ids (if the mesh has patches) or else when their dihedral
/// angle exceeds `angle_deg`.
pub fn classify_edges(mesh: &TriMesh, topo: &Topology, angle_deg: f64) -> Vec<EdgeKind> {
    let patches = mesh
        .patches
        .as_deref()
        .filter(|p| p.len() == mesh.faces.len());
    (0..topo.num_edges())
        .map(|e| match topo.edge_faces(e) {
            [_] => EdgeKind::Boundary,
            [f, g] => {
                let sharp = match patches {
                    Some(p) => p[*f as usize] != p[*g as usize],
                    None => dihedral_angle(mesh, topo, e).is_some_and(|a| a > angle_deg),
                };
                if sharp {
                    EdgeKind::Feature
                } else {
                    EdgeKind::Smooth
                }
            }
            _ => EdgeKind::NonManifold,
        })
        .collect()
}

/// Indices of the interior feature edges (see [`classify_edges`]); boundary
/// and non-manifold edges are not included (see [`Topology::boundary_edges`]).
pub fn feature_edges(mesh: &TriMesh, topo: &Topology, angle_deg: f64) -> Vec<u32> {
    classify_edges(mesh, topo, angle_deg)
        .iter()
        .enumerate()
        .filter(|(_, k)| **k == EdgeKind::Feature)
        .map(|(e, _)| e as u32)
        .collect()
}

/// Indices of the interior edges whose dihedral angle exceeds `angle_deg`,
/// ignoring patch ids.
pub fn sharp_edges(mesh: &TriMesh, topo: &Topology, angle_deg: f64) -> Vec<u32> {
    (0..topo.num_edges())
        .filter(|&e| dihedral_angle(mesh, topo, e).is_some_and(|a| a > angle_deg))
        .map(|e| e as u32)
        .collect()
}
