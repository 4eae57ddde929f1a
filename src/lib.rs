//! wnoffset: feature-preserving, intersection-free offsetting of triangle meshes
//! by the variational smoothed-winding-number method.
//!
//! - [`spatial`]: the BVH and the queries over it (closest point, ray cast, projection).
//! - [`mesh`]: the triangle mesh, its connectivity, file IO and validation.
//! - [`field`]: the Gaussian-smoothed winding number and its gradients.
//! - [`least_squares`]: sparse Levenberg–Marquardt, sparse Cholesky and PCG.
//! - [`offset`]: the offset engine: the step loop of the paper's Algorithm 1,
//!   its energies and the passes around the solve.
//! - [`layer`]: the padding (prism / hexahedron) layer between a surface and its offsets.
//! - [`metrics`]: self-intersections, distances, dihedral deviation, quality, reports.
//! - `app` (cargo feature `gui`): the desktop editor (used by the `wnoffset-editor` binary).
//!
//! Without default features (`--no-default-features`) the crate is the
//! library alone: no GUI, no command line.

#![warn(missing_docs)]

#[cfg(feature = "gui")]
pub mod app;
pub mod field;
pub mod layer;
pub mod least_squares;
pub mod mesh;
pub mod metrics;
pub mod offset;
pub mod spatial;
