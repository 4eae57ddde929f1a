//! Ray casts and sphere queries against a triangle mesh, through a BVH over
//! face boxes (the editor's picking and brush use these).

use super::TriMesh;
use super::closest_point::face_bvh;
use crate::field::{Bvh, closest_point_on_triangle};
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
    pub fn new(mesh: &TriMesh) -> Self {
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
        let inv = direction.recip();
        let mut best: Option<(f64, usize)> = None;
        let mut stack = vec![0u32];
        while let Some(i) = stack.pop() {
            let node = &self.bvh.nodes[i as usize];
            let Some((t0, _)) = ray_box(origin, inv, node.lo, node.hi) else {
                continue;
            };
            if best.is_some_and(|(t, _)| t0 > t) {
                continue;
            }
            if node.is_leaf() {
                for slot in node.first as usize..(node.first + node.count) as usize {
                    if let Some(t) = ray_triangle(origin, direction, &self.triangles[slot])
                        && best.is_none_or(|(bt, bs)| {
                            t < bt || (t == bt && self.bvh.order[slot] < self.bvh.order[bs])
                        })
                    {
                        best = Some((t, slot));
                    }
                }
            } else {
                // Visit the child the ray enters first last-pushed, so hits come early.
                let (a, b) = (node.first, node.first + 1);
                let ta = ray_box(
                    origin,
                    inv,
                    self.bvh.nodes[a as usize].lo,
                    self.bvh.nodes[a as usize].hi,
                )
                .map_or(f64::INFINITY, |r| r.0);
                let tb = ray_box(
                    origin,
                    inv,
                    self.bvh.nodes[b as usize].lo,
                    self.bvh.nodes[b as usize].hi,
                )
                .map_or(f64::INFINITY, |r| r.0);
                if ta <= tb {
                    stack.push(b);
                    stack.push(a);
                } else {
                    stack.push(a);
                    stack.push(b);
                }
            }
        }
        best.map(|(t, slot)| RayHit {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::point_triangle_distance;
    use crate::mesh::{box_mesh, icosphere};

    /// The nearest hit over all triangles (smallest face index on ties).
    fn brute(mesh: &TriMesh, o: DVec3, d: DVec3) -> Option<(f64, usize)> {
        (0..mesh.num_faces())
            .filter_map(|f| ray_triangle(o, d, &mesh.triangle(f)).map(|t| (t, f)))
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
    }

    fn rays(n: usize) -> impl Iterator<Item = (DVec3, DVec3)> {
        (0..n).map(|i| {
            let t = i as f64;
            let o = DVec3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin()) * 2.5;
            // Aim near the centre, some rays off to the side so they miss.
            let aim = DVec3::new((t * 0.9).cos(), (t * 1.3).sin(), (t * 0.4).cos()) * 0.9;
            (o, aim - o)
        })
    }

    #[test]
    fn cast_matches_brute_force() {
        for mesh in [
            icosphere(3, 1.0),
            box_mesh(DVec3::splat(-0.7), DVec3::new(0.7, 0.5, 0.3), 4),
        ] {
            let caster = RayCaster::new(&mesh);
            let (mut hits, mut misses) = (0, 0);
            for (o, d) in rays(300) {
                let want = brute(&mesh, o, d);
                let got = caster.cast(o, d);
                match (want, got) {
                    (None, None) => misses += 1,
                    (Some((t, f)), Some(h)) => {
                        hits += 1;
                        assert!((h.t - t).abs() <= 1e-12 * t.max(1.0), "{} vs {t}", h.t);
                        // Ties (a ray through a shared edge) may pick either face.
                        let tf = ray_triangle(o, d, &mesh.triangle(h.face));
                        assert!(
                            tf.is_some_and(|x| (x - t).abs() <= 1e-12),
                            "face {} vs {f}",
                            h.face
                        );
                        assert!((h.point - (o + t * d)).length() < 1e-12);
                    }
                    (w, g) => panic!("brute force {w:?}, BVH {g:?}"),
                }
            }
            assert!(hits > 50 && misses > 10, "hits {hits}, misses {misses}");
        }
    }

    #[test]
    fn cast_from_inside_and_degenerate_rays() {
        let mesh = icosphere(2, 1.0);
        let caster = RayCaster::new(&mesh);
        // From the centre every direction hits the sphere near distance 1.
        let h = caster
            .cast(DVec3::ZERO, DVec3::new(0.3, -0.2, 0.9))
            .unwrap();
        assert!((h.point.length() - 1.0).abs() < 0.05);
        // Pointing away from the mesh: no hit behind the origin.
        assert!(caster.cast(DVec3::new(0.0, 0.0, 3.0), DVec3::Z).is_none());
        assert!(caster.cast(DVec3::ZERO, DVec3::ZERO).is_none());
        assert!(
            caster
                .cast(DVec3::ZERO, DVec3::new(f64::NAN, 0.0, 1.0))
                .is_none()
        );
        // Axis-parallel rays (zero direction components) through the box.
        let cube = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 2);
        let c = RayCaster::new(&cube);
        let h = c.cast(DVec3::new(0.3, 0.2, 5.0), -DVec3::Z).unwrap();
        assert!((h.t - 4.0).abs() < 1e-12);
        assert!(
            RayCaster::new(&TriMesh::default())
                .cast(DVec3::ZERO, DVec3::X)
                .is_none()
        );
    }

    #[test]
    fn faces_within_matches_brute_force() {
        let mesh = icosphere(3, 1.0);
        let caster = RayCaster::new(&mesh);
        for i in 0..40 {
            let t = i as f64;
            let c = DVec3::new((t * 0.7).sin(), (t * 0.3).cos(), (t * 1.1).sin()) * 1.1;
            let r = 0.05 + 0.02 * (i % 10) as f64;
            let want: Vec<usize> = (0..mesh.num_faces())
                .filter(|&f| point_triangle_distance(c, &mesh.triangle(f)) <= r)
                .collect();
            assert_eq!(caster.faces_within(c, r), want, "centre {c}, radius {r}");
        }
        assert!(caster.faces_within(DVec3::ZERO, 0.5).is_empty());
        assert!(caster.faces_within(DVec3::ZERO, f64::NAN).is_empty());
    }
}
