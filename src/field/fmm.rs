//! Dual-tree (fast multipole) evaluation of the field at many points.
//!
//! Why: the treecode reads about 900 cluster expansions per query on the
//! gallery models, and most of them are far from a whole neighbourhood of
//! queries, not only from one. Here the queries get their own tree (a BVH over
//! the points); a pair (target node `T`, source node `S`) that is well
//! separated is turned once into a local Taylor expansion about `T`'s centre
//! (M2L, `expansion.rs`), pushed down the target tree (L2L) and evaluated at
//! each point (L2P). Pairs that are not separated are split, and a target leaf
//! that still meets a source node falls back to the per-point treecode
//! (`evaluate_group_from`), which keeps the exact near-field integrals.
//!
//! Separation: the far field is the plain, harmonic one only when every point
//! of `T` is beyond the near radius of every face of `S` (box gap), and the
//! two truncations (multipole in `r_S / |R|`, local in `r_T / |R|`, both of
//! third order) are small when `|R| > separation * (r_S + r_T)`
//! (`FieldOptions::separation`).

use super::bvh::{Bvh, morton_order};
use super::expansion::{Local, NUM_LOCAL, add_local, evaluate_local, shift_local};
use super::swn::{FieldSample, SmoothedWindingNumber};
use glam::DVec3;
use rayon::prelude::*;

/// Points per independent task: each task builds its own target tree over a
/// run of Morton-sorted points, so tasks share nothing. Large enough that the
/// few top-level interactions a task repeats are negligible.
const CHUNK: usize = 2048;

impl SmoothedWindingNumber {
    /// Batch evaluation through a target tree; see the module documentation.
    pub(super) fn batch_dual_tree(
        &self,
        points: &[DVec3],
        want_gradient: bool,
    ) -> Vec<FieldSample> {
        let order = morton_order(points);
        let sorted: Vec<DVec3> = order.iter().map(|&i| points[i as usize]).collect();
        let mut values = vec![FieldSample::default(); points.len()];
        values
            .par_chunks_mut(CHUNK)
            .zip(sorted.par_chunks(CHUNK))
            .for_each(|(out, pts)| self.evaluate_chunk(pts, out, want_gradient));
        let mut result = vec![FieldSample::default(); points.len()];
        for (&i, v) in order.iter().zip(values) {
            result[i as usize] = v;
        }
        result
    }

    /// Evaluates one run of nearby points with its own target tree.
    fn evaluate_chunk(&self, pts: &[DVec3], out: &mut [FieldSample], want_gradient: bool) {
        let boxes: Vec<(DVec3, DVec3)> = pts.iter().map(|p| (*p, *p)).collect();
        let targets = Bvh::build(&boxes, self.options.target_leaf_size);
        if targets.nodes.is_empty() || self.bvh.nodes.is_empty() {
            return;
        }
        // Points and outputs in target-leaf order, so a leaf owns a contiguous run.
        let tpts: Vec<DVec3> = targets.order.iter().map(|&i| pts[i as usize]).collect();
        let mut tout = vec![FieldSample::default(); tpts.len()];
        let centre = |n: usize| 0.5 * (targets.nodes[n].lo + targets.nodes[n].hi);
        let radius = |n: usize| 0.5 * targets.nodes[n].diagonal();
        let mut locals: Vec<Local> = vec![[0.0; NUM_LOCAL]; targets.nodes.len()];
        let near2 = self.rule.near * self.rule.near;
        let mac = self.options.separation;
        let mut pairs: Vec<(u32, u32)> = vec![(0, 0)];
        let mut stack = Vec::new();
        while let Some((t, s)) = pairs.pop() {
            let tn = &targets.nodes[t as usize];
            let sn = &self.bvh.nodes[s as usize];
            let m = &self.multipoles[s as usize];
            let gap = (sn.lo - tn.hi).max(tn.lo - sn.hi).max(DVec3::ZERO);
            let (ct, rt) = (centre(t as usize), radius(t as usize));
            if gap.length_squared() > near2 && (m.centre - ct).length() > mac * (m.radius + rt) {
                add_local(m, ct, &mut locals[t as usize]);
                continue;
            }
            if tn.is_leaf() {
                let range = tn.first as usize..(tn.first + tn.count) as usize;
                self.evaluate_group_from(
                    s,
                    &tpts[range.clone()],
                    &mut tout[range],
                    want_gradient,
                    &mut stack,
                );
                continue;
            }
            if sn.is_leaf() || rt >= m.radius {
                pairs.push((tn.first, s));
                pairs.push((tn.first + 1, s));
            } else {
                pairs.push((t, sn.first));
                pairs.push((t, sn.first + 1));
            }
        }
        // Children come after their parent in the node array: one forward sweep
        // pushes every expansion down to the leaves.
        for t in 0..targets.nodes.len() {
            let tn = targets.nodes[t];
            if tn.is_leaf() {
                let c = centre(t);
                for k in tn.first as usize..(tn.first + tn.count) as usize {
                    tout[k].value += evaluate_local(&locals[t], tpts[k] - c);
                }
            } else {
                let parent = locals[t];
                for child in [tn.first as usize, tn.first as usize + 1] {
                    shift_local(&parent, centre(child) - centre(t), &mut locals[child]);
                }
            }
        }
        for (&i, v) in targets.order.iter().zip(tout) {
            out[i as usize] = v;
        }
    }
}
