//! Why an offset run failed.

use crate::field::FieldError;
use crate::offset::sparse_solve::SolveError;

/// Errors of the offset engine; each says what to change.
#[derive(Debug, thiserror::Error)]
pub enum OffsetError {
    /// A parameter is out of range.
    #[error("invalid offset parameter: {0}")]
    InvalidParams(String),
    /// The mesh has no faces.
    #[error("the mesh has no faces to offset")]
    EmptyMesh,
    /// The field could not be built (bad sigma, degenerate mesh).
    #[error("field: {0}")]
    Field(#[from] FieldError),
    /// The linear solver failed.
    #[error("linear solve: {0}")]
    Solve(#[from] SolveError),
    /// The self-intersection check failed (malformed mesh).
    #[error("self-intersection check: {0}")]
    Metrics(#[from] crate::metrics::MetricsError),
    /// The optimisation produced non-finite coordinates.
    #[error(
        "step {step} produced non-finite vertex positions; try a smaller --o-hat or a larger --sigma"
    )]
    NonFinite {
        /// Step number, from 1.
        step: usize,
    },
}
