//! Why an offset run failed.

use crate::field::FieldError;
use crate::least_squares::SolveError;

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
    /// An inward offset of a closed mesh deeper than any part of it is
    /// thick: the exact offset is empty.
    #[error(
        "an inward offset by {distance:.6e} is deeper than half the bounding box's shortest side ({half_side:.6e}), \
         so nothing of the closed mesh would be left; choose a smaller distance (e.g. --distance=-2%)"
    )]
    NothingLeft {
        /// The distance asked for, model units (negative).
        distance: f64,
        /// Half the bounding box's shortest side, model units: no ball inside the mesh is larger.
        half_side: f64,
    },
    /// A run was asked to go back to a step it has not done.
    #[error("cannot continue from step {step}: the run has done {done} steps")]
    NoSuchStep {
        /// The step asked for.
        step: usize,
        /// Steps done.
        done: usize,
    },
    /// The optimisation produced non-finite coordinates.
    #[error(
        "step {step} produced non-finite vertex positions; try a smaller --o-hat or a larger --sigma"
    )]
    NonFinite {
        /// Step number, from 1.
        step: usize,
    },
}
