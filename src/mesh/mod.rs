//! Triangle meshes: storage, connectivity, file IO, validation and features.

mod error;
mod features;
mod inverted_faces;
pub mod io;
mod normalize;
pub mod patches;
mod prepare;
pub mod primitive_snap;
pub mod quadric_fit;
mod remesh;
mod segment;
mod shapes;
mod sliver_patches;
mod topology;
mod torn_faces;
mod trimesh;
pub mod validation;

pub use error::{MeshError, Warning};
pub use features::{EdgeKind, classify_edges, dihedral_angle, feature_edges, sharp_edges};
pub use inverted_faces::inverted_faces;
pub use io::{LoadOptions, LoadedMesh, MeshFormat, PlyEncoding, load_mesh, read_partid, save_mesh};
pub use normalize::Normalization;
pub use prepare::{
    DEFAULT_EDGE_SIGMAS, DEFAULT_MAX_DEVIATION, DEFAULT_PRIMITIVE_TOLERANCE, DEFAULT_SIGMA,
    DEFAULT_SLIVER_SIGMAS, DEFAULT_WELD_RELATIVE, EdgeLength, PrepareError, PrepareOptions,
    PrepareReport, Prepared, SUITABLE_MAX_EDGE_SIGMAS, SUITABLE_MIN_ANGLE_DEG,
    SUITABLE_REACH_SIGMAS, Suitability, max_edge_length, min_angle_deg, prepare, suitability,
};
pub use remesh::{
    DEFAULT_CURVATURE_ANGLE, RemeshError, RemeshOptions, RemeshStats, Remeshed, remesh,
};
pub use segment::segment_by_features;
pub use shapes::{box_mesh, box_quads, icosphere};
pub use sliver_patches::{MergedSliver, merge_sliver_patches};
pub use topology::Topology;
pub(crate) use topology::find_root;
pub use torn_faces::{TornEdges, torn_edges};
pub use trimesh::TriMesh;
pub use validation::{ValidateOptions, validate};
