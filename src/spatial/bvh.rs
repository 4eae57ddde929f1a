//! A binary bounding-volume hierarchy over boxes (median split), and the
//! grouping of query points into compact runs.

use glam::DVec3;

/// One BVH node: a box and either two children or a run of faces.
#[derive(Clone, Copy, Debug)]
pub struct BvhNode {
    /// Box minimum corner.
    pub lo: DVec3,
    /// Box maximum corner.
    pub hi: DVec3,
    /// Leaf: first index into [`Bvh::order`]; inner node: index of the left child
    /// (the right child is `first + 1`).
    pub first: u32,
    /// Number of faces for a leaf, 0 for an inner node.
    pub count: u32,
}

impl BvhNode {
    /// Whether the node holds faces directly.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }

    /// Squared distance from `q` to the box (0 inside).
    #[inline]
    pub fn distance_squared(&self, q: DVec3) -> f64 {
        let d = (self.lo - q).max(q - self.hi).max(DVec3::ZERO);
        d.length_squared()
    }

    /// Centre of the box.
    #[inline]
    pub fn centre(&self) -> DVec3 {
        0.5 * (self.lo + self.hi)
    }

    /// Length of the box diagonal.
    #[inline]
    pub fn diagonal(&self) -> f64 {
        (self.hi - self.lo).length()
    }
}

/// The hierarchy: nodes (root first) and the face order leaves refer to.
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    /// Nodes; node 0 is the root. Children of a node are adjacent.
    pub nodes: Vec<BvhNode>,
    /// Face indices, grouped so that each leaf owns a contiguous run.
    pub order: Vec<u32>,
}

impl Bvh {
    /// Builds a hierarchy over items with the given boxes `(lo, hi)`, splitting at the
    /// median centre along the widest axis until at most `leaf_size` items remain.
    pub fn build(boxes: &[(DVec3, DVec3)], leaf_size: usize) -> Self {
        let leaf_size = leaf_size.max(1);
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let centres: Vec<DVec3> = boxes.iter().map(|(lo, hi)| 0.5 * (*lo + *hi)).collect();
        let mut nodes = Vec::with_capacity(2 * boxes.len() / leaf_size + 1);
        if boxes.is_empty() {
            return Self { nodes, order };
        }
        nodes.push(BvhNode {
            lo: DVec3::ZERO,
            hi: DVec3::ZERO,
            first: 0,
            count: 0,
        });
        // (node index, start, end) still to split.
        let mut todo = vec![(0usize, 0usize, boxes.len())];
        while let Some((node, start, end)) = todo.pop() {
            let items = &mut order[start..end];
            let (lo, hi) = items.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), &i| {
                    let (blo, bhi) = boxes[i as usize];
                    (lo.min(blo), hi.max(bhi))
                },
            );
            nodes[node].lo = lo;
            nodes[node].hi = hi;
            if items.len() <= leaf_size {
                nodes[node].first = start as u32;
                nodes[node].count = items.len() as u32;
                continue;
            }
            let (clo, chi) = items.iter().fold(
                (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                |(lo, hi), &i| (lo.min(centres[i as usize]), hi.max(centres[i as usize])),
            );
            let axis = (chi - clo).max_position();
            let mid = items.len() / 2;
            items.select_nth_unstable_by(mid, |&a, &b| {
                centres[a as usize][axis].total_cmp(&centres[b as usize][axis])
            });
            let left = nodes.len();
            for _ in 0..2 {
                nodes.push(BvhNode {
                    lo: DVec3::ZERO,
                    hi: DVec3::ZERO,
                    first: 0,
                    count: 0,
                });
            }
            nodes[node].first = left as u32;
            todo.push((left, start, start + mid));
            todo.push((left + 1, start + mid, end));
        }
        Self { nodes, order }
    }
}

/// A permutation of `points` whose consecutive runs of `sizes[0]` (all but
/// the last full) are compact clusters, each made of compact runs of
/// `sizes[1]`, and so on: the points are split at a multiple of the run size
/// along the longest side of their box, recursively.
///
/// Why not a Morton curve (this function's predecessor): a run of the curve
/// that crosses a cell boundary jumps, and the group's box then spans both
/// sides, while the treecode accepts a cluster for a group only beyond the
/// whole box. On joint's barycentres these groups made the field 8% faster.
pub fn group_order(points: &[DVec3], sizes: &[usize]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    split_groups(points, &mut order, sizes);
    order
}

/// Runs longer than this are split with their halves in parallel.
const PARALLEL_SPLIT: usize = 4096;

fn split_groups(points: &[DVec3], order: &mut [u32], sizes: &[usize]) {
    let Some(&size) = sizes.first() else {
        return;
    };
    let size = size.max(1);
    if order.len() <= size {
        split_groups(points, order, &sizes[1..]);
        return;
    }
    let (lo, hi) = order.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &i| (lo.min(points[i as usize]), hi.max(points[i as usize])),
    );
    let axis = (hi - lo).max_position();
    let mid = order.len().div_ceil(size) / 2 * size;
    order.select_nth_unstable_by(mid, |&a, &b| {
        points[a as usize][axis].total_cmp(&points[b as usize][axis])
    });
    let (left, right) = order.split_at_mut(mid);
    // Why in parallel above a few thousand points: the batch's threads wait
    // for this order, and the top splits touch every point.
    if left.len() + right.len() > PARALLEL_SPLIT {
        rayon::join(
            || split_groups(points, left, sizes),
            || split_groups(points, right, sizes),
        );
    } else {
        split_groups(points, left, sizes);
        split_groups(points, right, sizes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_in_exactly_one_leaf_and_boxes_nest() {
        let boxes: Vec<(DVec3, DVec3)> = (0..1000)
            .map(|i| {
                let c = DVec3::new(
                    (i as f64 * 0.37).sin(),
                    (i as f64 * 0.11).cos(),
                    i as f64 * 1e-3,
                );
                (c - 0.01, c + 0.01)
            })
            .collect();
        let bvh = Bvh::build(&boxes, 4);
        let mut seen = vec![0; boxes.len()];
        for node in &bvh.nodes {
            if node.is_leaf() {
                assert!(node.count <= 4);
                for slot in node.first..node.first + node.count {
                    let f = bvh.order[slot as usize] as usize;
                    seen[f] += 1;
                    assert!(node.lo.cmple(boxes[f].0).all() && node.hi.cmpge(boxes[f].1).all());
                }
            } else {
                for c in [node.first, node.first + 1] {
                    let child = &bvh.nodes[c as usize];
                    assert!(node.lo.cmple(child.lo).all() && node.hi.cmpge(child.hi).all());
                }
            }
        }
        assert!(seen.iter().all(|&n| n == 1));
    }

    #[test]
    fn near_query_matches_brute_force() {
        let boxes: Vec<(DVec3, DVec3)> = (0..500)
            .map(|i| {
                let c = DVec3::new(
                    (i as f64 * 0.7).sin(),
                    (i as f64 * 0.3).cos(),
                    (i as f64 * 0.9).sin(),
                );
                (c - 0.02, c + 0.02)
            })
            .collect();
        let bvh = Bvh::build(&boxes, 3);
        let q = DVec3::new(0.1, 0.2, -0.1);
        let mut found = Vec::new();
        bvh.for_each_near(q, 0.4, &mut Vec::new(), |slot| found.push(bvh.order[slot]));
        found.sort_unstable();
        let before = found.len();
        found.dedup();
        assert_eq!(before, found.len(), "an item was visited twice");
        let within = |i: u32, r: f64| {
            let (lo, hi) = boxes[i as usize];
            (lo - q).max(q - hi).max(DVec3::ZERO).length() <= r
        };
        // Everything within the radius is found ...
        for i in 0..boxes.len() as u32 {
            if within(i, 0.4) {
                assert!(found.binary_search(&i).is_ok(), "item {i} missed");
            }
        }
        // ... and nothing from far away (leaves are small).
        assert!(found.iter().all(|&i| within(i, 1.0)));
        assert!(found.len() < boxes.len());
    }

    #[test]
    fn group_order_cuts_a_grid_into_square_runs() {
        let points: Vec<DVec3> = (0..64 * 64)
            .map(|i| DVec3::new((i % 64) as f64, (i / 64) as f64, 0.0))
            .collect();
        let order = group_order(&points, &[16, 4]);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert!(sorted.iter().enumerate().all(|(i, &v)| v as usize == i));
        for (size, side) in [(16, 3.0), (4, 1.0)] {
            for run in order.chunks(size) {
                let (lo, hi) = run.iter().fold(
                    (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
                    |(lo, hi), &i| (lo.min(points[i as usize]), hi.max(points[i as usize])),
                );
                assert!(
                    (hi - lo).max_element() <= side,
                    "run of {size}: {lo} .. {hi}"
                );
            }
        }
        // Short inputs and a count that is no multiple of the run size.
        assert_eq!(group_order(&points[..3], &[16, 4]).len(), 3);
        let odd = group_order(&points[..1001], &[16, 4]);
        assert_eq!(odd.len(), 1001);
    }
}
