//! The one depth-first walk over a [`Bvh`] that every spatial query shares:
//! nearest points, ray casts, range and box queries, and the field's treecode.

use super::bvh::{Bvh, BvhNode};

/// A query that walks a [`Bvh`]: it decides at each node it reaches whether
/// to go in, and does its work at the leaves.
///
/// Implementations keep their own state (a best distance so far, sums), so
/// a node's test can use what earlier leaves found.
pub trait Traversal {
    /// Called when a node is reached (`index` into [`Bvh::nodes`]): `false`
    /// skips the node and everything below it, e.g. a box beyond the current
    /// best distance, or a far cluster the query has just taken whole.
    fn enter(&mut self, index: u32, node: &BvhNode) -> bool;

    /// Does the work of a leaf that [`Traversal::enter`] let in: its items
    /// are `bvh.order[node.first..node.first + node.count]`.
    fn leaf(&mut self, index: u32, node: &BvhNode);

    /// The order key of a node about to be stacked (a squared distance, a
    /// ray parameter): of two siblings the smaller key is reached first, the
    /// first child on a tie. `None` (the default) keeps the storage order,
    /// second child first, for queries that visit every hit anyway.
    ///
    /// Why: a nearest query that reaches the nearer child first tightens its
    /// bound early and prunes most of the other.
    #[inline]
    fn order_key(&self, _node: &BvhNode) -> Option<f64> {
        None
    }
}

impl Bvh {
    /// Walks the hierarchy depth first with `query` (see [`Traversal`]).
    /// `stack` is scratch space, reused between calls so hot loops do not
    /// allocate; it is cleared first.
    ///
    /// Always inlined, so the field's treecode, compiled per instruction set,
    /// keeps its walk in the same compiled version.
    #[inline(always)]
    pub fn traverse(&self, stack: &mut Vec<u32>, query: &mut impl Traversal) {
        stack.clear();
        if self.nodes.is_empty() {
            return;
        }
        stack.push(0);
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            if !query.enter(i, node) {
                continue;
            }
            if node.is_leaf() {
                query.leaf(i, node);
                continue;
            }
            let (a, b) = (node.first, node.first + 1);
            let keys = query
                .order_key(&self.nodes[a as usize])
                .zip(query.order_key(&self.nodes[b as usize]));
            // Pushed last is popped first.
            match keys {
                Some((ka, kb)) if ka > kb => stack.extend([a, b]),
                Some(_) => stack.extend([b, a]),
                None => stack.extend([a, b]),
            }
        }
    }

    /// Calls `visit(slot)` (an index into [`Bvh::order`]) for every item of every
    /// leaf whose box lies within `radius` of `q`: a superset of the items within
    /// `radius`, each visited once. `stack` is scratch space reused between calls.
    pub fn for_each_near(
        &self,
        q: glam::DVec3,
        radius: f64,
        stack: &mut Vec<u32>,
        visit: impl FnMut(usize),
    ) {
        struct Near<F> {
            q: glam::DVec3,
            r2: f64,
            visit: F,
        }
        impl<F: FnMut(usize)> Traversal for Near<F> {
            #[inline]
            fn enter(&mut self, _: u32, node: &BvhNode) -> bool {
                node.distance_squared(self.q) <= self.r2
            }
            #[inline]
            fn leaf(&mut self, _: u32, node: &BvhNode) {
                for slot in node.first..node.first + node.count {
                    (self.visit)(slot as usize);
                }
            }
        }
        self.traverse(
            stack,
            &mut Near {
                q,
                r2: radius * radius,
                visit,
            },
        );
    }

    /// Calls `visit(slot)` for every item of every leaf whose box overlaps the
    /// closed box `(lo, hi)` (touching counts). `stack` is scratch space.
    pub fn for_each_overlapping(
        &self,
        lo: glam::DVec3,
        hi: glam::DVec3,
        stack: &mut Vec<u32>,
        visit: impl FnMut(usize),
    ) {
        struct Overlap<F> {
            lo: glam::DVec3,
            hi: glam::DVec3,
            visit: F,
        }
        impl<F: FnMut(usize)> Traversal for Overlap<F> {
            #[inline]
            fn enter(&mut self, _: u32, node: &BvhNode) -> bool {
                node.lo.cmple(self.hi).all() && self.lo.cmple(node.hi).all()
            }
            #[inline]
            fn leaf(&mut self, _: u32, node: &BvhNode) {
                for slot in node.first..node.first + node.count {
                    (self.visit)(slot as usize);
                }
            }
        }
        self.traverse(stack, &mut Overlap { lo, hi, visit });
    }

    /// The item nearest to `q` by `closest(slot)`, the point of the item at
    /// `slot` (an index into [`Bvh::order`]) closest to `q`: that slot and
    /// point; `None` for an empty hierarchy or when `closest` rejects every
    /// item (by returning `None`).
    /// Leaves are reached nearest box first, and a box no nearer than the
    /// best so far is skipped. On equal distances the first item found wins.
    pub fn nearest(
        &self,
        q: glam::DVec3,
        stack: &mut Vec<u32>,
        closest: impl FnMut(usize) -> Option<glam::DVec3>,
    ) -> Option<(usize, glam::DVec3)> {
        struct Nearest<F> {
            q: glam::DVec3,
            best2: f64,
            found: Option<(usize, glam::DVec3)>,
            closest: F,
        }
        impl<F: FnMut(usize) -> Option<glam::DVec3>> Traversal for Nearest<F> {
            #[inline]
            fn enter(&mut self, _: u32, node: &BvhNode) -> bool {
                node.distance_squared(self.q) < self.best2
            }
            #[inline]
            fn leaf(&mut self, _: u32, node: &BvhNode) {
                for slot in node.first..node.first + node.count {
                    if let Some(p) = (self.closest)(slot as usize) {
                        let d2 = p.distance_squared(self.q);
                        if d2 < self.best2 {
                            self.best2 = d2;
                            self.found = Some((slot as usize, p));
                        }
                    }
                }
            }
            #[inline]
            fn order_key(&self, node: &BvhNode) -> Option<f64> {
                Some(node.distance_squared(self.q))
            }
        }
        let mut query = Nearest {
            q,
            best2: f64::INFINITY,
            found: None,
            closest,
        };
        self.traverse(stack, &mut query);
        query.found
    }
}
