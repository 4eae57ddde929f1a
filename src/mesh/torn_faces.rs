//! Faces torn across the part: the signature of a garbled file, e.g. an OBJ
//! with a `v` line added or lost, so that every later face index names the
//! wrong vertex. Such a file still loads (its connectivity is intact), but
//! faces that should be small now span the part, fold back onto their
//! neighbours and pass through the surface; remeshing them to a few sigma
//! would take minutes and hundreds of thousands of faces, and the result
//! cannot be offset.
//!
//! Why all three conditions (ours): a fold alone is a knife edge (a wedge of
//! under 30 degrees), a long edge alone is a raw CAD export's plate, and
//! faces crossing alone are an assembly's touching or intersecting parts,
//! all valid input. Measured on the repository's and ../shared/data's
//! meshes (gallery, open, raw exports, dirty exports, assemblies): no edge
//! is long, folded and beside a crossing face; on a copy of
//! trimesh__groups.obj with two `v` lines inserted, dozens are.

use super::{Topology, TriMesh};
use crate::spatial::Bvh;
use crate::spatial::tri_tri::triangles_intersect;
use glam::DVec3;

/// Two faces fold back when their normals are more than 150 degrees apart
/// (dot product below this).
const FOLD_COS: f64 = -0.866;

/// An edge is long when it spans at least this share of the major axis
/// (20 sigma at the default sigma).
const LONG_SHARE: f64 = 0.1;

/// The torn edges of a mesh and what they say about it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TornEdges {
    /// Edges (indices into [`Topology::edges`]) that are long, fold their two
    /// faces back onto each other, and have a face that crosses a face it
    /// shares no vertex with.
    pub edges: Vec<u32>,
    /// The faces beside them, ascending, without repeats.
    pub faces: Vec<u32>,
    /// Length of the longest torn edge (model units; 0 when none).
    pub longest: f64,
    /// Median length of all edges (model units).
    pub median_edge: f64,
}

impl TornEdges {
    /// Whether the mesh has none.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }
}

/// Finds the torn edges of `mesh` (`topo` its topology); see the module doc.
pub fn torn_edges(mesh: &TriMesh, topo: &Topology) -> TornEdges {
    let major = mesh.major_axis();
    let length = |e: usize| {
        let [a, b] = topo.edge(e);
        mesh.positions[a as usize].distance(mesh.positions[b as usize])
    };
    let mut lengths: Vec<f64> = (0..topo.num_edges()).map(length).collect();
    let median_edge = if lengths.is_empty() {
        0.0
    } else {
        let mid = lengths.len() / 2;
        *lengths.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    let normals: Vec<DVec3> = (0..mesh.num_faces()).map(|f| mesh.face_normal(f)).collect();
    let folded: Vec<usize> = (0..topo.num_edges())
        .filter(|&e| {
            let faces = topo.edge_faces(e);
            faces.len() == 2
                && normals[faces[0] as usize].dot(normals[faces[1] as usize]) < FOLD_COS
                && length(e) >= LONG_SHARE * major
        })
        .collect();
    let mut out = TornEdges {
        median_edge,
        ..TornEdges::default()
    };
    if folded.is_empty() {
        return out;
    }
    let boxes: Vec<(DVec3, DVec3)> = (0..mesh.num_faces())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let bvh = Bvh::build(&boxes, 4);
    let mut stack = Vec::new();
    let mut crosses = |f: usize| {
        let t = mesh.triangle(f);
        let ids = mesh.faces[f];
        let mut found = false;
        bvh.for_each_overlapping(boxes[f].0, boxes[f].1, &mut stack, |slot| {
            let g = bvh.order[slot] as usize;
            if found || mesh.faces[g].iter().any(|v| ids.contains(v)) {
                return;
            }
            found = triangles_intersect(&t, &mesh.triangle(g));
        });
        found
    };
    for e in folded {
        let faces = topo.edge_faces(e);
        if faces.iter().any(|&f| crosses(f as usize)) {
            out.edges.push(e as u32);
            out.faces.extend_from_slice(faces);
            out.longest = out.longest.max(length(e));
        }
    }
    out.faces.sort_unstable();
    out.faces.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;

    /// A subdivided box has none; the same box with its vertex positions
    /// shifted by two in the vertex list from the middle on (an OBJ with two
    /// `v` lines inserted) has torn edges.
    #[test]
    fn a_shifted_vertex_list_tears_faces_and_an_intact_one_does_not() {
        let mesh = box_mesh(DVec3::ZERO, DVec3::new(1.0, 0.7, 0.5), 6);
        assert!(torn_edges(&mesh, &Topology::new(&mesh)).is_empty());
        let mut garbled = mesh.clone();
        let n = garbled.positions.len();
        for i in (n / 2..n).rev() {
            garbled.positions[i] = garbled.positions[i.saturating_sub(2).max(n / 2)];
        }
        garbled.positions[n / 2] = DVec3::new(0.5, 0.35, 0.25);
        garbled.positions[n / 2 + 1] = DVec3::new(0.2, 0.6, 0.1);
        let torn = torn_edges(&garbled, &Topology::new(&garbled));
        assert!(!torn.is_empty(), "{torn:?}");
        assert!(torn.longest >= LONG_SHARE * garbled.major_axis());
    }

    /// A thin wedge (a knife edge of 10 degrees) folds its faces back along
    /// long edges but tears nothing: no face crosses another.
    #[test]
    fn a_knife_edge_is_not_torn() {
        let h = 0.5 * (5f64).to_radians().tan();
        let p = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(1.0, 0.0, h),
            DVec3::new(1.0, 1.0, h),
            DVec3::new(1.0, 0.0, -h),
            DVec3::new(1.0, 1.0, -h),
        ];
        let faces = vec![
            [0, 2, 3],
            [0, 3, 1],
            [0, 1, 5],
            [0, 5, 4],
            [2, 4, 5],
            [2, 5, 3],
            [0, 4, 2],
            [1, 3, 5],
        ];
        let mesh = TriMesh {
            positions: p.to_vec(),
            faces,
            patches: None,
        };
        let topo = Topology::new(&mesh);
        assert!(topo.is_closed());
        assert!(torn_edges(&mesh, &topo).is_empty());
    }
}
