//! Closest-point projection onto a fixed reference: a set of triangles (a
//! surface patch) or of segments (a feature polyline), each behind a BVH.
//!
//! Remeshing moves vertices tangentially and must put them back exactly on
//! the input surface (or on the input crease they slide along); these are
//! the nearest-point queries it uses, and the tests' distance measures too.

use glam::DVec3;

use super::bvh::Bvh;
use super::closest_point::{closest_point_on_segment, closest_point_on_triangle_robust};

/// Items per BVH leaf: small leaves prune best for nearest-point queries.
const LEAF_SIZE: usize = 4;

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
        let (slot, q) = self.bvh.nearest(p, stack, |slot| {
            let i = self.bvh.order[slot] as usize;
            Some(closest_point_on_triangle_robust(p, &self.triangles[i]))
        })?;
        Some((self.bvh.order[slot] as usize, q))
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
        let (slot, q) = self.bvh.nearest(p, stack, |slot| {
            let [a, b] = self.segments[self.bvh.order[slot] as usize];
            Some(closest_point_on_segment(p, a, b))
        })?;
        Some((self.bvh.order[slot] as usize, q))
    }

    /// Distance from `p` to the nearest segment (infinite when empty).
    pub fn distance(&self, p: DVec3, stack: &mut Vec<u32>) -> f64 {
        self.closest(p, stack)
            .map_or(f64::INFINITY, |(_, q)| q.distance(p))
    }
}
