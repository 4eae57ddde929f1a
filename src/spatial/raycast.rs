//! Ray casts and sphere queries against a triangle mesh, through a BVH over
//! face boxes (the editor's picking and brush use these).

use super::bvh::{Bvh, BvhNode};
use super::closest_point::{IndexedTriangles, closest_point_on_triangle};
use super::surface_locator::face_bvh;
use super::traverse::Traversal;
use glam::DVec3;

/// A query structure for rays and spheres against a fixed triangle surface.
///
/// Build once (`new`), then cast many rays; it is `Sync`.
#[derive(Clone, Debug)]
pub struct RayCaster {
    bvh: Bvh,
    /// Triangles in BVH leaf order.
    triangles: Vec<[DVec3; 3]>,
}

/// The first surface point a ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Ray parameter: the hit is `origin + t * direction`.
    pub t: f64,
    /// The hit point.
    pub point: DVec3,
    /// Index of the face hit (in the mesh given to `new`).
    pub face: usize,
}

/// Ray parameter where the ray `origin + t * dir` meets triangle `tri`
/// (Möller–Trumbore; both sides count), or `None` when it misses or runs parallel.
pub fn ray_triangle(origin: DVec3, dir: DVec3, tri: &[DVec3; 3]) -> Option<f64> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = dir.cross(e2);
    let det = e1.dot(p);
    // Relative tolerance: parallel rays and degenerate triangles miss.
    let scale = e1.length() * e2.length() * dir.length();
    if det.abs().partial_cmp(&(1e-14 * scale)) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - tri[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t >= 0.0).then_some(t)
}

/// Ray parameter range `(t_enter, t_exit)` of the ray inside the box, if it meets it at `t >= 0`.
fn ray_box(origin: DVec3, inv_dir: DVec3, lo: DVec3, hi: DVec3) -> Option<(f64, f64)> {
    let a = (lo - origin) * inv_dir;
    let b = (hi - origin) * inv_dir;
    // NaN (0 * inf, a ray in a box face's plane) must not cut the range: min/max skip NaN.
    let near = a.min(b);
    let far = a.max(b);
    let t0 = near.x.max(near.y).max(near.z).max(0.0);
    let t1 = far.x.min(far.y).min(far.z);
    (t0 <= t1).then_some((t0, t1))
}

impl RayCaster {
    /// Indexes every face of `mesh` (faces with out-of-range indices are skipped).
    pub fn new(mesh: &impl IndexedTriangles) -> Self {
        let (bvh, triangles) = face_bvh(mesh);
        Self { bvh, triangles }
    }

    /// The nearest hit of the ray `origin + t * direction`, `t >= 0`; `None`
    /// when it misses, for a zero or non-finite direction, or an empty mesh.
    pub fn cast(&self, origin: DVec3, direction: DVec3) -> Option<RayHit> {
        if self.bvh.nodes.is_empty()
            || !origin.is_finite()
            || !direction.is_finite()
            || direction == DVec3::ZERO
        {
            return None;
        }
        let mut cast = Cast {
            origin,
            direction,
            inv: direction.recip(),
            bvh: &self.bvh,
            triangles: &self.triangles,
            best: None,
        };
        self.bvh.traverse(&mut Vec::new(), &mut cast);
        cast.best.map(|(t, slot)| RayHit {
            t,
            point: origin + t * direction,
            face: self.bvh.order[slot] as usize,
        })
    }

    /// Faces with a point within `radius` of `center`, ascending.
    pub fn faces_within(&self, center: DVec3, radius: f64) -> Vec<usize> {
        let mut out = Vec::new();
        if radius.is_nan() || radius < 0.0 || !center.is_finite() {
            return out;
        }
        let r2 = radius * radius;
        let mut stack = Vec::new();
        self.bvh.for_each_near(center, radius, &mut stack, |slot| {
            let p = closest_point_on_triangle(center, &self.triangles[slot]);
            if (p - center).length_squared() <= r2 {
                out.push(self.bvh.order[slot] as usize);
            }
        });
        out.sort_unstable();
        out
    }
}

/// The nearest-hit walk of [`RayCaster::cast`]: boxes the ray enters first
/// are reached first, and a box entered beyond the best hit is skipped.
struct Cast<'a> {
    origin: DVec3,
    direction: DVec3,
    inv: DVec3,
    bvh: &'a Bvh,
    triangles: &'a [[DVec3; 3]],
    /// Ray parameter and leaf slot of the nearest hit so far.
    best: Option<(f64, usize)>,
}

impl Traversal for Cast<'_> {
    #[inline]
    fn enter(&mut self, _: u32, node: &BvhNode) -> bool {
        ray_box(self.origin, self.inv, node.lo, node.hi)
            .is_some_and(|(t0, _)| self.best.is_none_or(|(t, _)| t0 <= t))
    }

    fn leaf(&mut self, _: u32, node: &BvhNode) {
        for slot in node.first as usize..(node.first + node.count) as usize {
            if let Some(t) = ray_triangle(self.origin, self.direction, &self.triangles[slot])
                && self.best.is_none_or(|(bt, bs)| {
                    t < bt || (t == bt && self.bvh.order[slot] < self.bvh.order[bs])
                })
            {
                self.best = Some((t, slot));
            }
        }
    }

    #[inline]
    fn order_key(&self, node: &BvhNode) -> Option<f64> {
        Some(ray_box(self.origin, self.inv, node.lo, node.hi).map_or(f64::INFINITY, |r| r.0))
    }
}
