//! The treecode walk of the batch evaluation: groups of query points share
//! one traversal; far clusters go as their expansions, near small ones as
//! their smoothed expansions, the leaves' faces as solid angles or near-field
//! integrals, four points at a time.

use super::*;
use crate::field::far_field::{Expansion, LANES};
use crate::field::solid_angle::solid_angles;
use crate::field::triangle::triangle_integrals_sharing;
use crate::spatial::Traversal;

impl SmoothedWindingNumber {
    /// Adds the field of the whole mesh at each of `points` to `out`.
    ///
    /// The points share one traversal: a cluster is expanded for all of them when
    /// it is far (beta criterion) from their common bounding box, so node data is
    /// read once per group instead of once per point.
    pub(super) fn evaluate_group(
        &self,
        points: &[DVec3],
        out: &mut [FieldSample],
        want_gradient: bool,
        stack: &mut Vec<u32>,
    ) {
        evaluate_group_dispatch(self, points, out, want_gradient, stack);
    }

    /// The body of [`Self::evaluate_group`], inlined into each of the
    /// instruction-set versions of [`evaluate_group_dispatch`].
    #[inline(always)]
    fn evaluate_group_body(
        &self,
        points: &[DVec3],
        out: &mut [FieldSample],
        want_gradient: bool,
        stack: &mut Vec<u32>,
    ) {
        let (lo, hi) = points.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let near = self.rule.near;
        let mut group = GroupWalk {
            field: self,
            points,
            out,
            want_gradient,
            lo,
            hi,
            near2: near * near,
        };
        self.bvh.traverse(stack, &mut group);
    }

    /// Adds the field of leaf `leaf` at up to [`LANES`] points.
    ///
    /// A leaf the group as a whole is too close to may still be far from most
    /// of its points: it is accepted per point (halves the solid angles). The
    /// points that do not accept it take the faces one by one, as solid
    /// angles computed for all lanes at once, or as near-field integrals.
    #[inline(always)]
    fn leaf_block(
        &self,
        leaf: usize,
        points: &[DVec3],
        out: &mut [FieldSample],
        want_gradient: bool,
    ) {
        let node = &self.bvh.nodes[leaf];
        let centre = node.centre();
        let near2 = self.rule.near * self.rule.near;
        let mac2 = self.reach2[leaf];
        let n = points.len();
        let mut leaf_far = [false; LANES];
        let mut accept = [false; LANES];
        let mut plain = [false; LANES];
        let mut smooth = [false; LANES];
        // A leaf small enough to be taken at any distance was taken whole by
        // `enter`; here its smoothed expansion serves, for values, the lanes
        // inside the near radius beyond its reach.
        let near = if want_gradient {
            None
        } else {
            self.near_expansion(leaf)
        };
        for l in 0..n {
            let q = points[l];
            leaf_far[l] = node.distance_squared(q) > near2;
            let beyond = (centre - q).length_squared() > mac2;
            plain[l] = leaf_far[l] && beyond;
            smooth[l] = !leaf_far[l] && beyond && near.is_some();
            accept[l] = plain[l] || smooth[l];
        }
        add_lanes(&self.clusters[leaf], points, &plain, out);
        if let Some((near, _)) = near {
            add_lanes(near, points, &smooth, out);
        }
        if accept[..n].iter().all(|a| *a) {
            return;
        }
        let lanes: [[f64; LANES]; 3] =
            std::array::from_fn(|axis| std::array::from_fn(|l| points[l.min(n - 1)][axis]));
        let faces = &self.faces[node.first as usize..(node.first + node.count) as usize];
        for face in faces {
            let cancelled = if want_gradient {
                face.cancelled_gradient
            } else {
                face.cancelled_values
            };
            let omega = solid_angles(&face.frame.v, &lanes);
            for l in 0..n {
                if accept[l] {
                    continue;
                }
                let q = points[l];
                if !leaf_far[l] && self.is_near(face, q) {
                    let t = triangle_integrals_sharing(
                        &self.kernel,
                        &self.rule,
                        &face.frame,
                        q,
                        want_gradient,
                        Some(omega[l]),
                        cancelled,
                    );
                    out[l].value += t.value;
                    out[l].gradient -= face.frame.n * t.gauss;
                } else {
                    out[l].value += omega[l] / (4.0 * PI);
                }
            }
        }
    }
}

/// Adds the expansion `cluster` at the `points` of the lanes in `take`.
///
/// Lanes not taken repeat one that is, so the expansion's order cut sees
/// only the points it serves.
#[inline(always)]
fn add_lanes(
    cluster: &impl Expansion,
    points: &[DVec3],
    take: &[bool; LANES],
    out: &mut [FieldSample],
) {
    let n = points.len();
    let Some(first) = take[..n].iter().position(|t| *t) else {
        return;
    };
    let q: [DVec3; LANES] =
        std::array::from_fn(|l| points[if l < n && take[l] { l } else { first }]);
    let w = cluster.values_at(&q);
    for l in 0..n {
        if take[l] {
            out[l].value += w[l];
        }
    }
}

/// The treecode walk of [`SmoothedWindingNumber::evaluate_group`] for one
/// group of points with the box `lo..hi`.
struct GroupWalk<'a> {
    field: &'a SmoothedWindingNumber,
    points: &'a [DVec3],
    out: &'a mut [FieldSample],
    want_gradient: bool,
    lo: DVec3,
    hi: DVec3,
    near2: f64,
}

impl Traversal for GroupWalk<'_> {
    /// A cluster farther than `near` from the group's box and beyond its
    /// expansion's reach from every point is taken whole, as its expansion.
    #[inline(always)]
    fn enter(&mut self, index: u32, node: &BvhNode) -> bool {
        let i = index as usize;
        let (glo, ghi) = (self.lo, self.hi);
        let beyond_reach = || {
            let centre = node.centre();
            let to_box = (glo - centre).max(centre - ghi).max(DVec3::ZERO);
            to_box.length_squared() > self.field.reach2[i]
        };
        let gap = (node.lo - ghi).max(glo - node.hi).max(DVec3::ZERO);
        let out = &mut *self.out;
        if gap.length_squared() > self.near2 {
            if beyond_reach() {
                self.field.clusters[i].add_values(self.points, |k, w| out[k].value += w);
                return false;
            }
        } else if let Some((near, reach)) = self.field.near_expansion(i)
            && (reach.anywhere(self.want_gradient) || (!self.want_gradient && beyond_reach()))
        {
            near.add_values(self.points, |k, w| out[k].value += w);
            if self.want_gradient {
                for (block, block_out) in self.points.chunks(LANES).zip(out.chunks_mut(LANES)) {
                    let q: [DVec3; LANES] = std::array::from_fn(|l| block[l.min(block.len() - 1)]);
                    for (o, g) in block_out.iter_mut().zip(near.gradients_at(&q)) {
                        o.gradient += g;
                    }
                }
            }
            return false;
        }
        true
    }

    #[inline(always)]
    fn leaf(&mut self, index: u32, _: &BvhNode) {
        for (block, block_out) in self.points.chunks(LANES).zip(self.out.chunks_mut(LANES)) {
            self.field
                .leaf_block(index as usize, block, block_out, self.want_gradient);
        }
    }
}

/// [`SmoothedWindingNumber::evaluate_group`], compiled for the portable
/// baseline and for AVX2 and picked at run time.
///
/// Why: the treecode's hot loops go four points at a time (expansions and
/// solid angles), which the baseline's 128-bit registers only halve.
#[multiversion::multiversion(targets("x86_64+avx+avx2"))]
fn evaluate_group_dispatch(
    field: &SmoothedWindingNumber,
    points: &[DVec3],
    out: &mut [FieldSample],
    want_gradient: bool,
    stack: &mut Vec<u32>,
) {
    field.evaluate_group_body(points, out, want_gradient, stack);
}
