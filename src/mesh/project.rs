//! Closest-point projection onto a fixed reference: a set of triangles (a
//! surface patch) or of segments (a feature polyline), each behind a BVH.
//!
//! Remeshing moves vertices tangentially and must put them back exactly on
//! the input surface (or on the input crease they slide along); these are
//! the nearest-point queries it uses, and the tests' distance measures too.

use glam::DVec3;

use crate::field::{Bvh, closest_point_on_triangle};

/// Items per BVH leaf: small leaves prune best for nearest-point queries.
const LEAF_SIZE: usize = 4;

/// The closest point to `p` on segment `[a, b]` (either end for a zero-length one).
#[inline]
pub fn closest_point_on_segment(p: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let d = b - a;
    let len2 = d.length_squared();
    if len2 <= 0.0 {
        return a;
    }
    a + d * ((p - a).dot(d) / len2).clamp(0.0, 1.0)
}

/// Closest point on a triangle that tolerates slivers: the shared routine
/// divides by the triangle's area in its interior branch, so a nearly
/// collinear triangle may give a non-finite point; the closest of its three
/// edges is then exact enough, since the triangle is (nearly) those edges.
#[inline]
fn closest_on_triangle_robust(p: DVec3, t: &[DVec3; 3]) -> DVec3 {
    let q = closest_point_on_triangle(p, t);
    if q.is_finite() {
        return q;
    }
    let candidates = [
        closest_point_on_segment(p, t[0], t[1]),
        closest_point_on_segment(p, t[1], t[2]),
        closest_point_on_segment(p, t[2], t[0]),
    ];
    candidates
        .into_iter()
        .min_by(|a, b| a.distance_squared(p).total_cmp(&b.distance_squared(p)))
        .unwrap_or(t[0])
}

/// Depth-first nearest search with pruning by the best distance so far; the
/// nearer child is visited first so the bound tightens early.
fn nearest<F>(bvh: &Bvh, p: DVec3, stack: &mut Vec<u32>, mut closest: F) -> Option<(usize, DVec3)>
where
    F: FnMut(usize) -> DVec3,
{
    let root = bvh.nodes.first()?;
    let mut best = f64::INFINITY;
    let mut found: Option<(usize, DVec3)> = None;
    stack.clear();
    if root.distance_squared(p) <= best {
        stack.push(0);
    }
    while let Some(i) = stack.pop() {
        let node = &bvh.nodes[i as usize];
        if node.distance_squared(p) > best {
            continue;
        }
        if node.is_leaf() {
            for slot in node.first..node.first + node.count {
                let item = bvh.order[slot as usize] as usize;
                let q = closest(item);
                let d = q.distance_squared(p);
                if d < best {
                    best = d;
                    found = Some((item, q));
                }
            }
        } else {
            let (l, r) = (node.first, node.first + 1);
            let dl = bvh.nodes[l as usize].distance_squared(p);
            let dr = bvh.nodes[r as usize].distance_squared(p);
            // Pushed last is popped first: the nearer child.
            if dl <= dr {
                stack.push(r);
                stack.push(l);
            } else {
                stack.push(l);
                stack.push(r);
            }
        }
    }
    found
}

/// A fixed set of triangles answering closest-point queries.
#[derive(Clone, Debug, Default)]
pub struct TriangleProjector {
    triangles: Vec<[DVec3; 3]>,
    bvh: Bvh,
}

impl TriangleProjector {
    /// Indexes `triangles` (the item index of a query result is the position here).
    pub fn new(triangles: Vec<[DVec3; 3]>) -> Self {
        let boxes: Vec<(DVec3, DVec3)> = triangles
            .iter()
            .map(|t| (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
            .collect();
        let bvh = Bvh::build(&boxes, LEAF_SIZE);
        Self { triangles, bvh }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The triangle closest to `p` and the closest point on it; `None` when empty.
    /// `stack` is scratch space reused between calls.
    pub fn closest(&self, p: DVec3, stack: &mut Vec<u32>) -> Option<(usize, DVec3)> {
        nearest(&self.bvh, p, stack, |i| {
            closest_on_triangle_robust(p, &self.triangles[i])
        })
    }

    /// Distance from `p` to the nearest triangle (infinite when empty).
    pub fn distance(&self, p: DVec3, stack: &mut Vec<u32>) -> f64 {
        self.closest(p, stack)
            .map_or(f64::INFINITY, |(_, q)| q.distance(p))
    }
}

/// A fixed set of segments (a feature polyline) answering closest-point queries.
#[derive(Clone, Debug, Default)]
pub struct SegmentProjector {
    segments: Vec<[DVec3; 2]>,
    bvh: Bvh,
}

impl SegmentProjector {
    /// Indexes `segments` (the item index of a query result is the position here).
    pub fn new(segments: Vec<[DVec3; 2]>) -> Self {
        let boxes: Vec<(DVec3, DVec3)> = segments
            .iter()
            .map(|s| (s[0].min(s[1]), s[0].max(s[1])))
            .collect();
        let bvh = Bvh::build(&boxes, LEAF_SIZE);
        Self { segments, bvh }
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// Whether there are no segments.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// The segment closest to `p` and the closest point on it; `None` when empty.
    /// `stack` is scratch space reused between calls.
    pub fn closest(&self, p: DVec3, stack: &mut Vec<u32>) -> Option<(usize, DVec3)> {
        nearest(&self.bvh, p, stack, |i| {
            let [a, b] = self.segments[i];
            closest_point_on_segment(p, a, b)
        })
    }

    /// Distance from `p` to the nearest segment (infinite when empty).
    pub fn distance(&self, p: DVec3, stack: &mut Vec<u32>) -> f64 {
        self.closest(p, stack)
            .map_or(f64::INFINITY, |(_, q)| q.distance(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_matches_brute_force() {
        let tris: Vec<[DVec3; 3]> = (0..300)
            .map(|i| {
                let c = DVec3::new(
                    (i as f64 * 0.37).sin(),
                    (i as f64 * 0.11).cos(),
                    (i as f64 * 0.05).sin(),
                );
                [
                    c,
                    c + DVec3::new(0.05, 0.0, 0.01),
                    c + DVec3::new(0.0, 0.04, 0.02),
                ]
            })
            .collect();
        let proj = TriangleProjector::new(tris.clone());
        let mut stack = Vec::new();
        for k in 0..50 {
            let p = DVec3::new((k as f64).sin(), (k as f64 * 0.7).cos(), 0.3);
            let brute = tris
                .iter()
                .map(|t| closest_point_on_triangle(p, t).distance(p))
                .fold(f64::INFINITY, f64::min);
            assert!((proj.distance(p, &mut stack) - brute).abs() < 1e-12);
        }
    }

    #[test]
    fn segment_projection() {
        let proj = SegmentProjector::new(vec![
            [DVec3::ZERO, DVec3::X],
            [DVec3::X, DVec3::new(1.0, 1.0, 0.0)],
        ]);
        let mut stack = Vec::new();
        let (i, q) = proj
            .closest(DVec3::new(0.5, -0.2, 0.0), &mut stack)
            .unwrap();
        assert_eq!(i, 0);
        assert!(q.distance(DVec3::new(0.5, 0.0, 0.0)) < 1e-15);
        assert!((proj.distance(DVec3::new(1.5, 0.5, 0.0), &mut stack) - 0.5).abs() < 1e-15);
    }
}
