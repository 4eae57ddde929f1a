//! The offset engine (paper III, IV-B, supp. A.2, A.4, A.5). Each step of
//! [`Offsetter::step`] runs these stages in order (`offsetter/step.rs`),
//! and [`OffsetParams`] holds one options struct per stage:
//!
//! 1. plan: the next step's expected offset, or a compensating step once the
//!    plan is done (`schedule.rs`, `offsetter/measure.rs`);
//! 2. solve: the step's least-squares problem (field rows toward targets
//!    from the step's sharp offset, hinge rows, quadric rows; `energy/`)
//!    over each vertex's free axes, by trust-region LM from the start
//!    ([`StartOptions`], [`SolveOptions`]; [`crate::least_squares`],
//!    `mitered_start.rs`);
//! 3. relax: tangential relaxation, A.5 ([`RelaxOptions`]; `relax.rs`);
//! 4. guard: the untangle guard, the last resort against intersections and
//!    folds ([`GuardOptions`]; `untangle.rs`);
//! 5. repair: relaxation and a shape solve where the guard held vertices,
//!    the sliver repair ([`RepairOptions`]; `held_shape.rs`,
//!    `sliver_repair.rs`);
//! 6. replan: a step given back whole becomes two half steps;
//! 7. record: the history, the measurement, the report ([`StepReport`]).

mod angle_smoothing;
mod controls;
pub mod energy;
mod error;
mod held_shape;
mod mitered_start;
mod offsetter;
mod params;
mod progress;
mod relax;
mod report;
mod schedule;
mod sliver_repair;
mod untangle;

pub use crate::least_squares::{
    FixedUnknowns, LeastSquares, LmIteration, LmOptions, LmReport, damping_scale,
    levenberg_marquardt,
};
pub use crate::least_squares::{
    JacobianPattern, LinearSolver, NormalEquations, Pcg, PcgOptions, PcgReport, Preconditioner,
    SolveError,
};
pub use angle_smoothing::raise_smallest_angles;
pub use controls::{Controls, parse_distance_map};
pub use energy::unknowns::{DISTINCT_SHEET_DEGREES, RoleUnknowns, VertexFrame, sheet_frame};
pub use error::OffsetError;
pub use held_shape::{HeldShapeOptions, HeldShapeReport, solve_held_shape};
pub use mitered_start::{MiterSheets, Start, StartOptions};
pub use offsetter::{
    COMPENSATE_ABOVE, MAX_STALLED_STEPS, Offsetter, StepSystem, check_offset_request, offset,
};
pub use params::{
    AUTO_QUADRIC_MIN_VERTICES, AUTO_QUADRIC_TOLERANCE, Distance, HELD_RELAX_RINGS,
    HELD_SHAPE_RINGS, OffsetParams, QuadricPatches, Scheme, SharpResidual, SolveOptions,
};
pub use progress::{CancelToken, NoProgress, Progress, ProgressEvent};
pub use relax::{
    LineSpacing, RelaxOptions, VertexRole, relax, relax_and_project, relax_region_and_project,
    vertex_roles,
};
pub use report::{Motion, OffsetReport, StepReport, StepTimes};
pub use schedule::{compensation, erfinv, o_hat_for, plan_steps, plane_step};
pub use sliver_repair::{RepairOptions, SliverRepairOptions, SliverReport, repair_slivers};
pub use untangle::{AllowedPairs, GuardOptions, UntangleOptions, UntangleReport, untangle};
