//! What an offset run reports: per step, its solve, guard and timings; for
//! the run, the plan, the measured distance and how it ended (serialised as
//! the JSON of `wnoffset offset --json`).

use super::held_shape::HeldShapeReport;
use super::params::OffsetParams;
use super::sliver_repair::SliverReport;
use super::untangle::UntangleReport;
use serde::Serialize;
use std::collections::BTreeMap;

/// What one step did.
#[derive(Clone, Debug, Serialize)]
pub struct StepReport {
    /// Step number, from 1.
    pub step: usize,
    /// Expected offset of the step (signed field units).
    pub o_hat: f64,
    /// Whether this was a compensating step.
    pub compensating: bool,
    /// LM iterations.
    pub iterations: usize,
    /// LM trials accepted.
    pub accepted: usize,
    /// Median over the accepted trials of each one's length over its damped
    /// Gauss–Newton step's (1: no trust radius shortened it; `None` without
    /// an accepted trial).
    pub median_step_ratio: Option<f64>,
    /// Energy before and after each iteration.
    pub energies: Vec<f64>,
    /// Field rows whose target came from the step's sharp offset (those
    /// where its field lies in the sample's range).
    pub sharp_targets: usize,
    /// How far the vertices moved: from the step-start mesh to the start of
    /// the solve, and from there to the solve's result.
    pub motion: Motion,
    /// Whether the field residual reached its target.
    pub converged: bool,
    /// CG iterations over the step's linear solves (0 with Cholesky).
    pub linear_iterations: usize,
    /// Damped systems solved (factorizations with Cholesky).
    pub solves: usize,
    /// RMS of `W(s_i) - target_i` after the solve.
    pub field_rms: f64,
    /// Seconds: whole step, field residuals, Jacobians, linear algebra, relaxation.
    pub seconds: StepTimes,
    /// The self-intersection repair after the step.
    pub untangle: UntangleReport,
    /// The sliver repair after that (`None` when it did not run), and the
    /// guard's report on it; with `surface_miter` the repair runs before the
    /// step's guard, and this guard report is empty.
    pub slivers: Option<(SliverReport, UntangleReport)>,
    /// The shape solve over the vertices the guard has held (`None` when it
    /// did not run), and the guard's report on it.
    pub held_shape: Option<(HeldShapeReport, UntangleReport)>,
    /// A compensating step that left the distance further from its target than
    /// before it was given back: the mesh after it is the mesh before it, and
    /// compensation stops there.
    pub given_back: bool,
    /// The untangling gave this step back whole, and the plan now has two half
    /// steps in its place.
    pub replanned: bool,
}

/// Root mean square vertex motion in one step (normalised units).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Motion {
    /// From the step-start mesh to where the solve starts (0 without a start
    /// guess: `--start none`).
    pub start_rms: f64,
    /// What the solve moved the vertices from its start.
    pub solve_rms: f64,
}

impl Motion {
    /// The motion of `start` from `mesh_k` and of `solved` from `start`
    /// (positions of the same vertices).
    pub fn of(mesh_k: &[glam::DVec3], start: &[glam::DVec3], solved: &[glam::DVec3]) -> Motion {
        let rms = |a: &[glam::DVec3], b: &[glam::DVec3]| {
            let n = a.len().max(1) as f64;
            (a.iter()
                .zip(b)
                .map(|(p, q)| p.distance_squared(*q))
                .sum::<f64>()
                / n)
                .sqrt()
        };
        Motion {
            start_rms: rms(mesh_k, start),
            solve_rms: rms(start, solved),
        }
    }
}

/// Where a step's time went.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StepTimes {
    /// Whole step.
    pub total: f64,
    /// Field values (residual evaluations, field builds included).
    pub residuals: f64,
    /// Vertex gradients (Jacobians).
    pub jacobian: f64,
    /// Normal equations: symbolic analysis, assembly, factorizations, solves.
    pub solve: f64,
    /// Tangential relaxation.
    pub relax: f64,
    /// Self-intersection checks and repair.
    pub untangle: f64,
    /// Sliver repair, its guard included.
    pub slivers: f64,
    /// Shape solve over the held vertices, its guard included.
    pub held_shape: f64,
}

/// The whole run.
#[derive(Clone, Debug, Serialize)]
pub struct OffsetReport {
    /// Parameters used, with the linear solver resolved.
    pub params: OffsetParams,
    /// Target distance in model units (signed).
    pub target: f64,
    /// Sigma in model units.
    pub sigma: f64,
    /// Every step.
    pub steps: Vec<StepReport>,
    /// Median distance to the input of the smooth-region vertices the exact
    /// offset keeps surface for (all of them where it keeps none), after
    /// each measurement (model units):
    /// at the end of the plan, after each compensating step, and once more after a
    /// step that was given back (then equal to the one before it).
    pub measured: Vec<f64>,
    /// The same median over the smooth-region vertices that the untangle
    /// guard never held back, at each measurement (model units; `None` when
    /// it held every one). The compensation goes by this one: a compensating
    /// step moves every vertex, so compensating what held vertices lack
    /// drives the others past the target (sh2 at -2%: its median stuck at
    /// 0.74 of the distance, two such steps put 35% of its vertices at 1.27).
    pub measured_unheld: Vec<Option<f64>>,
    /// With per-group control: each group's target (model units, signed; fixed groups absent).
    pub group_targets: BTreeMap<u32, f64>,
    /// With per-group control: each group's median distance to its own input
    /// faces after each measurement (model units, signed like its target).
    pub measured_groups: Vec<BTreeMap<u32, f64>>,
    /// Whether the run was cancelled before finishing.
    pub cancelled: bool,
    /// Whether the run stopped before its plan was done because its last
    /// [`MAX_STALLED_STEPS`](crate::offset::MAX_STALLED_STEPS) steps were all given back whole (see
    /// [`StepReport::untangle`]); the mesh is the last one that moved.
    pub stalled: bool,
}
