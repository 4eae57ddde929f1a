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
    face_subset_bvh(mesh, 0..mesh.num_faces())
}

/// [`face_bvh`] over the faces `subset` of `mesh` only (out-of-range face ids
/// and faces with out-of-range vertex indices are skipped).
fn face_subset_bvh(mesh: &TriMesh, subset: impl Iterator<Item = usize>) -> (Bvh, Vec<[DVec3; 3]>) {
    let faces: Vec<usize> = subset
        .filter(|&f| {
            mesh.faces
                .get(f)
                .is_some_and(|face| face.iter().all(|&i| (i as usize) < mesh.num_vertices()))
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

    /// Indexes only the faces `faces` of `mesh` (e.g. one patch); answers
    /// name faces by their index in `mesh`.
    pub fn of_faces(mesh: &TriMesh, faces: &[u32]) -> Self {
        let (bvh, triangles) = face_subset_bvh(mesh, faces.iter().map(|&f| f as usize));
        Self { bvh, triangles }
    }

    /// The closest surface point to `q`; `None` for an empty mesh.
    pub fn closest(&self, q: DVec3) -> Option<ClosestPoint> {
        self.closest_where(q, |_| true)
    }

    /// The closest point to `q` on the faces for which `keep(face)` holds
    /// (`face` as in the mesh given to `new`); `None` when no face is kept.
    /// Faces that `keep` rejects still cost their BVH nodes a visit, so keep
    /// it for filters that pass the faces near `q` (one side of a crease).
    pub fn closest_where(&self, q: DVec3, keep: impl Fn(usize) -> bool) -> Option<ClosestPoint> {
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
                    let face = self.bvh.order[slot] as usize;
                    if !keep(face) {
                        continue;
                    }
                    let p = closest_point_on_triangle(q, &self.triangles[slot]);
                    let d2 = (p - q).length_squared();
                    if d2 < best2 {
                        best2 = d2;
                        best = Some(ClosestPoint {
                            point: p,
                            distance: d2.sqrt(),
                            face,
                        });
                    }
                }
            } else {
                self.push_children(node, q, &mut stack);
            }
        }
        best
    }

    /// Calls `visit` with the closest point of every face within `radius` of
    /// `q` (in no particular order).
    pub fn for_each_within(&self, q: DVec3, radius: f64, mut visit: impl FnMut(ClosestPoint)) {
        if self.bvh.nodes.is_empty() {
            return;
        }
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let node = &self.bvh.nodes[i as usize];
            if node.distance_squared(q) > radius * radius {
                continue;
            }
            if node.is_leaf() {
                for slot in node.first as usize..(node.first + node.count) as usize {
                    let p = closest_point_on_triangle(q, &self.triangles[slot]);
                    let distance = (p - q).length();
                    if distance <= radius {
                        visit(ClosestPoint {
                            point: p,
                            distance,
                            face: self.bvh.order[slot] as usize,
                        });
                    }
                }
            } else {
                stack.extend([node.first, node.first + 1]);
            }
        }
    }

    /// Pushes the children of inner `node`, the nearer to `q` last (visited
    /// first, so the bound tightens early).
    fn push_children(&self, node: &crate::field::BvhNode, q: DVec3, stack: &mut Vec<u32>) {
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
        // A subset answers from its own faces only, named as in the mesh.
        let upper: Vec<u32> = (0..mesh.num_faces() as u32)
            .filter(|&f| mesh.triangle(f as usize).iter().all(|p| p.z > 0.0))
            .collect();
        let sub = SurfaceLocator::of_faces(&mesh, &upper);
        let q = DVec3::new(0.1, 0.2, -1.5);
        let brute = upper
            .iter()
            .map(|&f| point_triangle_distance(q, &mesh.triangle(f as usize)))
            .fold(f64::INFINITY, f64::min);
        let c = sub.closest(q).unwrap();
        assert!((c.distance - brute).abs() < 1e-12 && upper.contains(&(c.face as u32)));
        // Off a box's edge, the filter picks the side.
        let cube = crate::mesh::box_mesh(DVec3::ZERO, DVec3::ONE, 2);
        let loc = SurfaceLocator::new(&cube);
        let q = DVec3::new(1.5, 0.3, 1.5);
        let nearest = loc.closest(q).unwrap();
        for axis in [DVec3::X, DVec3::Z] {
            let c = loc
                .closest_where(q, |f| cube.face_normal(f).dot(axis) > 0.99)
                .unwrap();
            assert!((c.distance - nearest.distance).abs() < 1e-12);
            assert!(cube.face_normal(c.face).dot(axis) > 0.99);
        }
        assert!(loc.closest_where(q, |_| false).is_none());
        // Within a radius: every face of both sides touching the edge.
        let mut near = Vec::new();
        loc.for_each_within(q, nearest.distance + 1e-12, |c| near.push(c.face));
        let brute: Vec<usize> = (0..cube.num_faces())
            .filter(|&f| point_triangle_distance(q, &cube.triangle(f)) <= nearest.distance + 1e-12)
            .collect();
        near.sort_unstable();
        assert_eq!(near, brute);
        assert!(brute.len() >= 2);
        assert!(
            SurfaceLocator::new(&TriMesh::default())
                .closest(DVec3::ZERO)
                .is_none()
        );
    }
}
