//! Quality metrics of an offset (paper V, VI): self-intersections, distances
//! to the input surface, dihedral deviation on feature edges, element
//! quality, flipped faces, Hausdorff distance, and the JSON report that
//! bundles them (`wnoffset check`).

mod crease_curves;
mod dihedral;
mod distance;
mod error;
mod hausdorff;
mod kept_creases;
mod kept_surface;
mod offset_crease_angles;
mod quality;
mod report;
mod requirements;
mod self_intersections;
mod signed_angle;
mod stats;
mod target;

pub use crate::spatial::tri_tri;
pub use crate::spatial::tri_tri::triangles_intersect;
pub use crease_curves::{
    CURVE_BREAK_ANGLE_DEG, CurveDeviation, WORST_CURVES, curve_deviations, feature_curves,
};
pub use dihedral::{DeviationSummary, DihedralDeviation, dihedral_deviation};
pub use distance::{
    DistanceStats, HISTOGRAM_BINS, KeptSmoothDistances, PLAIN_GWN_SIGMA, SIGN_FIELD_BETA,
    VertexClass, VertexDistances, signed_distances, vertex_distances,
};
pub use error::{MetricsError, check_mesh, check_same_connectivity};
pub use hausdorff::{Hausdorff, HausdorffOptions, OneSided, Sampling, hausdorff, surface_samples};
pub use kept_creases::{
    KEPT_CREASE_TOLERANCE, KeptCreaseFigures, SQUEEZED_RINGS, UnsqueezedQuality,
    faces_beside_swallowed, kept_crease_figures, kept_creases, swallowed_creases,
};
pub use kept_surface::kept_vertices;
pub(crate) use kept_surface::{is_kept, kept_vertices_with};
pub use offset_crease_angles::{offset_crease_angles, reference_patches};
pub use quality::{
    AngleQuality, FlippedFaces, angle_quality, angle_quality_where, flipped_faces, triangle_angles,
};
pub use report::{
    MeshCheckReport, MeshSummary, MetricsOptions, MetricsReport, Timings, check_mesh_report,
    compute_report, report_to_json,
};
pub use requirements::{Comparison, Figure, Requirement, RequirementError, TARGETS, Verdict};
pub use self_intersections::{
    GroupCount, GroupPairCount, Grouping, SelfIntersections, self_intersections,
};
pub use signed_angle::signed_dihedral_angle;
pub use stats::{Histogram, Summary, percentile_sorted};
pub use target::TargetDistance;
