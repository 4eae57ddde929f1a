//! Dihedral deviation per feature curve: where an offset loses its creases (ours).
//!
//! A row's dihedral mean says how much the creases changed, not where. On
//! featuretype at +2% (2,582 feature edges) half of the mean sat on the two
//! curves of one S-shaped step whose wall turns tighter than the offset, and
//! the rest was spread over sixteen hole rims; finding that took a CSV and a
//! script. The measured feature edges are chained into curves through the
//! vertices where exactly two of them meet and the line turns by less than
//! [`CURVE_BREAK_ANGLE_DEG`], and each curve's share of the mean is its
//! deviations' sum over the number of measured edges, so the shares of all
//! curves add up to the row's mean.

use super::signed_angle::signed_dihedral_angle;
use crate::mesh::{Topology, TriMesh};
use glam::DVec3;
use serde::Serialize;

/// A curve ends at a vertex where its line turns by more than this
/// (degrees). Why 60: a hole tessellated with six segments or more stays one
/// curve, while a polygon's corners (90 degrees and sharper) split it into
/// its sides, whose figures differ.
pub const CURVE_BREAK_ANGLE_DEG: f64 = 60.0;

/// The curves [`crate::metrics::DihedralDeviation::curves`] keeps: the worst ten.
pub const WORST_CURVES: usize = 10;

/// The dihedral deviation along one feature curve of the input.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurveDeviation {
    /// Rank by `share_deg`: 0 for the curve that accounts for most of the mean.
    pub rank: usize,
    /// Measured feature edges on the curve.
    pub edges: usize,
    /// Of them, the creases the exact offset keeps (`None` without a target).
    pub kept: Option<usize>,
    /// Mean deviation over the curve's edges, degrees.
    pub mean_deg: f64,
    /// Largest deviation on the curve, degrees.
    pub max_deg: f64,
    /// The edge (index in the input's topology) with that deviation.
    pub max_edge: u32,
    /// The curve's part of [`DihedralDeviation::mean_deg`](crate::metrics::DihedralDeviation::mean_deg), degrees: the sum
    /// of its deviations over the number of measured edges.
    pub share_deg: f64,
    /// Mean signed dihedral angle of its edges in the input, degrees (> 0
    /// convex, < 0 concave).
    pub angle_in_deg: f64,
    /// Smallest corner of the bounding box of its vertices (input positions).
    pub min: [f64; 3],
    /// Largest corner of that box.
    pub max: [f64; 3],
}

/// The curve of each edge of `edges` (indices into `topo`, the topology of
/// `mesh`), as labels `0..n` in order of first appearance: edges are chained
/// through the vertices where exactly two of `edges` meet and the line turns
/// by at most [`CURVE_BREAK_ANGLE_DEG`].
pub fn feature_curves(mesh: &TriMesh, topo: &Topology, edges: &[u32]) -> Vec<u32> {
    let mut parent: Vec<usize> = (0..edges.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    // Per vertex: the first two of `edges` at it, and how many there are.
    let mut at: Vec<([usize; 2], u8)> = vec![([0; 2], 0); topo.num_vertices()];
    for (i, &e) in edges.iter().enumerate() {
        for v in topo.edge(e as usize) {
            if let Some(slot) = at.get_mut(v as usize) {
                if slot.1 < 2 {
                    slot.0[slot.1 as usize] = i;
                }
                slot.1 = slot.1.saturating_add(1);
            }
        }
    }
    let cos_break = CURVE_BREAK_ANGLE_DEG.to_radians().cos();
    let position = |v: u32| mesh.positions.get(v as usize).copied();
    for (v, &([i, j], count)) in at.iter().enumerate() {
        if count != 2 {
            continue;
        }
        let other = |k: usize| {
            let [a, b] = topo.edge(edges[k] as usize);
            if a as usize == v { b } else { a }
        };
        let (Some(p), Some(a), Some(b)) =
            (position(v as u32), position(other(i)), position(other(j)))
        else {
            continue;
        };
        // The line runs a -> p -> b; its turn is the angle between the two
        // segments' directions.
        let (d1, d2) = ((p - a).normalize_or_zero(), (b - p).normalize_or_zero());
        if d1 == DVec3::ZERO || d2 == DVec3::ZERO || d1.dot(d2) < cos_break {
            continue;
        }
        let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
        if ri != rj {
            parent[ri.max(rj)] = ri.min(rj);
        }
    }
    let mut label = vec![u32::MAX; edges.len()];
    let mut labels = Vec::with_capacity(edges.len());
    let mut next = 0;
    for i in 0..edges.len() {
        let r = root(&mut parent, i);
        if label[r] == u32::MAX {
            label[r] = next;
            next += 1;
        }
        labels.push(label[r]);
    }
    labels
}

/// Every feature curve of the measured edges `per_edge` (`(edge, deviation
/// in degrees)` of input `input` with topology `topo`), worst share first,
/// with `kept` still `None` ([`crate::metrics::DihedralDeviation::set_kept`]
/// counts them); and the rank of each measured edge's curve, in the order of
/// `per_edge`.
pub fn curve_deviations(
    input: &TriMesh,
    topo: &Topology,
    per_edge: &[(u32, f64)],
) -> (Vec<CurveDeviation>, Vec<usize>) {
    let edges: Vec<u32> = per_edge.iter().map(|p| p.0).collect();
    let labels = feature_curves(input, topo, &edges);
    let n = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
    let mut curves: Vec<CurveDeviation> = (0..n)
        .map(|_| CurveDeviation {
            rank: 0,
            edges: 0,
            kept: None,
            mean_deg: 0.0,
            max_deg: f64::NEG_INFINITY,
            max_edge: 0,
            share_deg: 0.0,
            angle_in_deg: 0.0,
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        })
        .collect();
    for (&(e, deviation), &l) in per_edge.iter().zip(&labels) {
        let c = &mut curves[l as usize];
        c.edges += 1;
        c.mean_deg += deviation;
        if deviation > c.max_deg {
            c.max_deg = deviation;
            c.max_edge = e;
        }
        c.angle_in_deg += signed_dihedral_angle(input, topo, e as usize).unwrap_or(0.0);
        for v in topo.edge(e as usize) {
            if let Some(p) = input.positions.get(v as usize) {
                for (k, x) in p.to_array().into_iter().enumerate() {
                    c.min[k] = c.min[k].min(x);
                    c.max[k] = c.max[k].max(x);
                }
            }
        }
    }
    let measured = per_edge.len().max(1) as f64;
    for c in &mut curves {
        c.share_deg = c.mean_deg / measured;
        c.mean_deg /= c.edges.max(1) as f64;
        c.angle_in_deg /= c.edges.max(1) as f64;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| curves[b].share_deg.total_cmp(&curves[a].share_deg));
    let mut rank_of = vec![0; n];
    for (rank, &c) in order.iter().enumerate() {
        rank_of[c] = rank;
        curves[c].rank = rank;
    }
    curves.sort_by_key(|c| c.rank);
    let ranks = labels.iter().map(|&l| rank_of[l as usize]).collect();
    (curves, ranks)
}
