//! All metrics of an (input, output) pair, or of one mesh, as one
//! serializable report.

use super::dihedral::{DihedralDeviation, dihedral_deviation};
use super::distance::{VertexDistances, vertex_distances};
use super::error::{MetricsError, check_same_connectivity};
use super::hausdorff::{Hausdorff, HausdorffOptions, hausdorff};
use super::kept_creases::{UnsqueezedQuality, kept_crease_figures};
use super::quality::{AngleQuality, FlippedFaces, angle_quality, flipped_faces};
use super::self_intersections::{SelfIntersections, self_intersections};
use crate::mesh::{Topology, TriMesh};
use serde::Serialize;
use std::time::Instant;

/// What the report measures with.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MetricsOptions {
    /// Dihedral angle (degrees) above which an input edge is a feature edge
    /// when the input has no patch ids. Default 30.
    pub feature_angle_deg: f64,
    /// Target offset distance in model units (signed, negative inward); the
    /// distance figures are also given divided by it.
    pub target: Option<f64>,
    /// Part id per face for the self-intersection groups (e.g. `.partid`);
    /// without it, the edge-connected components. Not in JSON.
    #[serde(skip)]
    pub parts: Option<Vec<u32>>,
    /// Surface sampling of the Hausdorff distance.
    pub hausdorff: HausdorffOptions,
}

impl Default for MetricsOptions {
    fn default() -> Self {
        Self {
            feature_angle_deg: 30.0,
            target: None,
            parts: None,
            hausdorff: HausdorffOptions::default(),
        }
    }
}

/// Size of a mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeshSummary {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of faces.
    pub faces: usize,
    /// Edge-connected components.
    pub components: usize,
    /// Longest side of the bounding box, model units.
    pub major_axis: f64,
}

impl MeshSummary {
    /// The summary of `mesh` with topology `topo`.
    pub fn of(mesh: &TriMesh, topo: &Topology) -> Self {
        Self {
            vertices: mesh.num_vertices(),
            faces: mesh.num_faces(),
            components: topo.num_components(),
            major_axis: mesh.major_axis(),
        }
    }
}

/// Wall-clock time of each metric, milliseconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Timings {
    /// Self-intersections.
    pub self_intersections_ms: f64,
    /// Vertex distances (closest points and winding numbers).
    pub distance_ms: f64,
    /// Hausdorff distance.
    pub hausdorff_ms: f64,
    /// Everything else (topology, dihedral, quality).
    pub other_ms: f64,
}

/// Every metric of an offset `output` of `input` (same connectivity).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MetricsReport {
    /// The input mesh.
    pub input: MeshSummary,
    /// The output mesh.
    pub output: MeshSummary,
    /// What was measured with.
    pub options: MetricsOptions,
    /// Intersecting face pairs of the output.
    pub self_intersections: SelfIntersections,
    /// Output faces whose normal turned against the input's.
    pub flipped_faces: FlippedFaces,
    /// Dihedral change on the input's feature edges.
    pub dihedral: DihedralDeviation,
    /// Signed distances of the output vertices to the input surface.
    pub distance: VertexDistances,
    /// Triangle angles of the output.
    pub output_quality: AngleQuality,
    /// Triangle angles of the input, for comparison.
    pub input_quality: AngleQuality,
    /// Triangle angles of the output away from the swallowed creases (with a
    /// target): the faces beside them have to be squeezed to no width.
    pub unsqueezed_quality: Option<UnsqueezedQuality>,
    /// Two-sided Hausdorff distance, `a` = output, `b` = input.
    pub hausdorff: Hausdorff,
    /// Time spent.
    pub timings: Timings,
}

/// The metrics of one mesh on its own.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MeshCheckReport {
    /// The mesh.
    pub mesh: MeshSummary,
    /// Its intersecting face pairs.
    pub self_intersections: SelfIntersections,
    /// Its triangle angles.
    pub quality: AngleQuality,
    /// Time spent.
    pub timings: Timings,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Measures `output`, an offset of `input` with the same connectivity.
///
/// Errors: the meshes do not share connectivity ([`MetricsError`] names the
/// counts), a malformed mesh, or `options.parts` of the wrong length.
pub fn compute_report(
    input: &TriMesh,
    output: &TriMesh,
    options: &MetricsOptions,
) -> Result<MetricsReport, MetricsError> {
    let start = Instant::now();
    check_same_connectivity(input, output)?;
    // Same faces, hence the same topology for both meshes.
    let topo = Topology::new(input);
    let mut timings = Timings::default();
    let t = Instant::now();
    let self_intersections = self_intersections(output, &topo, options.parts.as_deref())?;
    timings.self_intersections_ms = ms(t);
    let t = Instant::now();
    let distance = vertex_distances(
        input,
        &topo,
        output,
        options.feature_angle_deg,
        options.target,
    )?;
    timings.distance_ms = ms(t);
    let t = Instant::now();
    let hausdorff = hausdorff(output, input, &options.hausdorff)?;
    timings.hausdorff_ms = ms(t);
    let mut dihedral = dihedral_deviation(input, output, &topo, options.feature_angle_deg)?;
    let unsqueezed_quality = match options.target {
        Some(target) => {
            let kept = kept_crease_figures(input, output, &topo, &dihedral, target)?;
            dihedral.kept = Some(kept.deviation);
            dihedral.vs_offset_kept = Some(kept.vs_offset);
            dihedral.set_kept(kept.flags);
            Some(kept.unsqueezed)
        }
        None => None,
    };
    let report = MetricsReport {
        input: MeshSummary::of(input, &topo),
        output: MeshSummary::of(output, &topo),
        options: options.clone(),
        self_intersections,
        flipped_faces: flipped_faces(input, output)?,
        dihedral,
        distance,
        output_quality: angle_quality(output)?,
        input_quality: angle_quality(input)?,
        unsqueezed_quality,
        hausdorff,
        timings: Timings {
            other_ms: ms(start)
                - timings.self_intersections_ms
                - timings.distance_ms
                - timings.hausdorff_ms,
            ..timings
        },
    };
    Ok(report)
}

/// Measures one mesh: self-intersections (grouped by `parts` when given,
/// else by components) and triangle angles.
pub fn check_mesh_report(
    mesh: &TriMesh,
    parts: Option<&[u32]>,
) -> Result<MeshCheckReport, MetricsError> {
    let start = Instant::now();
    super::error::check_mesh(mesh)?;
    let topo = Topology::new(mesh);
    let t = Instant::now();
    let self_intersections = self_intersections(mesh, &topo, parts)?;
    let si = ms(t);
    let quality = angle_quality(mesh)?;
    Ok(MeshCheckReport {
        mesh: MeshSummary::of(mesh, &topo),
        self_intersections,
        quality,
        timings: Timings {
            self_intersections_ms: si,
            other_ms: ms(start) - si,
            ..Timings::default()
        },
    })
}

/// Pretty-printed JSON of a report ([`MetricsReport`] or [`MeshCheckReport`]);
/// non-finite numbers become `null`.
pub fn report_to_json(report: &impl Serialize) -> Result<String, MetricsError> {
    Ok(serde_json::to_string_pretty(report)?)
}
