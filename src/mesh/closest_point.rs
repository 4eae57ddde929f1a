//! Closest points on a triangle mesh, accelerated by a BVH over face boxes.

use super::TriMesh;
use crate::field::{Bvh, closest_point_on_triangle};
use glam::DVec3;

/// A query structure for the closest point of a fixed triangle surface.
///
/// Build once (`new`), then ask `closest` for many points; it is `Sync`, so
/// queries can run in parallel.
#[derive(Clone, Debug)]
pub struct SurfaceLocator {
    bvh: Bvh,
    /// Triangles in BVH leaf order.
    triangles: Vec<[DVec3; 3]>,
}

/// The answer of a closest-point query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The closest point on the surface.
    pub point: DVec3,
    /// Distance from the query to `point`.
    pub distance: f64,
    /// Index of the face `point` lies on (in the mesh given to `new`).
    pub face: usize,
}

/// A BVH over the valid faces of `mesh` (faces with out-of-range indices are
/// skipped) whose `order` holds original face ids, and the triangles in leaf order.
pub(crate) fn face_bvh(mesh: &TriMesh) -> (Bvh, Vec<[DVec3; 3]>) {
    let faces: Vec<usize> = (0..mesh.num_faces())
        .filter(|&f| {
            mesh.faces[f]
                .iter()
                .all(|&i| (i as usize) < mesh.num_vertices())
        })
        .collect();
    let boxes: Vec<(DVec3, DVec3)> = faces
        .iter()
        .map(|&f| {
            let [a, b, c] = mesh.triangle(f);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let mut bvh = Bvh::build(&boxes, 4);
    for slot in bvh.order.iter_mut() {
        *slot = faces[*slot as usize] as u32;
    }
    let triangles = bvh
        .order
        .iter()
        .map(|&f| mesh.triangle(f as usize))
        .collect();
    (bvh, triangles)
}

impl SurfaceLocator {
    /// Indexes every face of `mesh` (faces with out-of-range indices are skipped).
    pub fn new(mesh: &TriMesh) -> Self {
        let (bvh, triangles) = face_bvh(mesh);
        Self { bvh, triangles }
    }

    /// The closest surface point to `q`; `None` for an empty mesh.
    pub fn closest(&self, q: DVec3) -> Option<ClosestPoint> {
        let mut best: Option<ClosestPoint> = None;
        let mut best2 = f64::INFINITY;
        let mut stack = vec![0u32];
        if self.bvh.nodes.is_empty() {
            return None;
        }
        while let Some(i) = stack.pop() {
            let node = &self.bvh.nodes[i as usize];
            if node.distance_squared(q) >= best2 {
                continue;
            }
            if node.is_leaf() {
                for slot in node.first as usize..(node.first + node.count) as usize {
                    let p = closest_point_on_triangle(q, &self.triangles[slot]);
                    let d2 = (p - q).length_squared();
                    if d2 < best2 {
                        best2 = d2;
                        best = Some(ClosestPoint {
                            point: p,
                            distance: d2.sqrt(),
                            face: self.bvh.order[slot] as usize,
                        });
                    }
                }
            } else {
                // Visit the nearer child first so the bound tightens early.
                let (a, b) = (node.first, node.first + 1);
                let da = self.bvh.nodes[a as usize].distance_squared(q);
                let db = self.bvh.nodes[b as usize].distance_squared(q);
                if da <= db {
                    stack.push(b);
                    stack.push(a);
                } else {
                    stack.push(a);
                    stack.push(b);
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::point_triangle_distance;
    use crate::mesh::icosphere;

    #[test]
    fn matches_brute_force() {
        let mesh = icosphere(3, 1.0);
        let loc = SurfaceLocator::new(&mesh);
        for i in 0..200 {
            let t = i as f64;
            let q = DVec3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin()) * 1.5;
            let brute = (0..mesh.num_faces())
                .map(|f| point_triangle_distance(q, &mesh.triangle(f)))
                .fold(f64::INFINITY, f64::min);
            let got = loc.closest(q).map(|c| c.distance).unwrap_or(f64::NAN);
            assert!((got - brute).abs() < 1e-12, "{got} vs {brute}");
            let c = loc.closest(q).unwrap();
            assert!((point_triangle_distance(q, &mesh.triangle(c.face)) - brute).abs() < 1e-12);
        }
        assert!(
            SurfaceLocator::new(&TriMesh::default())
                .closest(DVec3::ZERO)
                .is_none()
        );
    }
}
