//! Triangle meshes: storage, connectivity, file IO, validation and features.

mod closest_point;
mod error;
mod features;
pub mod io;
mod normalize;
mod shapes;
mod topology;
mod trimesh;
pub mod validation;

pub use closest_point::{ClosestPoint, SurfaceLocator};
pub use error::{MeshError, Warning};
pub use features::{EdgeKind, classify_edges, dihedral_angle, feature_edges, sharp_edges};
pub use io::{LoadOptions, LoadedMesh, MeshFormat, PlyEncoding, load_mesh, read_partid, save_mesh};
pub use normalize::Normalization;
pub use shapes::{box_mesh, icosphere};
pub use topology::Topology;
pub use trimesh::TriMesh;
pub use validation::{ValidateOptions, validate};
