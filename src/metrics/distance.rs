//! Signed distance of every output vertex to the input surface, summarised
//! separately for smooth-region and feature vertices (paper Fig. 10).
//!
//! The distance is exact point-to-triangle (closest point through a BVH);
//! its sign comes from the input's plain generalized winding number, which
//! also works for open and self-intersecting inputs where an inside/outside
//! by normals is ill-defined. A point is on the positive side when its winding
//! number is below the one at its closest surface point: the winding number
//! drops by one across the surface in the direction its normals point to, so
//! this is the side of the normals (outside, for a closed part that faces
//! outward) for every orientation, open surface and assembly layer alike.

use super::error::{MetricsError, check_mesh, check_same_connectivity};
use super::stats::{Histogram, Summary};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::mesh::{SurfaceLocator, Topology, TriMesh, feature_edges};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// Smoothing width, relative to the input's major axis, that turns the
/// smoothed winding number into the plain one: 1e-7 of the part is far below
/// any distance worth signing, and points closer than that get distance ~0.
pub const PLAIN_GWN_SIGMA: f64 = 1e-7;

/// Multipole acceptance ratio of the sign field (see `FieldOptions::beta`):
/// 1.5 instead of the default 2. Its error (measured: 3.5e-4 at joint's
/// barycentres, treecode alone) cannot move W across 1/2 away from the surface.
pub const SIGN_FIELD_BETA: f64 = 1.5;

/// Number of histogram bins of a [`VertexDistances`].
pub const HISTOGRAM_BINS: usize = 32;

/// Statistics of one set of signed distances.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DistanceStats {
    /// Order statistics in model units; `None` when the set is empty.
    pub summary: Option<Summary>,
    /// The same divided by the target distance, when a target was given.
    pub relative: Option<Summary>,
    /// Counts over the range of all vertices' distances (model units), so the
    /// smooth and feature histograms share their bins.
    pub histogram: Histogram,
}

/// Signed distances of the output vertices to the input surface.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VertexDistances {
    /// The target distance (model units) the relative figures divide by.
    pub target: Option<f64>,
    /// Dihedral angle (degrees) above which an input edge is a feature edge
    /// (when the input has no patch ids; otherwise patch boundaries are).
    pub feature_angle_deg: f64,
    /// Every vertex used by a face.
    pub all: DistanceStats,
    /// Vertices on no input feature edge.
    pub smooth: DistanceStats,
    /// Vertices on at least one input feature edge.
    pub feature: DistanceStats,
    /// Signed distance of every output vertex (NaN for unused vertices); not in JSON.
    #[serde(skip)]
    pub signed: Vec<f64>,
    /// Whether each vertex lies on an input feature edge; not in JSON.
    #[serde(skip)]
    pub is_feature: Vec<bool>,
}

/// Signed distance (model units) from each of `points` to the surface of
/// `input`, positive on the side its normals point to (outside, for a closed
/// part that faces outward), as `wnoffset offset` moves for a positive
/// distance; points within 1e-3 of the sign field's sigma of the surface (i.e.
/// on it, up to rounding) get a non-negative distance. Errors: a malformed or
/// empty input.
pub fn signed_distances(input: &TriMesh, points: &[DVec3]) -> Result<Vec<f64>, MetricsError> {
    check_mesh(input)?;
    if input.faces.is_empty() {
        return Err(MetricsError::EmptyMesh);
    }
    let locator = SurfaceLocator::new(input);
    let closest: Vec<(f64, DVec3)> = points
        .par_iter()
        .map(|&p| {
            locator
                .closest(p)
                .map_or((f64::NAN, p), |c| (c.distance, c.point))
        })
        .collect();
    let unsigned: Vec<f64> = closest.iter().map(|c| c.0).collect();
    let sigma = PLAIN_GWN_SIGMA * input.major_axis().max(f64::MIN_POSITIVE);
    // Only the side is wanted (W near 0 or 1 away from the surface), so the
    // far field may be summarised more eagerly than the default's 1e-4 accuracy.
    let options = FieldOptions {
        beta: SIGN_FIELD_BETA,
        ..FieldOptions::default()
    };
    let gwn = SmoothedWindingNumber::new(input, sigma, options)?;
    // Points on the surface (rounding-level distances) have W = 1/2 and no
    // side: they keep +d, which also spares their field evaluations.
    let on_surface = 1e-3 * sigma;
    let off: Vec<usize> = (0..points.len())
        .filter(|&i| unsigned[i] > on_surface)
        .collect();
    // Each point's winding number, then the one at its closest point: the
    // surface's own value there (the mean of its two sides), which is 1/2 on
    // a closed part facing outward, -1/2 on one facing inward, and 3/2 on a
    // part buried in another one.
    let queries: Vec<DVec3> = off
        .iter()
        .map(|&i| points[i])
        .chain(off.iter().map(|&i| closest[i].1))
        .collect();
    let w = gwn.values(&queries);
    let (at_point, on_surface) = w.split_at(off.len());
    let mut signed = unsigned;
    for ((&i, &wq), &wc) in off.iter().zip(at_point).zip(on_surface) {
        if wq > wc {
            signed[i] = -signed[i];
        }
    }
    Ok(signed)
}

/// Distances of the vertices of `output` (the offset of `input`, same
/// connectivity) to the surface of `input` (topology `input_topo`), split by
/// the input's feature edges at `feature_angle_deg`, and relative to
/// `target` (model units, signed: negative for an inward offset) when given.
///
/// Errors: the meshes do not share connectivity, or the input is empty.
pub fn vertex_distances(
    input: &TriMesh,
    input_topo: &Topology,
    output: &TriMesh,
    feature_angle_deg: f64,
    target: Option<f64>,
) -> Result<VertexDistances, MetricsError> {
    check_same_connectivity(input, output)?;
    let target = target.filter(|t| t.is_finite() && *t != 0.0);
    let mut is_feature = vec![false; input.num_vertices()];
    for e in feature_edges(input, input_topo, feature_angle_deg) {
        for v in input_topo.edge(e as usize) {
            if let Some(f) = is_feature.get_mut(v as usize) {
                *f = true;
            }
        }
    }
    let mut used = vec![false; output.num_vertices()];
    for tri in &output.faces {
        for &v in tri {
            used[v as usize] = true;
        }
    }
    let mut signed = signed_distances(input, &output.positions)?;
    for (d, u) in signed.iter_mut().zip(&used) {
        if !u {
            *d = f64::NAN;
        }
    }
    let pick = |want: Option<bool>| -> Vec<f64> {
        signed
            .iter()
            .zip(&is_feature)
            .zip(&used)
            .filter(|&((_, &feat), &u)| u && want.is_none_or(|w| w == feat))
            .map(|((&d, _), _)| d)
            .collect()
    };
    let all = pick(None);
    let (lo, hi) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &d| {
            (lo.min(d), hi.max(d))
        });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
    let stats = |values: Vec<f64>| {
        let summary = Summary::of(&values);
        DistanceStats {
            relative: summary.zip(target).map(|(s, t)| s.scaled(t)),
            summary,
            histogram: Histogram::new(&values, lo, hi, HISTOGRAM_BINS),
        }
    };
    Ok(VertexDistances {
        target,
        feature_angle_deg,
        all: stats(all),
        smooth: stats(pick(Some(false))),
        feature: stats(pick(Some(true))),
        signed,
        is_feature,
    })
}
