//! Closest points on a triangle mesh, accelerated by a BVH over face boxes.

use super::bvh::Bvh;
use super::closest_point::{IndexedTriangles, closest_point_on_triangle};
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
pub(super) fn face_bvh(mesh: &impl IndexedTriangles) -> (Bvh, Vec<[DVec3; 3]>) {
    face_subset_bvh(mesh, 0..mesh.faces().len())
}

/// [`face_bvh`] over the faces `subset` of `mesh` only (out-of-range face ids
/// and faces with out-of-range vertex indices are skipped).
fn face_subset_bvh(
    mesh: &impl IndexedTriangles,
    subset: impl Iterator<Item = usize>,
) -> (Bvh, Vec<[DVec3; 3]>) {
    let (positions, all_faces) = (mesh.positions(), mesh.faces());
    let triangle = |f: usize| all_faces[f].map(|i| positions[i as usize]);
    let faces: Vec<usize> = subset
        .filter(|&f| {
            all_faces
                .get(f)
                .is_some_and(|face| face.iter().all(|&i| (i as usize) < positions.len()))
        })
        .collect();
    let boxes: Vec<(DVec3, DVec3)> = faces
        .iter()
        .map(|&f| {
            let [a, b, c] = triangle(f);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let mut bvh = Bvh::build(&boxes, 4);
    for slot in bvh.order.iter_mut() {
        *slot = faces[*slot as usize] as u32;
    }
    let triangles = bvh.order.iter().map(|&f| triangle(f as usize)).collect();
    (bvh, triangles)
}

impl SurfaceLocator {
    /// Indexes every face of `mesh` (faces with out-of-range indices are skipped).
    pub fn new(mesh: &impl IndexedTriangles) -> Self {
        let (bvh, triangles) = face_bvh(mesh);
        Self { bvh, triangles }
    }

    /// Indexes only the faces `faces` of `mesh` (e.g. one patch); answers
    /// name faces by their index in `mesh`.
    pub fn of_faces(mesh: &impl IndexedTriangles, faces: &[u32]) -> Self {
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
        let mut stack = Vec::new();
        let (slot, point) = self.bvh.nearest(q, &mut stack, |slot| {
            let face = self.bvh.order[slot] as usize;
            keep(face).then(|| closest_point_on_triangle(q, &self.triangles[slot]))
        })?;
        Some(ClosestPoint {
            point,
            distance: point.distance(q),
            face: self.bvh.order[slot] as usize,
        })
    }

    /// Calls `visit` with the closest point of every face within `radius` of
    /// `q` (in no particular order).
    pub fn for_each_within(&self, q: DVec3, radius: f64, mut visit: impl FnMut(ClosestPoint)) {
        let mut stack = Vec::new();
        self.bvh.for_each_near(q, radius, &mut stack, |slot| {
            let p = closest_point_on_triangle(q, &self.triangles[slot]);
            let distance = (p - q).length();
            if distance <= radius {
                visit(ClosestPoint {
                    point: p,
                    distance,
                    face: self.bvh.order[slot] as usize,
                });
            }
        });
    }
}
