//! Signed distance of every output vertex to the input surface, summarised
//! separately for smooth-region and feature vertices (paper Fig. 10), and for
//! the miter zone between them (ours).
//!
//! The miter zone: a mitered offset keeps a convex crease sharp, where the
//! exact offset rounds it into a cylinder of radius `|t|` about the crease.
//! The two differ exactly where the closest input point is on a crease (or
//! a corner): there the mitered surface is the moved face planes, farther
//! than `|t|` from the input by design (up to `|t| / cos(theta / 2)` at a
//! crease of dihedral `theta`). A smooth vertex that the relaxation slides
//! into that wedge is not off its plane; counting its plain distance as a
//! smooth-region error would blame the offset for being sharp (featuretype
//! at +2%: 1,554 such vertices put the smooth p95 at 1.143 of the target
//! while every one of them lay within 3% of its face's moved plane). So the
//! zone is summarised on its own, by the distance to the mitered offset:
//! the farthest of the planes of the faces that meet at the closest point
//! (the nearest, on the negative side).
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
use super::kept_surface::kept_vertices_with;
use super::stats::{Histogram, Summary};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::mesh::{Topology, TriMesh, feature_edges};
use crate::spatial::{ClosestPoint, SurfaceLocator, closest_point_on_segment};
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
    /// Vertices on no input feature edge whose closest input point is off the
    /// feature edges too.
    pub smooth: DistanceStats,
    /// Vertices on no input feature edge whose closest input point lies on a
    /// feature edge or vertex: the wedge where a mitered offset differs from
    /// the exact one (module doc). Their distances here are to the mitered
    /// offset (the extreme of the face planes meeting at that point), not
    /// to the input surface; `all` has the latter.
    pub miter_zone: DistanceStats,
    /// Vertices on at least one input feature edge.
    pub feature: DistanceStats,
    /// With a target: the `smooth` vertices whose offset point along their
    /// normal the exact offset keeps ([`super::kept_vertices`]), i.e. the smooth
    /// region less where the exact offset has no surface for the vertex.
    pub smooth_kept: Option<KeptSmoothDistances>,
    /// Signed distance of every output vertex (NaN for unused vertices); not in JSON.
    #[serde(skip)]
    pub signed: Vec<f64>,
    /// Each vertex's class (`None` for unused vertices); not in JSON.
    #[serde(skip)]
    pub class: Vec<Option<VertexClass>>,
    /// Mitered distance of each vertex in the miter zone (`None` elsewhere); not in JSON.
    #[serde(skip)]
    pub mitered: Vec<Option<f64>>,
    /// With a target, whether the exact offset keeps each vertex's offset
    /// point ([`super::kept_vertices`]; empty without one); not in JSON.
    #[serde(skip)]
    pub kept: Vec<bool>,
}

/// The smooth-region distances over the vertices the exact offset keeps.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KeptSmoothDistances {
    /// Smooth vertices left out: the exact offset has no surface where their
    /// normal takes them.
    pub left_out: usize,
    /// The distances of the others.
    pub stats: DistanceStats,
}

/// Closest points are "on" an edge or vertex within this share of the
/// input's major axis: the closest-point routine clamps onto an edge
/// exactly, so only rounding separates them.
const ON_FEATURE_TOLERANCE: f64 = 1e-9;

/// Signed distance (model units) from each of `points` to the surface of
/// `input`, positive on the side its normals point to (outside, for a closed
/// part that faces outward), as `wnoffset offset` moves for a positive
/// distance; points within 1e-3 of the sign field's sigma of the surface (i.e.
/// on it, up to rounding) get a non-negative distance. Errors: a malformed or
/// empty input.
pub fn signed_distances(input: &TriMesh, points: &[DVec3]) -> Result<Vec<f64>, MetricsError> {
    check_mesh(input)?;
    Ok(closest_and_signed(input, &SurfaceLocator::new(input), points)?.1)
}

/// [`signed_distances`] and each point's closest input point (`None` where
/// the input has no valid face), `locator` being over `input` (checked).
fn closest_and_signed(
    input: &TriMesh,
    locator: &SurfaceLocator,
    points: &[DVec3],
) -> Result<(Vec<Option<ClosestPoint>>, Vec<f64>), MetricsError> {
    if input.faces.is_empty() {
        return Err(MetricsError::EmptyMesh);
    }
    let closest: Vec<Option<ClosestPoint>> =
        points.par_iter().map(|&p| locator.closest(p)).collect();
    let unsigned: Vec<f64> = closest
        .iter()
        .map(|c| c.map_or(f64::NAN, |c| c.distance))
        .collect();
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
        .chain(
            off.iter()
                .map(|&i| closest[i].map_or(points[i], |c| c.point)),
        )
        .collect();
    let w = gwn.values(&queries);
    let (at_point, on_surface) = w.split_at(off.len());
    let mut signed = unsigned;
    for ((&i, &wq), &wc) in off.iter().zip(at_point).zip(on_surface) {
        if wq > wc {
            signed[i] = -signed[i];
        }
    }
    Ok((closest, signed))
}

/// Which of the three summaries of [`VertexDistances`] a used vertex goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexClass {
    /// On no input feature edge, closest to the input off its feature edges.
    Smooth,
    /// On no input feature edge, closest to a feature edge or vertex.
    MiterZone,
    /// On an input feature edge.
    Feature,
}

impl VertexClass {
    /// The class as one lower-case word (`smooth`, `miter`, `feature`).
    pub fn name(self) -> &'static str {
        match self {
            VertexClass::Smooth => "smooth",
            VertexClass::MiterZone => "miter",
            VertexClass::Feature => "feature",
        }
    }
}

/// The input's feature edges and vertices, for placing closest points.
struct Features<'a> {
    mesh: &'a TriMesh,
    topo: &'a Topology,
    /// One flag per edge of `topo`.
    edge: &'a [bool],
    /// One flag per vertex: on a feature edge.
    vertex: &'a [bool],
    /// Model units within which a closest point is on an edge or vertex.
    tolerance: f64,
}

impl Features<'_> {
    /// Distance from `p` (signed distance `signed` to the input) to the
    /// mitered offset, when its closest point `c` is on a feature edge or
    /// vertex: the largest signed distance to the planes of the faces that
    /// meet there (the smallest, for `signed < 0`); `None` elsewhere.
    fn mitered_distance(&self, p: DVec3, c: &ClosestPoint, signed: f64) -> Option<f64> {
        let tri = *self.mesh.faces.get(c.face)?;
        let corner = tri.iter().copied().find(|&v| {
            self.vertex[v as usize]
                && self.mesh.positions[v as usize].distance(c.point) <= self.tolerance
        });
        let faces: &[u32] = if let Some(v) = corner {
            self.topo.vertex_faces(v as usize)
        } else {
            let e = (0..3).find_map(|i| {
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                let (pa, pb) = (
                    self.mesh.positions[a as usize],
                    self.mesh.positions[b as usize],
                );
                let e = self.topo.find_edge(a, b)?;
                (self.edge[e]
                    && c.point.distance(closest_point_on_segment(c.point, pa, pb))
                        <= self.tolerance)
                    .then_some(e)
            })?;
            self.topo.edge_faces(e)
        };
        let planes = faces.iter().filter_map(|&f| {
            let n = self.mesh.face_normal(f as usize);
            let a = self.mesh.positions[self.mesh.faces[f as usize][0] as usize];
            (n != DVec3::ZERO).then(|| n.dot(p - a))
        });
        let extreme = if signed >= 0.0 {
            planes.fold(f64::NEG_INFINITY, f64::max)
        } else {
            planes.fold(f64::INFINITY, f64::min)
        };
        extreme.is_finite().then_some(extreme)
    }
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
    let mut is_feature_edge = vec![false; input_topo.num_edges()];
    for e in feature_edges(input, input_topo, feature_angle_deg) {
        is_feature_edge[e as usize] = true;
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
    check_mesh(input)?;
    let locator = SurfaceLocator::new(input);
    let (closest, mut signed) = closest_and_signed(input, &locator, &output.positions)?;
    for (d, u) in signed.iter_mut().zip(&used) {
        if !u {
            *d = f64::NAN;
        }
    }
    let features = Features {
        mesh: input,
        topo: input_topo,
        edge: &is_feature_edge,
        vertex: &is_feature,
        tolerance: ON_FEATURE_TOLERANCE * input.major_axis(),
    };
    let mitered: Vec<Option<f64>> = (0..output.num_vertices())
        .into_par_iter()
        .map(|v| {
            let c = closest[v].as_ref()?;
            (used[v] && !is_feature[v])
                .then(|| features.mitered_distance(output.positions[v], c, signed[v]))
                .flatten()
        })
        .collect();
    let class: Vec<Option<VertexClass>> = (0..output.num_vertices())
        .map(|v| {
            used[v].then_some(if is_feature[v] {
                VertexClass::Feature
            } else if mitered[v].is_some() {
                VertexClass::MiterZone
            } else {
                VertexClass::Smooth
            })
        })
        .collect();
    let pick = |want: VertexClass| -> Vec<f64> {
        (0..output.num_vertices())
            .filter(|&v| class[v] == Some(want))
            .map(|v| mitered[v].unwrap_or(signed[v]))
            .collect()
    };
    let all: Vec<f64> = signed
        .iter()
        .zip(&used)
        .filter(|(_, u)| **u)
        .map(|(d, _)| *d)
        .collect();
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
    let kept = target.map_or_else(Vec::new, |t| kept_vertices_with(input, &locator, t));
    let smooth_kept = target.map(|_| {
        let smooth: Vec<usize> = (0..output.num_vertices())
            .filter(|&v| class[v] == Some(VertexClass::Smooth))
            .collect();
        let values: Vec<f64> = smooth
            .iter()
            .filter(|&&v| kept.get(v).copied().unwrap_or(false))
            .map(|&v| signed[v])
            .collect();
        KeptSmoothDistances {
            left_out: smooth.len() - values.len(),
            stats: stats(values),
        }
    });
    Ok(VertexDistances {
        target,
        feature_angle_deg,
        all: stats(all),
        smooth: stats(pick(VertexClass::Smooth)),
        smooth_kept,
        miter_zone: stats(pick(VertexClass::MiterZone)),
        feature: stats(pick(VertexClass::Feature)),
        signed,
        class,
        mitered,
        kept,
    })
}
