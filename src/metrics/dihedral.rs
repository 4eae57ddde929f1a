//! Dihedral deviation: how much the creases of the input changed in the output.
//!
//! The angle is signed (convex and concave creases of equal opening differ),
//! `theta = atan2((n_f x n_g) . e_f, n_f . n_g)` with `e_f` the shared edge
//! as it runs in face `f`, so a crease that flips from convex to concave is a
//! large deviation rather than zero.
//!
//! Two references: the input's own angle (the paper's measure), and the
//! angle the exact offset has where the output puts the crease
//! (`offset_crease_angles.rs`), which differs from the input's where a face
//! beside the crease is curved.

use super::crease_curves::{CurveDeviation, WORST_CURVES, curve_deviations};
use super::error::{MetricsError, check_same_connectivity};
use super::offset_crease_angles::{offset_crease_angles, reference_patches};
use super::signed_angle::signed_dihedral_angle;
use super::stats::percentile_sorted;
use crate::mesh::{Topology, TriMesh, feature_edges};
use serde::Serialize;

/// Deviation of the dihedral angles on the input's feature edges.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DihedralDeviation {
    /// Dihedral angle (degrees) above which an input edge is a feature edge
    /// (when the input has no patch ids; otherwise patch boundaries are).
    pub feature_angle_deg: f64,
    /// Feature edges measured.
    pub edges: usize,
    /// Feature edges skipped because a face is degenerate in either mesh.
    pub skipped: usize,
    /// Mean of |angle_out - angle_in|, degrees (0 without edges).
    pub mean_deg: f64,
    /// 95th percentile, degrees.
    pub p95_deg: f64,
    /// Maximum, degrees.
    pub max_deg: f64,
    /// The edge (index in the input's topology) with the maximum deviation.
    pub max_edge: Option<u32>,
    /// Per measured edge: `(edge, deviation in degrees)`; not in JSON.
    #[serde(skip)]
    pub per_edge: Vec<(u32, f64)>,
    /// The same over the feature edges that the exact offset by the target
    /// keeps as creases (`kept_creases.rs`); `None` without a target.
    pub kept: Option<DeviationSummary>,
    /// |angle_out - angle of the exact offset there| over the measured edges
    /// (`offset_crease_angles.rs`); `left_out` counts edges without a
    /// reference (a patch whose normals cancel).
    pub vs_offset: DeviationSummary,
    /// The same over the kept creases; `None` without a target.
    pub vs_offset_kept: Option<DeviationSummary>,
    /// Per edge with a reference: `(edge, deviation from the exact offset's
    /// angle in degrees)`; not in JSON.
    #[serde(skip)]
    pub per_edge_vs_offset: Vec<(u32, f64)>,
    /// Per entry of `per_edge`: whether the exact offset by the target keeps
    /// that crease (`kept_creases.rs`); `None` without a target. Not in JSON.
    #[serde(skip)]
    pub per_edge_kept: Option<Vec<bool>>,
    /// The feature curves that account for most of the mean, worst first
    /// (at most [`WORST_CURVES`]; `crease_curves.rs`).
    pub curves: Vec<CurveDeviation>,
    /// Per entry of `per_edge`: the rank of its curve among all curves (0:
    /// the worst). Not in JSON.
    #[serde(skip)]
    pub per_edge_curve: Vec<usize>,
}

/// Mean, p95 and maximum of the deviation over a subset of the feature edges.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DeviationSummary {
    /// Edges in the subset.
    pub edges: usize,
    /// Measured feature edges left out of it.
    pub left_out: usize,
    /// Mean of |angle_out - angle_in|, degrees (0 without edges).
    pub mean_deg: f64,
    /// 95th percentile, degrees.
    pub p95_deg: f64,
    /// Maximum, degrees.
    pub max_deg: f64,
}

impl DihedralDeviation {
    /// Records which creases the exact offset keeps (`kept`: one flag per
    /// entry of `per_edge`) and counts them in the curves.
    /// The curves' ranks do not depend on it, so only their counts change.
    pub fn set_kept(&mut self, kept: Vec<bool>) {
        for c in &mut self.curves {
            c.kept = Some(0);
        }
        for (_, &rank) in kept.iter().zip(&self.per_edge_curve).filter(|(k, _)| **k) {
            // `curves` holds the worst ones in rank order: rank r is entry r.
            if let Some(count) = self.curves.get_mut(rank).and_then(|c| c.kept.as_mut()) {
                *count += 1;
            }
        }
        self.per_edge_kept = Some(kept);
    }

    /// The deviation from the input's angles over the measured edges for
    /// which `keep(edge)` holds.
    pub fn summary_where(&self, keep: impl Fn(u32) -> bool) -> DeviationSummary {
        summary_of(&self.per_edge, self.per_edge.len(), keep)
    }

    /// The deviation from the exact offset's angles over the measured edges
    /// for which `keep(edge)` holds (`left_out` counts the other measured
    /// edges, those without a reference included).
    pub fn vs_offset_where(&self, keep: impl Fn(u32) -> bool) -> DeviationSummary {
        summary_of(&self.per_edge_vs_offset, self.per_edge.len(), keep)
    }
}

/// Summary of the deviations in `per_edge` whose edge passes `keep`, out of
/// `measured` edges in all.
fn summary_of(
    per_edge: &[(u32, f64)],
    measured: usize,
    keep: impl Fn(u32) -> bool,
) -> DeviationSummary {
    let mut sorted: Vec<f64> = per_edge
        .iter()
        .filter(|(e, _)| keep(*e))
        .map(|p| p.1)
        .collect();
    sorted.sort_unstable_by(f64::total_cmp);
    let (mean_deg, p95_deg, max_deg) = summary_sorted(&sorted);
    DeviationSummary {
        edges: sorted.len(),
        left_out: measured - sorted.len(),
        mean_deg,
        p95_deg,
        max_deg,
    }
}

/// |b - a| in degrees, wrapped: +179 and -179 are 2 degrees apart.
fn angle_difference(a: f64, b: f64) -> f64 {
    let d = (b - a).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// Mean, 95th percentile and maximum of sorted values (zeros when empty).
fn summary_sorted(sorted: &[f64]) -> (f64, f64, f64) {
    if sorted.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    (
        sorted.iter().sum::<f64>() / sorted.len() as f64,
        percentile_sorted(sorted, 95.0),
        sorted[sorted.len() - 1],
    )
}

/// |angle_out - angle_in| in degrees for every feature edge of `input`
/// (at `feature_angle_deg`, or its patch boundaries), measured in `output`
/// with the same connectivity (`topo` is the topology of both), and
/// |angle_out - the exact offset's angle there| (`vs_offset`).
///
/// Errors: the meshes do not share connectivity.
pub fn dihedral_deviation(
    input: &TriMesh,
    output: &TriMesh,
    topo: &Topology,
    feature_angle_deg: f64,
) -> Result<DihedralDeviation, MetricsError> {
    check_same_connectivity(input, output)?;
    let features = feature_edges(input, topo, feature_angle_deg);
    let measured: Vec<(u32, f64, f64)> = features
        .iter()
        .filter_map(|&e| {
            let a = signed_dihedral_angle(input, topo, e as usize)?;
            let b = signed_dihedral_angle(output, topo, e as usize)?;
            Some((e, a, b))
        })
        .collect();
    let per_edge: Vec<(u32, f64)> = measured
        .iter()
        .map(|&(e, a, b)| (e, angle_difference(a, b)))
        .collect();
    let edges: Vec<u32> = measured.iter().map(|m| m.0).collect();
    let patches = reference_patches(input, topo, feature_angle_deg);
    let reference = offset_crease_angles(input, output, topo, &patches, &edges)?;
    let per_edge_vs_offset: Vec<(u32, f64)> = measured
        .iter()
        .zip(reference)
        .filter_map(|(&(e, _, b), r)| Some((e, angle_difference(r?, b))))
        .collect();
    let mut sorted: Vec<f64> = per_edge.iter().map(|p| p.1).collect();
    sorted.sort_unstable_by(f64::total_cmp);
    let max_edge = per_edge
        .iter()
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map(|p| p.0);
    let n = sorted.len();
    let (mean_deg, p95_deg, max_deg) = summary_sorted(&sorted);
    let vs_offset = summary_of(&per_edge_vs_offset, n, |_| true);
    let mut deviation = DihedralDeviation {
        feature_angle_deg,
        edges: n,
        skipped: features.len() - n,
        mean_deg,
        p95_deg,
        max_deg,
        max_edge,
        per_edge,
        kept: None,
        vs_offset,
        vs_offset_kept: None,
        per_edge_vs_offset,
        per_edge_kept: None,
        curves: Vec::new(),
        per_edge_curve: Vec::new(),
    };
    let (mut curves, ranks) = curve_deviations(input, topo, &deviation.per_edge);
    curves.truncate(WORST_CURVES);
    deviation.curves = curves;
    deviation.per_edge_curve = ranks;
    Ok(deviation)
}
