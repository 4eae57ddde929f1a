//! The step loop of Algorithm 1: plan steps from the target distance, run one
//! Levenberg–Marquardt solve per step, relax, measure, compensate.

use super::controls::Controls;
use super::energy::backward::BackwardField;
use super::energy::forward::ForwardField;
use super::energy::quadric::{QuadricPatch, QuadricTerm, select_patches};
use super::energy::sharp::{self, Hinge};
use super::error::OffsetError;
use super::held_shape::{HeldShapeOptions, HeldShapeReport, solve_held_shape};
use super::lm::{FixedUnknowns, LeastSquares, LmOptions, levenberg_marquardt};
use super::mitered_start::MiterSheets;
use super::params::{HELD_RELAX_RINGS, HELD_SHAPE_RINGS, OffsetParams, Scheme, SharpResidual};
use super::progress::{CancelToken, Progress, ProgressEvent};
use super::relax::{
    LineSpacing, VertexRole, relax_and_project, relax_region_and_project, vertex_roles,
};
use super::schedule::{compensation, o_hat_for, plan_steps, plane_step};
use super::sliver_repair::{SliverRepairOptions, SliverReport, repair_slivers};
use super::sparse_solve::JacobianPattern;
use super::step_subspace::{SubspaceSteps, vertex_frames};
use super::tangential_start::carry_tangential;
use super::untangle::{AllowedPairs, UntangleOptions, UntangleReport, untangle};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::mesh::patches::{DEFAULT_CLASSIFY_TOLERANCE, classify_patches};
use crate::mesh::quadric_fit::{Shape, SurfaceKind};
use crate::mesh::{
    EdgeKind, Normalization, Topology, TriMesh, classify_edges, segment_by_features,
};
use crate::spatial::SurfaceLocator;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// Gauss–Legendre order of the angular quadrature in Jacobians.
const JACOBIAN_ORDER: usize = 4;
/// A step given back whole is split into two of half its distance while its
/// expected offset is above `o_hat / MAX_STEP_SPLIT` (a full default step can
/// be split four times: 0.2, 0.103, 0.052, 0.026, 0.013).
const MAX_STEP_SPLIT: f64 = 8.0;
/// At most this many compensating steps are added after the plan.
const MAX_COMPENSATIONS: usize = 2;

/// The run stops when this many steps in a row were given back whole by the
/// untangle guard: the surface cannot move on without new self-intersections
/// or flipped faces, and each further try costs a full step. Measured on the
/// gallery (reports of engine 314a5f9): the longest such run that a moving
/// step still followed was 4 (sh2 at -2%); the runs that went on, 43 steps on
/// sh2 -2% and 110 on the wing at +2%, never moved the surface again.
pub const MAX_STALLED_STEPS: usize = 8;
/// A step with quadric patches converges once their vertices are within this
/// many sigma (RMS) of their quadrics.
const QUADRIC_TOLERANCE_SIGMAS: f64 = 1e-3;
/// Compensate while the smooth-region median misses the target by more than this fraction.
const COMPENSATE_ABOVE: f64 = 0.003;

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
    /// Energy before and after each iteration.
    pub energies: Vec<f64>,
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

/// One step's nonlinear least-squares system, as [`Offsetter::step`] solves it.
pub struct StepSystem<'a> {
    /// Residuals and Jacobian: field rows first, then sharp-feature rows.
    pub problem: Box<dyn LeastSquares + 'a>,
    /// Start point: `3 * num_vertices` coordinates (normalised units), then
    /// the quadric parameters when patches are held on quadrics.
    pub start: Vec<f64>,
    /// The Levenberg–Marquardt options the step uses.
    pub lm_options: LmOptions,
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
    /// Median distance of smooth-region vertices to the input after each measurement (model units):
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
    /// [`MAX_STALLED_STEPS`] steps were all given back whole (see
    /// [`StepReport::untangle`]); the mesh is the last one that moved.
    pub stalled: bool,
}

/// An offset run that can be advanced step by step (the editor) or run to the end (the CLI).
pub struct Offsetter {
    params: OffsetParams,
    norm: Normalization,
    faces: Vec<[u32; 3]>,
    patches: Option<Vec<u32>>,
    topo: Topology,
    hinges: Vec<Hinge>,
    /// Per hinge: on an input feature edge (its rest angle stays the input's).
    feature_hinge: Vec<bool>,
    roles: Vec<VertexRole>,
    /// Each vertex's smooth sheets, for the mitered start of every step.
    miter: MiterSheets,
    /// Patches held on a quadric, with their vertices.
    quadric_patches: Vec<QuadricPatch>,
    locator: SurfaceLocator,
    /// Positions (normalised units) after each completed step; entry 0 is the input.
    history: Vec<Vec<DVec3>>,
    plan: Vec<f64>,
    /// Per planned step, each group's share of the step's offset (`None`: uniform).
    plan_shares: Vec<Option<BTreeMap<u32, f64>>>,
    /// Per-group control: group of each face, targets (normalised units), measurement.
    groups: Option<GroupControl>,
    compensations: usize,
    /// A compensating step made things worse: no further compensation.
    compensation_stopped: bool,
    /// Steps in a row given back whole by the untangle guard.
    stalled_steps: usize,
    /// Vertices whose step the untangle guard has shortened at least once.
    ever_held: Vec<bool>,
    target_unit: f64,
    lambda: f64,
    /// Intersecting pairs that are not a step's fault (the input's own).
    allowed: AllowedPairs,
    report: OffsetReport,
}

/// Checks an offset request before any work (the CLI calls it before it
/// prepares an input): `params` must be valid, and an inward offset of a
/// closed, outward-facing `mesh` (model units) may not go deeper than half
/// its bounding box's shortest side. Every ball inside the mesh fits in that
/// box, so the exact offset would be empty and the run would only crush the
/// mesh over many steps (a typed -200% ran for minutes). `Offsetter::new`
/// applies the same checks.
pub fn check_offset_request(mesh: &TriMesh, params: &OffsetParams) -> Result<(), OffsetError> {
    params.validate().map_err(OffsetError::InvalidParams)?;
    refuse_nothing_left(mesh, &Topology::new(mesh), params)
}

/// The depth check of [`check_offset_request`]; `topo` is the topology of
/// `mesh` (or of a mesh with its connectivity).
fn refuse_nothing_left(
    mesh: &TriMesh,
    topo: &Topology,
    params: &OffsetParams,
) -> Result<(), OffsetError> {
    // Normals facing in: a negative distance moves out.
    let Some((lo, hi)) = mesh
        .bounding_box()
        .filter(|_| topo.is_closed() && mesh.signed_volume() > 0.0)
    else {
        return Ok(());
    };
    let distance = params.distance.absolute(mesh.major_axis());
    let half_side = 0.5 * (hi - lo).min_element();
    if distance < 0.0 && -distance > half_side {
        return Err(OffsetError::NothingLeft {
            distance,
            half_side,
        });
    }
    Ok(())
}

impl Offsetter {
    /// Prepares a run on `mesh` (model units) with `params`.
    pub fn new(mesh: &TriMesh, params: &OffsetParams) -> Result<Self, OffsetError> {
        Self::with_controls(mesh, params, &Controls::default())
    }

    /// Prepares a run with per-group distances and fixed groups.
    pub fn with_controls(
        mesh: &TriMesh,
        params: &OffsetParams,
        controls: &Controls,
    ) -> Result<Self, OffsetError> {
        params.validate().map_err(OffsetError::InvalidParams)?;
        controls
            .validate(mesh.num_faces())
            .map_err(OffsetError::InvalidParams)?;
        if controls.is_active() && params.scheme != Scheme::Backward {
            return Err(OffsetError::InvalidParams(
                "per-part distances and fixed parts need the backward scheme".into(),
            ));
        }
        if mesh.faces.is_empty() {
            return Err(OffsetError::EmptyMesh);
        }
        let norm = Normalization::from_mesh(mesh);
        let mut unit = mesh.clone();
        norm.apply(&mut unit);
        let topo = Topology::new(&unit);
        let kinds = classify_edges(&unit, &topo, params.feature_angle);
        let is_feature: Vec<bool> = kinds.iter().map(|k| *k != EdgeKind::Smooth).collect();
        let mut roles = vertex_roles(&unit.positions, &topo, &is_feature);
        let patches = miter_patches(&unit, &topo, params);
        let miter = MiterSheets::new(
            &topo,
            &is_feature,
            patches.as_deref(),
            &patches
                .as_deref()
                .map_or_else(BTreeMap::new, |p| primitive_shapes(&unit, p)),
        );
        let allowed = if params.untangle {
            AllowedPairs::of(&unit, &topo)?
        } else {
            AllowedPairs::default()
        };
        let hinges = sharp::hinges(&unit, &topo, params.sharp_residual);
        let feature_hinge = hinges
            .iter()
            .map(|h| topo.find_edge(h.a, h.b).is_some_and(|e| is_feature[e]))
            .collect();
        let quadric_patches =
            select_patches(&unit, &params.quadric).map_err(OffsetError::InvalidParams)?;
        let mut target_unit = params.distance.absolute(mesh.major_axis()) / norm.scale;
        if !controls.is_active() {
            refuse_nothing_left(mesh, &topo, params)?;
        }
        let groups = controls
            .is_active()
            .then(|| GroupControl::new(mesh, &unit, controls, target_unit, norm.scale));
        if let Some(g) = &groups {
            for (v, role) in roles.iter_mut().enumerate() {
                if g.fixed_vertex[v] {
                    *role = VertexRole::Fixed;
                }
            }
            target_unit = g.reference();
        }
        let plan = plan_steps(target_unit, params.sigma, params.o_hat);
        let plan_shares = vec![groups.as_ref().map(|g| g.shares(target_unit)); plan.len()];
        let report = OffsetReport {
            // The solver actually used, not `None` for the automatic choice.
            params: OffsetParams {
                linear_solver: Some(params.solver()),
                ..params.clone()
            },
            target: target_unit * norm.scale,
            sigma: params.sigma * norm.scale,
            steps: Vec::new(),
            measured: Vec::new(),
            measured_unheld: Vec::new(),
            group_targets: groups.as_ref().map_or_else(BTreeMap::new, |g| {
                g.targets
                    .iter()
                    .map(|(k, t)| (*k, t * norm.scale))
                    .collect()
            }),
            measured_groups: Vec::new(),
            cancelled: false,
            stalled: false,
        };
        let n_vertices = unit.positions.len();
        Ok(Self {
            params: params.clone(),
            norm,
            faces: unit.faces.clone(),
            patches: unit.patches.clone(),
            locator: SurfaceLocator::new(&unit),
            topo,
            hinges,
            feature_hinge,
            roles,
            miter,
            allowed,
            quadric_patches,
            history: vec![unit.positions],
            plan,
            plan_shares,
            groups,
            compensations: 0,
            compensation_stopped: false,
            stalled_steps: 0,
            ever_held: vec![false; n_vertices],
            target_unit,
            lambda: LmOptions::default().lambda,
            report,
        })
    }

    /// Ids of the patches held on a quadric.
    pub fn quadric_patch_ids(&self) -> Vec<u32> {
        self.quadric_patches.iter().map(|p| p.id).collect()
    }

    /// Steps planned so far (grows when a compensating step is added).
    pub fn planned_steps(&self) -> usize {
        self.plan.len()
    }

    /// Steps completed.
    pub fn steps_done(&self) -> usize {
        self.history.len() - 1
    }

    /// Whether every planned step (and compensation) is done, or the run stalled.
    pub fn is_done(&self) -> bool {
        self.report.stalled || (self.steps_done() >= self.plan.len() && !self.wants_compensation())
    }

    /// The report so far.
    pub fn report(&self) -> &OffsetReport {
        &self.report
    }

    /// The mesh after `step` completed steps (0 = input), in model units.
    pub fn mesh_at(&self, step: usize) -> Option<TriMesh> {
        let positions = self.history.get(step)?;
        let mut m = TriMesh {
            positions: positions.clone(),
            faces: self.faces.clone(),
            patches: self.patches.clone(),
        };
        self.norm.undo(&mut m);
        // Fixed vertices get their input coordinates back bit for bit (the
        // normalisation round trip would perturb the last digit).
        if let Some(g) = &self.groups {
            for (v, p) in m.positions.iter_mut().enumerate() {
                if g.fixed_vertex[v] {
                    *p = g.input[v];
                }
            }
        }
        Some(m)
    }

    /// The current mesh in model units.
    pub fn mesh(&self) -> TriMesh {
        self.mesh_at(self.steps_done()).unwrap_or_default()
    }

    fn current_unit(&self) -> TriMesh {
        TriMesh {
            positions: self.history[self.steps_done()].clone(),
            faces: self.faces.clone(),
            patches: self.patches.clone(),
        }
    }

    /// Median distances (normalised units, signed like the target) of the
    /// current mesh's smooth-region vertices to the input: over all of them,
    /// and over those the guard never held (`None` when it held every one).
    /// One closest-point pass serves both.
    fn measure(&self) -> (f64, Option<f64>) {
        let x = &self.history[self.steps_done()];
        let found: Vec<(f64, bool)> = (0..x.len())
            .into_par_iter()
            .filter(|&v| self.roles[v] == VertexRole::Free && !self.topo.vertex_faces(v).is_empty())
            .filter_map(|v| {
                let c = self.locator.closest(x[v])?;
                Some((c.distance, self.ever_held[v]))
            })
            .collect();
        let mut all: Vec<f64> = found.iter().map(|&(d, _)| d).collect();
        let mut unheld: Vec<f64> = found
            .iter()
            .filter(|(_, held)| !held)
            .map(|&(d, _)| d)
            .collect();
        let sign = self.target_unit.signum();
        (
            median(&mut all).map_or(0.0, |m| m * sign),
            median(&mut unheld).map(|m| m * sign),
        )
    }

    /// Measures the current mesh: the smooth-region median (all and unheld),
    /// and per group.
    fn record_measurement(&mut self) {
        let (all, unheld) = self.measure();
        self.report.measured.push(all * self.norm.scale);
        self.report
            .measured_unheld
            .push(unheld.map(|m| m * self.norm.scale));
        if let Some(g) = &self.groups {
            let x = &self.history[self.steps_done()];
            let per = g.measure(x, &self.roles, &self.topo);
            self.report
                .measured_groups
                .push(per.iter().map(|(k, d)| (*k, d * self.norm.scale)).collect());
        }
    }

    /// With groups: each group's shortfall `target - measured` (normalised units).
    fn group_shortfalls(&self) -> Option<BTreeMap<u32, f64>> {
        self.group_shortfalls_at(self.report.measured_groups.len().checked_sub(1)?)
    }

    /// With groups: each group's shortfall at measurement `i` (normalised units).
    fn group_shortfalls_at(&self, i: usize) -> Option<BTreeMap<u32, f64>> {
        let g = self.groups.as_ref()?;
        let last = self.report.measured_groups.get(i)?;
        Some(
            g.targets
                .iter()
                .map(|(k, t)| {
                    (
                        *k,
                        t - last.get(k).copied().unwrap_or(0.0) / self.norm.scale,
                    )
                })
                .collect(),
        )
    }

    /// How far measurement `i` is from its target, relative to it: the worst
    /// group's with per-group control, else the smooth-region median's.
    fn relative_miss(&self, i: usize) -> Option<f64> {
        if let Some(g) = &self.groups {
            return self
                .group_shortfalls_at(i)?
                .iter()
                .filter_map(|(k, short)| {
                    let t = g.targets.get(k).copied().filter(|t| *t != 0.0)?;
                    Some((short / t).abs())
                })
                .reduce(f64::max);
        }
        let m = self.unheld_measurement(i)?;
        (self.target_unit != 0.0).then(|| ((self.target_unit - m) / self.target_unit).abs())
    }

    /// Measurement `i` over the vertices the guard never held (normalised units).
    fn unheld_measurement(&self, i: usize) -> Option<f64> {
        let m = self.report.measured_unheld.get(i).copied().flatten()?;
        Some(m / self.norm.scale)
    }

    /// The last measurement over the vertices the guard never held.
    fn last_unheld_measurement(&self) -> Option<f64> {
        self.unheld_measurement(self.report.measured_unheld.len().checked_sub(1)?)
    }

    /// Whether the last measurement (after a compensating step) is further from
    /// the target than the one before it.
    fn last_compensation_made_it_worse(&self) -> bool {
        let n = self.report.measured.len();
        n >= 2
            && matches!(
                (self.relative_miss(n - 1), self.relative_miss(n - 2)),
                (Some(now), Some(before)) if now > before
            )
    }

    /// Undoes the last step (its mesh becomes the one before it), measures
    /// again and stops compensating.
    fn give_back_last_step(&mut self) {
        let n = self.history.len();
        if n >= 2 {
            self.history[n - 1] = self.history[n - 2].clone();
        }
        self.compensation_stopped = true;
        self.record_measurement();
    }

    fn wants_compensation(&self) -> bool {
        if self.compensation_stopped {
            return false;
        }
        if let Some(short) = self.group_shortfalls() {
            let targets = self.groups.as_ref().map(|g| &g.targets);
            return self.params.compensate
                && self.compensations < MAX_COMPENSATIONS
                && self.steps_done() >= self.plan.len()
                && short.iter().any(|(k, c)| {
                    let t = targets.and_then(|t| t.get(k)).copied().unwrap_or(0.0);
                    t != 0.0 && c.abs() > COMPENSATE_ABOVE * t.abs()
                });
        }
        self.params.compensate
            && self.compensations < MAX_COMPENSATIONS
            && self.steps_done() >= self.plan.len()
            && self.target_unit != 0.0
            && self.last_unheld_measurement().is_some_and(|m| {
                (m - self.target_unit).abs() > COMPENSATE_ABOVE * self.target_unit.abs()
            })
    }

    /// Runs the next step; `Ok(None)` when the run is complete.
    pub fn step(
        &mut self,
        progress: &mut dyn Progress,
        cancel: &CancelToken,
    ) -> Result<Option<StepReport>, OffsetError> {
        if self.report.stalled {
            return Ok(None);
        }
        if self.steps_done() >= self.plan.len() {
            if self.report.measured.is_empty() && self.params.compensate {
                self.record_measurement();
            }
            if !self.wants_compensation() {
                return Ok(None);
            }
            if let Some(short) = self.group_shortfalls() {
                // One step for every group: the largest shortfall sets the step,
                // the others take their share of it.
                let (_, reference) = short
                    .iter()
                    .map(|(k, c)| (*k, *c))
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                    .unwrap_or((0, 0.0));
                let o = compensation(reference, 0.0, self.params.sigma, self.params.o_hat);
                let shares = short
                    .iter()
                    .map(|(k, c)| (*k, if reference != 0.0 { c / reference } else { 0.0 }))
                    .collect();
                self.plan.push(o);
                self.plan_shares.push(Some(shares));
            } else {
                let m = self.last_unheld_measurement().unwrap_or(0.0);
                let o = compensation(self.target_unit, m, self.params.sigma, self.params.o_hat);
                self.plan.push(o);
                self.plan_shares.push(None);
            }
            self.compensations += 1;
        }
        let step = self.steps_done() + 1;
        let o_hat = self.plan[step - 1];
        let compensating = step > self.plan.len() - self.compensations;
        progress.event(&ProgressEvent::StepStarted {
            step,
            planned: self.plan.len(),
            o_hat,
        });
        let t_step = Instant::now();
        let mesh_k = self.current_unit();
        if self.params.relax && step > 1 {
            self.follow_smooth_hinges(&mesh_k);
        }
        let num_vertices = mesh_k.num_vertices();
        let StepSystem {
            mut problem,
            start: mut x,
            lm_options: options,
        } = self.build_system(step, &mesh_k, o_hat)?;
        let mut cancelled = false;
        let fixed_columns: Vec<bool> = self.groups.as_ref().map_or_else(Vec::new, |g| {
            g.fixed_vertex.iter().flat_map(|&f| [f; 3]).collect()
        });
        let mut subspace;
        let free: &mut dyn LeastSquares = if self.params.normal_steps {
            subspace = SubspaceSteps::new(problem.as_mut(), vertex_frames(&mesh_k, &self.roles));
            &mut subspace
        } else {
            problem.as_mut()
        };
        let mut pinned = FixedUnknowns::new(free, &fixed_columns);
        let lm = levenberg_marquardt(&mut pinned, &mut x, &options, &mut |it| {
            progress.event(&ProgressEvent::Iteration {
                step,
                iteration: it.iteration,
                energy: it.energy,
                lambda: it.lambda,
                accepted: it.accepted,
            });
            cancelled = cancel.is_cancelled();
            !cancelled
        })?;
        let field_rms = problem.field_error_rms(&lm.residuals).unwrap_or(f64::NAN);
        // The problem borrows `self`: done with it before `self` changes.
        drop(problem);
        // Warm start, but never from a value so small the next step starts undamped.
        self.lambda = lm.lambda.clamp(1e-6, 1e2);
        let mut mesh = mesh_k;
        mesh.positions = positions(&x[..3 * num_vertices]);
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(OffsetError::NonFinite { step });
        }
        let t_relax = Instant::now();
        if self.params.relax {
            let before = mesh.positions.clone();
            relax_and_project(&mut mesh, &self.topo, &self.roles, self.params.relax_passes);
            self.relax_around_held(&mut mesh);
            self.miter.onto_primitives(&before, &mut mesh.positions);
        }
        let relax_time = t_relax.elapsed().as_secs_f64();
        // With the surfaces' miter the sliver repair comes before the guard,
        // which then checks the whole step. A rim there can slide far along
        // a plane (00007974_5's groove meets its plane at 12 degrees offset,
        // 77 as input), and the relaxation leaves folds next to it that the
        // repair removes: guarded first, 2,848 vertices were held at half
        // their step (46 after the repair), and the groove's radius missed
        // by 8.4% of d instead of 0.1%. With the facets' miter the order
        // stays: repairing first made fandisk -2% (min angle 4.9 -> 0.3) and
        // the nut -2% (kept creases 1.11 -> 1.58 degrees) worse.
        let repair_first = self.params.surface_miter;
        let t_slivers = Instant::now();
        let mut slivers = if repair_first {
            self.repair_slivers(&mut mesh, false, false)?
        } else {
            None
        };
        let mut sliver_time = t_slivers.elapsed().as_secs_f64();
        let t_untangle = Instant::now();
        // A step the guard would give back whole is split in two while it
        // can be (below); one that can no longer be split holds wider regions
        // at their start instead, so that the rest of the surface moves on
        // (the v8 engine's parts: 14 of its 22 steps were given back whole
        // and the run stalled at 0.81 of the distance).
        let splittable = !compensating && o_hat.abs() > self.params.o_hat.abs() / MAX_STEP_SPLIT;
        let untangled = if self.params.untangle {
            let start = &self.history[self.steps_done()];
            let stepped = mesh.positions.clone();
            let options = UntangleOptions {
                max_widened_rings: if splittable {
                    0
                } else {
                    UntangleOptions::default().max_widened_rings
                },
                ..UntangleOptions::default()
            };
            let (report, pairs) = untangle(start, &mut mesh, &self.topo, &self.allowed, &options)?;
            self.allowed.advance(&pairs, &mesh)?;
            // A step given back whole is replanned, not held anywhere.
            if !report.step_given_back {
                for ((held, now), full) in
                    self.ever_held.iter_mut().zip(&mesh.positions).zip(&stepped)
                {
                    *held |= now != full;
                }
            }
            report
        } else {
            UntangleReport::default()
        };
        let untangle_time = t_untangle.elapsed().as_secs_f64();
        let t_held = Instant::now();
        let held_shape = self.solve_held_shape(&mut mesh, untangled.step_given_back)?;
        let held_shape_time = t_held.elapsed().as_secs_f64();
        if !repair_first {
            let t_slivers = Instant::now();
            slivers = self.repair_slivers(&mut mesh, untangled.step_given_back, true)?;
            sliver_time = t_slivers.elapsed().as_secs_f64();
        }
        // A step that could only be given back whole would be given back again
        // from the same start: replan it as two half steps (ours; on the nut at
        // -2% four full steps in a row were given back and the offset stopped at
        // 0.74 of its target).
        let replanned = untangled.step_given_back && splittable;
        if replanned {
            let sigma = self.params.sigma;
            let half = o_hat_for(sigma, 0.5 * plane_step(sigma, o_hat));
            let shares = self.plan_shares[step - 1].clone();
            for _ in 0..2 {
                self.plan.insert(step, half);
                self.plan_shares.insert(step, shares.clone());
            }
        }
        self.history.push(mesh.positions);
        let mut report = StepReport {
            step,
            o_hat,
            compensating,
            iterations: lm.iterations,
            energies: std::iter::once(lm.initial_energy)
                .chain(lm.energies.iter().copied())
                .collect(),
            converged: lm.converged,
            linear_iterations: lm.linear_iterations,
            solves: lm.solves,
            field_rms,
            seconds: StepTimes {
                total: t_step.elapsed().as_secs_f64(),
                residuals: lm.time_residuals,
                jacobian: lm.time_jacobian,
                solve: lm.time_solve,
                relax: relax_time,
                untangle: untangle_time,
                slivers: sliver_time,
                held_shape: held_shape_time,
            },
            untangle: untangled,
            slivers,
            held_shape,
            given_back: false,
            replanned,
        };
        progress.event(&ProgressEvent::StepFinished {
            step,
            iterations: lm.iterations,
            energy: lm.final_energy,
        });
        if self.steps_done() >= self.plan.len() && self.params.compensate {
            self.record_measurement();
            // A compensating step is a small correction; on coarse or crowded
            // parts the step's own noise (relaxation, LM) can exceed it. Never
            // keep one that made the distance worse (ours).
            if compensating && self.last_compensation_made_it_worse() {
                self.give_back_last_step();
                report.given_back = true;
            }
        }
        self.count_stalled_steps(report.untangle.step_given_back);
        self.report.steps.push(report.clone());
        if cancelled {
            self.report.cancelled = true;
        }
        Ok(Some(report))
    }

    /// Relaxes again around the faces of `mesh` (the step's result) below
    /// `params.sliver_angle`, then, with `guard`, guards that change as the
    /// step was guarded (without, the step's guard comes after and the
    /// report's guard part is empty). Skipped when relaxation is off, the
    /// step was given back whole (the mesh is the step start, repaired
    /// before), or there is no sliver.
    fn repair_slivers(
        &mut self,
        mesh: &mut TriMesh,
        given_back: bool,
        guard: bool,
    ) -> Result<Option<(SliverReport, UntangleReport)>, OffsetError> {
        if !self.params.relax || self.params.sliver_angle <= 0.0 || given_back {
            return Ok(None);
        }
        let options = SliverRepairOptions {
            min_angle_deg: self.params.sliver_angle,
            ..SliverRepairOptions::default()
        };
        let before = mesh.positions.clone();
        let repair = repair_slivers(
            mesh,
            &self.topo,
            &self.roles,
            self.allowed.reference(),
            &options,
        );
        if repair.moved_vertices == 0 {
            return Ok(None);
        }
        // The repair moves vertices within their faces' planes, off a curved
        // primitive. With the surfaces' miter the primitives are the shape to
        // keep, so they go back (00007974_5's holes of radius 0.5 at sigma
        // 0.002: vertices next to the rims were up to 0.15 off the offset
        // cylinder). With the facets' miter the repair stands: going back
        // undid part of it next to the nut's creases at -2% (kept-crease
        // mean 1.47 degrees instead of 1.11).
        if self.params.surface_miter {
            self.miter.onto_primitives(&before, &mut mesh.positions);
        }
        let guard = if self.params.untangle && guard {
            self.guard_move(&before, mesh)?
        } else {
            UntangleReport::default()
        };
        Ok(Some((repair, guard)))
    }

    /// Guards a move of `mesh` from `before` (the step's result) made after
    /// the step's guard: undone where it crosses or turns faces over, never
    /// held wider, since the vertices it moved were the step's already.
    fn guard_move(
        &mut self,
        before: &[DVec3],
        mesh: &mut TriMesh,
    ) -> Result<UntangleReport, OffsetError> {
        let options = UntangleOptions {
            max_widened_rings: 0,
            ..UntangleOptions::default()
        };
        let (report, pairs) = untangle(before, mesh, &self.topo, &self.allowed, &options)?;
        self.allowed.advance(&pairs, mesh)?;
        Ok(report)
    }

    /// Places the vertices the untangle guard has ever held, and their
    /// [`HELD_SHAPE_RINGS`] ring, by the hinge energy with shape rows
    /// (`offset/held_shape.rs`; the user's fixed parts stay), then guards
    /// that move as the step was guarded. Skipped when relaxation, the
    /// guard or the sharp term is off, the step was given back whole, or
    /// nothing was ever held.
    fn solve_held_shape(
        &mut self,
        mesh: &mut TriMesh,
        given_back: bool,
    ) -> Result<Option<(HeldShapeReport, UntangleReport)>, OffsetError> {
        let iterations = self.params.held_shape_iterations;
        if iterations == 0
            || !self.params.relax
            || !self.params.untangle
            || !self.params.sharp
            || given_back
            || !self.ever_held.iter().any(|&h| h)
        {
            return Ok(None);
        }
        let mut region = self.ever_held.clone();
        self.topo.grow_rings(&mut region, HELD_SHAPE_RINGS);
        // The user's fixed parts stay where the step's solve pins them.
        if let Some(g) = &self.groups {
            for (r, &fixed) in region.iter_mut().zip(&g.fixed_vertex) {
                *r &= !fixed;
            }
        }
        let before = mesh.positions.clone();
        let options = HeldShapeOptions {
            iterations,
            ..HeldShapeOptions::default()
        };
        let report = solve_held_shape(
            mesh,
            &self.topo,
            &self.history[0],
            &self.hinges,
            self.params.sharp_residual,
            &region,
            &options,
        )?;
        let guard = self.guard_move(&before, mesh)?;
        Ok(Some((report, guard)))
    }

    /// Counts the steps given back whole in a row, and stops the run after
    /// [`MAX_STALLED_STEPS`] of them.
    fn count_stalled_steps(&mut self, given_back_whole: bool) {
        self.stalled_steps = if given_back_whole {
            self.stalled_steps + 1
        } else {
            0
        };
        if self.stalled_steps >= MAX_STALLED_STEPS && !self.report.stalled {
            self.report.stalled = true;
            if self.params.compensate && self.steps_done() < self.plan.len() {
                // The plan's end measurement will not come: measure here.
                self.record_measurement();
            }
        }
    }

    /// The least-squares system the next planned step would solve (step 1 on a
    /// fresh run), for benchmarks and diagnostics; `None` once the plan is done
    /// (compensating steps are only decided by [`Offsetter::step`]).
    pub fn next_system(&self) -> Result<Option<StepSystem<'_>>, OffsetError> {
        let Some(&o_hat) = self.plan.get(self.steps_done()) else {
            return Ok(None);
        };
        let mesh_k = self.current_unit();
        self.build_system(self.steps_done() + 1, &mesh_k, o_hat)
            .map(Some)
    }

    /// [`OffsetParams::held_relax_passes`] more passes of the relaxation over
    /// the vertices the untangle guard has ever held and their
    /// [`HELD_RELAX_RINGS`] rings, projected like the step's own.
    fn relax_around_held(&self, mesh: &mut TriMesh) {
        let passes = self.params.held_relax_passes;
        if passes == 0 || !self.ever_held.iter().any(|&h| h) {
            return;
        }
        let mut region = self.ever_held.clone();
        self.topo.grow_rings(&mut region, HELD_RELAX_RINGS);
        relax_region_and_project(
            mesh,
            &self.topo,
            &self.roles,
            Some(&region),
            passes,
            LineSpacing::Input,
        );
    }

    /// Smooth (non-feature) hinges take their rest angle from the step-start
    /// mesh (ours). Relaxation slides vertices along curved surfaces, which
    /// changes the dihedral angles of smooth edges legitimately; holding them at
    /// the input's values made every step after the first start at a sharp
    /// energy hundreds of times the field's and spend its LM iterations
    /// undoing the relaxation. Feature edges keep the input's angles.
    fn follow_smooth_hinges(&mut self, mesh_k: &TriMesh) {
        let kind = self.params.sharp_residual;
        for (h, &feature) in self.hinges.iter_mut().zip(&self.feature_hinge) {
            if !feature {
                h.rest = sharp::value(h, &mesh_k.positions, kind);
            }
        }
    }

    /// Builds planned step `step`'s problem (from 1) on `mesh_k` (normalised
    /// units) for `o_hat`.
    fn build_system(
        &self,
        step: usize,
        mesh_k: &TriMesh,
        o_hat: f64,
    ) -> Result<StepSystem<'_>, OffsetError> {
        let sigma = self.params.sigma;
        let field_k = SmoothedWindingNumber::new(mesh_k, sigma, FieldOptions::offsetting())?;
        let mean_area = mesh_k.total_area() / mesh_k.num_faces() as f64;
        let sharp_weight = if self.params.sharp {
            (1e5 * mean_area * self.params.sharp_weight).sqrt()
        } else {
            0.0
        };
        let hinges = if self.params.sharp {
            self.hinges.as_slice()
        } else {
            &[]
        };
        let quadric = (!self.quadric_patches.is_empty()).then(|| {
            QuadricTerm::new(
                self.quadric_patches.clone(),
                mesh_k.num_vertices(),
                mean_area,
                self.params.quadric_weight,
            )
        });
        let problem: Box<dyn LeastSquares + '_> = match self.params.scheme {
            Scheme::Backward => Box::new(BackwardProblem {
                field: BackwardField::with_offsets(
                    mesh_k,
                    &field_k,
                    &|f| self.face_o_hat(step - 1, f, o_hat),
                    self.params.jacobian_vertices,
                    10.0 * sigma,
                ),
                mesh: mesh_k.clone(),
                topo: &self.topo,
                hinges,
                sharp_weight,
                kind: self.params.sharp_residual,
                sigma,
                tolerance: 0.02 * o_hat.abs() + 1e-4,
                quadric: quadric.clone(),
                quadric_rms: 0.0,
                quadric_tolerance: QUADRIC_TOLERANCE_SIGMAS * sigma,
            }),
            Scheme::Forward => Box::new(ForwardProblem {
                field: ForwardField::new(mesh_k, &field_k, o_hat, self.params.forward_stability),
                old: field_k,
                hinges,
                sharp_weight,
                kind: self.params.sharp_residual,
                num_vertices: mesh_k.num_vertices(),
            }),
        };
        // Start from the mitered displacement of every vertex (ours): LM then only corrects.
        let mut start = if self.params.mitered_start {
            self.miter.start(
                mesh_k,
                &self.topo,
                plane_step(sigma, o_hat),
                self.params.surface_miter,
            )
        } else {
            mesh_k.positions.clone()
        };
        if self.params.mitered_start && self.params.tangential_start {
            let delta = plane_step(sigma, o_hat);
            let crosses: Vec<DVec3> = (0..mesh_k.num_faces())
                .map(|f| mesh_k.face_cross(f))
                .collect();
            let moved = start.clone();
            let topo = &self.topo;
            let excess = |v: usize, b: usize| {
                let mv = moved[b] - mesh_k.positions[b];
                let face = topo
                    .find_edge(v as u32, b as u32)
                    .and_then(|e| topo.edge_faces(e).first().copied());
                face.and_then(|f| self.miter.sheet_normal(mesh_k, b, f, &crosses))
                    .map_or(DVec3::ZERO, |n| mv - n * delta)
            };
            carry_tangential(
                &self.topo,
                &self.roles,
                &mesh_k.positions,
                &mesh_k.vertex_normals(),
                &excess,
                &mut start,
            );
        }
        if let Some(g) = &self.groups {
            // Groups offset by a share of the step start from their share of the miter.
            let shares = self.plan_shares[step - 1].as_ref();
            for (v, (p, old)) in start.iter_mut().zip(&mesh_k.positions).enumerate() {
                let share = if g.fixed_vertex[v] {
                    0.0
                } else {
                    shares.map_or(1.0, |s| g.vertex_share(v, s, &self.topo))
                };
                *p = *old + (*p - *old) * share;
            }
        }
        let mut x: Vec<f64> = start.iter().flat_map(|p| p.to_array()).collect();
        // Quadric parameters follow the positions, fitted to the start positions.
        if let Some(q) = &quadric {
            x.extend(q.initial_params(&start));
        }
        let options = LmOptions {
            max_iterations: self.params.max_lm_iterations,
            lambda: self.lambda,
            max_step: MAX_STEP_SIGMAS * sigma,
            linear_solver: self.params.solver(),
            ..LmOptions::default()
        };
        Ok(StepSystem {
            problem,
            start: x,
            lm_options: options,
        })
    }

    /// Runs every remaining step (stops early when cancelled).
    pub fn run(
        &mut self,
        progress: &mut dyn Progress,
        cancel: &CancelToken,
    ) -> Result<(), OffsetError> {
        while !cancel.is_cancelled() {
            if self.step(progress, cancel)?.is_none() {
                break;
            }
        }
        if cancel.is_cancelled() {
            self.report.cancelled = true;
        }
        Ok(())
    }

    /// Expected offset of face `f`'s sample in planned step `k` of reference `o_hat`.
    fn face_o_hat(&self, k: usize, f: usize, o_hat: f64) -> f64 {
        let (Some(g), Some(Some(shares))) = (&self.groups, self.plan_shares.get(k)) else {
            return o_hat;
        };
        let share = shares.get(&g.face_group[f]).copied().unwrap_or(0.0);
        if share == 1.0 {
            o_hat
        } else {
            let sigma = self.params.sigma;
            o_hat_for(sigma, plane_step(sigma, o_hat) * share)
        }
    }

    /// Distance one full step moves a plane, model units.
    pub fn step_distance(&self) -> f64 {
        plane_step(self.params.sigma, self.params.o_hat) * self.norm.scale
    }
}

/// Per-group targets and measurement.
struct GroupControl {
    /// Group of each face.
    face_group: Vec<u32>,
    /// Target per non-fixed group, normalised units (signed).
    targets: BTreeMap<u32, f64>,
    /// Vertices touching a fixed group.
    fixed_vertex: Vec<bool>,
    /// Input positions, model units (fixed vertices are written back from them).
    input: Vec<DVec3>,
    /// Per non-fixed group: a locator over its own input faces and the vertices
    /// measured against it (those with all faces in the group).
    locators: Vec<(u32, SurfaceLocator, Vec<u32>)>,
}

impl GroupControl {
    fn new(
        mesh: &TriMesh,
        unit: &TriMesh,
        controls: &Controls,
        default_target: f64,
        scale: f64,
    ) -> Self {
        let face_group = controls.groups.clone().unwrap_or_default();
        let mut targets = BTreeMap::new();
        for &g in &face_group {
            if controls.fixed.contains(&g) {
                continue;
            }
            let t = controls
                .distances
                .get(&g)
                .map_or(default_target, |d| d.absolute(mesh.major_axis()) / scale);
            targets.insert(g, t);
        }
        let mut fixed_vertex = vec![false; mesh.num_vertices()];
        let mut all_in: Vec<Option<u32>> = vec![None; mesh.num_vertices()];
        let mut mixed = vec![false; mesh.num_vertices()];
        for (face, &g) in mesh.faces.iter().zip(&face_group) {
            for &v in face {
                let v = v as usize;
                fixed_vertex[v] |= controls.fixed.contains(&g);
                match all_in[v] {
                    None => all_in[v] = Some(g),
                    Some(h) if h != g => mixed[v] = true,
                    _ => {}
                }
            }
        }
        let locators = targets
            .keys()
            .map(|&g| {
                let faces: Vec<[u32; 3]> = unit
                    .faces
                    .iter()
                    .zip(&face_group)
                    .filter(|(_, h)| **h == g)
                    .map(|(f, _)| *f)
                    .collect();
                let sub = TriMesh::new(unit.positions.clone(), faces);
                let verts = (0..mesh.num_vertices() as u32)
                    .filter(|&v| all_in[v as usize] == Some(g) && !mixed[v as usize])
                    .collect();
                (g, SurfaceLocator::new(&sub), verts)
            })
            .collect();
        Self {
            face_group,
            targets,
            fixed_vertex,
            input: mesh.positions.clone(),
            locators,
        }
    }

    /// The reference distance of the plan: the group target of largest magnitude.
    fn reference(&self) -> f64 {
        self.targets
            .values()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(0.0)
    }

    /// Each group's share of a step planned for `reference`.
    fn shares(&self, reference: f64) -> BTreeMap<u32, f64> {
        self.targets
            .iter()
            .map(|(k, t)| (*k, if reference != 0.0 { t / reference } else { 0.0 }))
            .collect()
    }

    /// A vertex's share: the mean over its faces' groups (fixed groups count 0).
    fn vertex_share(&self, v: usize, shares: &BTreeMap<u32, f64>, topo: &Topology) -> f64 {
        let faces = topo.vertex_faces(v);
        if faces.is_empty() {
            return 0.0;
        }
        faces
            .iter()
            .map(|&f| {
                shares
                    .get(&self.face_group[f as usize])
                    .copied()
                    .unwrap_or(0.0)
            })
            .sum::<f64>()
            / faces.len() as f64
    }

    /// Median distance (normalised, signed like each target) of each group's
    /// vertices to its own input faces; smooth-region vertices when it has any.
    fn measure(&self, x: &[DVec3], roles: &[VertexRole], topo: &Topology) -> BTreeMap<u32, f64> {
        self.locators
            .par_iter()
            .filter_map(|(g, locator, verts)| {
                let free: Vec<u32> = verts
                    .iter()
                    .copied()
                    .filter(|&v| roles[v as usize] == VertexRole::Free)
                    .collect();
                let pick = if free.is_empty() { verts } else { &free };
                let mut d: Vec<f64> = pick
                    .iter()
                    .filter(|&&v| !topo.vertex_faces(v as usize).is_empty())
                    .filter_map(|&v| locator.closest(x[v as usize]).map(|c| c.distance))
                    .collect();
                let sign = self.targets.get(g).copied().unwrap_or(1.0).signum();
                Some((*g, median(&mut d)? * sign))
            })
            .collect()
    }
}

/// The upper median of `d` (reordered in place); `None` when it is empty.
fn median(d: &mut [f64]) -> Option<f64> {
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(d[mid])
}

/// Offsets `mesh` (model units) by `params`, returning the new mesh (same
/// connectivity and patches) and the report.
pub fn offset(
    mesh: &TriMesh,
    params: &OffsetParams,
    progress: &mut dyn Progress,
    cancel: &CancelToken,
) -> Result<(TriMesh, OffsetReport), OffsetError> {
    let mut run = Offsetter::new(mesh, params)?;
    run.run(progress, cancel)?;
    Ok((run.mesh(), run.report().clone()))
}

/// Longest move of a coordinate in one LM trial step, in sigmas (ours): the
/// field's linear model holds over a fraction of sigma; measured on joint, the
/// uncapped Gauss-Newton steps (up to 8 sigma) were all rejected.
const MAX_STEP_SIGMAS: f64 = 0.5;

/// The patches whose primitives guide the mitered start: the input's own
/// (one id per face), else, with the mitered start, its regions bounded by
/// feature edges (dihedral angle above `params.feature_angle`), the patches
/// `--segment` makes. Without the mitered start (the paper's scheme, for
/// comparison) a mesh without patch ids keeps none.
///
/// Why a mesh without patch ids gets them here (ours, session 26): without
/// primitives every vertex of an STL or OFF export takes the facets' miter,
/// whose least squares over the facets drifts step after step, so its
/// planes stop being planes. On the prepared featuretype export at +2% the
/// bottom rims of its through holes ended at a height spread (standard
/// deviation) of 4.2e-4 instead of 0, and the faces next to them turned by
/// up to 27 degrees. The segments change nothing else: the feature edges
/// and the relaxation's roles still come from the dihedral angles.
fn miter_patches(unit: &TriMesh, topo: &Topology, params: &OffsetParams) -> Option<Vec<u32>> {
    match unit.patches.as_deref() {
        Some(ids) if ids.len() == unit.num_faces() => Some(ids.to_vec()),
        _ if params.mitered_start => Some(segment_by_features(unit, topo, params.feature_angle)),
        _ => None,
    }
}

/// The patches `ids` (one per face of `unit`, normalised units) that fit a
/// plane, sphere, cylinder or cone within [`DEFAULT_CLASSIFY_TOLERANCE`] of
/// the major axis, by id: their normal lines guide the mitered start.
fn primitive_shapes(unit: &TriMesh, ids: &[u32]) -> BTreeMap<u32, Shape> {
    if ids.len() != unit.num_faces() {
        return BTreeMap::new();
    }
    classify_patches(unit, ids, DEFAULT_CLASSIFY_TOLERANCE)
        .into_iter()
        .filter(|p| {
            p.relative_rms
                .is_some_and(|r| r <= DEFAULT_CLASSIFY_TOLERANCE)
        })
        .filter_map(|p| {
            let shape = p.fit?.shape;
            (shape.kind() != SurfaceKind::Quadric).then_some((p.id, shape))
        })
        .collect()
}

fn positions(x: &[f64]) -> Vec<DVec3> {
    x.chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect()
}

fn push_sharp_pattern(p: &mut JacobianPattern, hinges: &[Hinge]) {
    for h in hinges {
        p.push_row(
            [h.a, h.b, h.c, h.d]
                .into_iter()
                .flat_map(|v| [3 * v, 3 * v + 1, 3 * v + 2]),
        );
    }
}

fn sharp_residuals(hinges: &[Hinge], x: &[DVec3], w: f64, kind: SharpResidual, out: &mut [f64]) {
    out.par_iter_mut()
        .zip(hinges)
        .for_each(|(o, h)| *o = w * sharp::residual(h, x, kind));
}

fn sharp_jacobian(hinges: &[Hinge], x: &[DVec3], w: f64, kind: SharpResidual, out: &mut [f64]) {
    out.par_chunks_mut(12).zip(hinges).for_each(|(o, h)| {
        for (k, g) in sharp::gradient(h, x, kind).iter().enumerate() {
            o[3 * k] = w * g.x;
            o[3 * k + 1] = w * g.y;
            o[3 * k + 2] = w * g.z;
        }
    });
}

/// The backward step: field rows, then sharp rows.
struct BackwardProblem<'a> {
    field: BackwardField,
    mesh: TriMesh,
    topo: &'a Topology,
    hinges: &'a [Hinge],
    sharp_weight: f64,
    kind: SharpResidual,
    sigma: f64,
    tolerance: f64,
    /// Quadric rows; their parameters follow the `3 |V|` coordinates in `x`.
    quadric: Option<QuadricTerm>,
    /// RMS distance of the quadric patches to their quadrics at the last
    /// residual evaluation (LM tests convergence right after evaluating).
    quadric_rms: f64,
    /// The solve has converged only once `quadric_rms` is at most this.
    quadric_tolerance: f64,
}

impl BackwardProblem<'_> {
    /// `x` split into vertex coordinates and quadric parameters.
    fn split<'x>(&self, x: &'x [f64]) -> (&'x [f64], &'x [f64]) {
        x.split_at((3 * self.mesh.num_vertices()).min(x.len()))
    }

    fn quadric_rows(&self) -> usize {
        self.quadric.as_ref().map_or(0, QuadricTerm::num_rows)
    }

    fn field_of(&mut self, x: &[f64]) -> Option<SmoothedWindingNumber> {
        self.mesh.positions = positions(self.split(x).0);
        SmoothedWindingNumber::new(&self.mesh, self.sigma, FieldOptions::offsetting()).ok()
    }
}

impl LeastSquares for BackwardProblem<'_> {
    fn pattern(&self) -> JacobianPattern {
        let extra = self.quadric.as_ref().map_or(0, QuadricTerm::num_params);
        let mut p = JacobianPattern::new(3 * self.mesh.num_vertices() + extra);
        self.field.push_pattern(&mut p);
        push_sharp_pattern(&mut p, self.hinges);
        if let Some(q) = &self.quadric {
            q.push_pattern(&mut p);
        }
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let rows = self.field.num_rows();
        let sharp_end = rows + self.hinges.len();
        out.clear();
        out.resize(sharp_end + self.quadric_rows(), f64::NAN);
        if let Some(f) = self.field_of(x) {
            self.field.residuals(&f, &mut out[..rows]);
        }
        sharp_residuals(
            self.hinges,
            &self.mesh.positions,
            self.sharp_weight,
            self.kind,
            &mut out[rows..sharp_end],
        );
        if let Some(q) = &self.quadric {
            let params = self.split(x).1;
            q.residuals(&self.mesh.positions, params, &mut out[sharp_end..]);
            self.quadric_rms = q.distance_rms(&self.mesh.positions, params);
        }
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let nnz = self.field.nnz();
        let sharp_end = nnz + 12 * self.hinges.len();
        let quadric_nnz = self.quadric.as_ref().map_or(0, QuadricTerm::nnz);
        out.clear();
        out.resize(sharp_end + quadric_nnz, 0.0);
        self.mesh.positions = positions(self.split(x).0);
        self.field.jacobian(
            &self.mesh.positions,
            self.topo,
            &self.mesh.faces,
            self.sigma,
            JACOBIAN_ORDER,
            &mut out[..nnz],
        );
        sharp_jacobian(
            self.hinges,
            &self.mesh.positions,
            self.sharp_weight,
            self.kind,
            &mut out[nnz..sharp_end],
        );
        if let Some(q) = &self.quadric {
            q.jacobian(&self.mesh.positions, self.split(x).1, &mut out[sharp_end..]);
        }
    }

    fn damping_rows(&self) -> usize {
        self.field.num_rows()
    }

    fn converged(&self, r: &[f64]) -> bool {
        // Without the quadric test a good mitered start would end the solve
        // before the quadric rows had any say.
        self.field_error_rms(r)
            .is_some_and(|rms| rms < self.tolerance)
            && (self.quadric.is_none() || self.quadric_rms <= self.quadric_tolerance)
    }

    fn field_error_rms(&self, r: &[f64]) -> Option<f64> {
        let rows = self.field.num_rows();
        let sum: f64 = self.field.field_errors(r.get(..rows)?).map(|e| e * e).sum();
        Some((sum / rows.max(1) as f64).sqrt())
    }
}

/// The forward step: field rows, stability rows, then sharp rows.
struct ForwardProblem<'a> {
    field: ForwardField,
    old: SmoothedWindingNumber,
    hinges: &'a [Hinge],
    sharp_weight: f64,
    kind: SharpResidual,
    num_vertices: usize,
}

impl LeastSquares for ForwardProblem<'_> {
    fn pattern(&self) -> JacobianPattern {
        let mut p = JacobianPattern::new(3 * self.num_vertices);
        self.field.push_pattern(&mut p);
        push_sharp_pattern(&mut p, self.hinges);
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let rows = self.field.num_rows();
        let x = positions(x);
        out.clear();
        out.resize(rows + self.hinges.len(), 0.0);
        self.field.residuals(&self.old, &x, &mut out[..rows]);
        sharp_residuals(
            self.hinges,
            &x,
            self.sharp_weight,
            self.kind,
            &mut out[rows..],
        );
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let nnz = self.field.nnz();
        let x = positions(x);
        out.clear();
        out.resize(nnz + 12 * self.hinges.len(), 0.0);
        self.field.jacobian(&self.old, &x, &mut out[..nnz]);
        sharp_jacobian(
            self.hinges,
            &x,
            self.sharp_weight,
            self.kind,
            &mut out[nnz..],
        );
    }

    fn damping_rows(&self) -> usize {
        self.field.num_field_rows()
    }

    fn converged(&self, _r: &[f64]) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;
    use crate::offset::{Distance, NoProgress};

    /// A run on the unit cube of `n` segments per edge, sigma 0.03.
    fn cube_run(n: u32, distance: f64) -> (OffsetParams, Offsetter) {
        let cube = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), n);
        let params = OffsetParams {
            distance: Distance::Absolute(distance),
            sigma: 0.03,
            ..OffsetParams::default()
        };
        let run = Offsetter::new(&cube, &params).unwrap();
        (params, run)
    }

    #[test]
    fn feature_hinges_keep_the_input_angle_and_smooth_ones_follow_the_step() {
        let (params, mut run) = cube_run(6, 0.06);
        let input_rests: Vec<f64> = run.hinges.iter().map(|h| h.rest).collect();
        let features = run.feature_hinge.iter().filter(|&&f| f).count();
        // 12 cube edges of 6 segments each.
        assert_eq!(features, 12 * 6);
        for _ in 0..2 {
            run.step(&mut NoProgress, &CancelToken::new()).unwrap();
        }
        let kind = params.sharp_residual;
        // Step 2 took its smooth rests from the mesh after step 1.
        let after_one = run.history[1].clone();
        let mut moved = 0;
        for ((h, &feature), rest) in run.hinges.iter().zip(&run.feature_hinge).zip(&input_rests) {
            if feature {
                assert_eq!(h.rest.to_bits(), rest.to_bits(), "a feature hinge moved");
            } else {
                let want = sharp::value(h, &after_one, kind);
                assert!((h.rest - want).abs() < 1e-12, "{} vs {want}", h.rest);
                moved += usize::from(h.rest != *rest);
            }
        }
        assert!(moved > 0, "relaxation changed no smooth dihedral");
    }

    #[test]
    fn a_run_whose_steps_are_all_given_back_stops() {
        let (_, mut run) = cube_run(4, 0.06);
        for _ in 0..MAX_STALLED_STEPS - 1 {
            run.count_stalled_steps(true);
        }
        // A step that moves resets the count.
        run.count_stalled_steps(false);
        for _ in 0..MAX_STALLED_STEPS - 1 {
            run.count_stalled_steps(true);
        }
        assert!(!run.is_done() && !run.report.stalled);
        run.count_stalled_steps(true);
        assert!(run.report.stalled && run.is_done());
        // The run ends where it stands, measured, and takes no further step.
        assert_eq!(run.report.measured.len(), 1);
        assert!(
            run.step(&mut NoProgress, &CancelToken::new())
                .unwrap()
                .is_none()
        );
        assert_eq!(run.steps_done(), 0);
    }

    #[test]
    fn the_held_relaxation_moves_only_the_held_vertices_surroundings() {
        let (params, mut run) = cube_run(24, 0.03);
        let mut mesh = run.current_unit();
        // A smooth vertex at the middle of the face z = 0.5, pushed off the
        // centre of its neighbours along the face.
        let centre = run.norm.to_unit(DVec3::new(0.0, 0.0, 0.5));
        let v = (0..mesh.num_vertices())
            .min_by(|&a, &b| {
                let da = mesh.positions[a].distance(centre);
                da.total_cmp(&mesh.positions[b].distance(centre))
            })
            .unwrap();
        assert_eq!(run.roles[v], VertexRole::Free);
        let ring = run.topo.vertex_neighbors(v).to_vec();
        let spacing = mesh.positions[v].distance(mesh.positions[ring[0] as usize]);
        mesh.positions[v] += DVec3::new(0.3 * spacing, 0.0, 0.0);
        let off_centre = |m: &TriMesh| {
            let mean =
                ring.iter().map(|&u| m.positions[u as usize]).sum::<DVec3>() / ring.len() as f64;
            m.positions[v].distance(mean)
        };
        let before = mesh.clone();
        // Nothing held yet: nothing moves.
        run.relax_around_held(&mut mesh);
        assert_eq!(mesh.positions, before.positions);
        run.ever_held[v] = true;
        run.relax_around_held(&mut mesh);
        assert!(
            off_centre(&mesh) < 0.5 * off_centre(&before),
            "{} -> {}",
            off_centre(&before),
            off_centre(&mesh)
        );
        let mut near = vec![false; mesh.num_vertices()];
        near[v] = true;
        run.topo.grow_rings(&mut near, HELD_RELAX_RINGS);
        let moved = (0..mesh.num_vertices()).filter(|&u| mesh.positions[u] != before.positions[u]);
        assert!(
            moved.clone().count() > ring.len(),
            "the surroundings relax too"
        );
        assert!(moved.clone().all(|u| near[u]), "only within the rings");
        // The face stays flat.
        for u in moved {
            assert!((mesh.positions[u].z - before.positions[u].z).abs() < 1e-12);
        }
        // Turned off, the held vertex keeps its place.
        run.params = OffsetParams {
            held_relax_passes: 0,
            ..params
        };
        let mut off = before.clone();
        run.relax_around_held(&mut off);
        assert_eq!(off.positions, before.positions);
    }

    #[test]
    fn the_held_shape_solve_moves_only_the_held_vertices_and_their_ring() {
        let (params, mut run) = cube_run(12, 0.03);
        let mut mesh = run.current_unit();
        // A vertex inside the cube's edge x = y = 0.5, pushed off the edge
        // diagonally: the edge's dihedral angles there break.
        let target = run.norm.to_unit(DVec3::new(0.5, 0.5, 0.0));
        let v = (0..mesh.num_vertices())
            .min_by(|&a, &b| {
                let da = mesh.positions[a].distance(target);
                da.total_cmp(&mesh.positions[b].distance(target))
            })
            .unwrap();
        assert!(matches!(run.roles[v], VertexRole::Line(..)));
        let spacing =
            mesh.positions[v].distance(mesh.positions[run.topo.vertex_neighbors(v)[0] as usize]);
        mesh.positions[v] += DVec3::new(0.3 * spacing, 0.3 * spacing, 0.0);
        let hinges = run.hinges.clone();
        let error = |m: &TriMesh| {
            hinges
                .iter()
                .map(|h| sharp::residual(h, &m.positions, params.sharp_residual).abs())
                .fold(0.0, f64::max)
        };
        let before = mesh.clone();
        // Nothing held yet: nothing moves.
        assert!(run.solve_held_shape(&mut mesh, false).unwrap().is_none());
        assert_eq!(mesh.positions, before.positions);
        run.ever_held[v] = true;
        let (report, guard) = run.solve_held_shape(&mut mesh, false).unwrap().unwrap();
        assert!(
            report.hinge_energy_after < 0.01 * report.hinge_energy_before,
            "{report:?}"
        );
        assert_eq!(guard.held_vertices, 0);
        assert!(
            error(&mesh) < 0.1 * error(&before),
            "largest hinge error {} -> {} rad",
            error(&before),
            error(&mesh)
        );
        let mut near = vec![false; mesh.num_vertices()];
        near[v] = true;
        run.topo.grow_rings(&mut near, HELD_SHAPE_RINGS);
        assert_eq!(report.vertices, near.iter().filter(|&&n| n).count());
        for (u, _) in near.iter().enumerate().filter(|(_, inside)| !**inside) {
            assert_eq!(mesh.positions[u], before.positions[u], "vertex {u} moved");
        }
        // Given back whole, or turned off: nothing moves.
        let mut off = before.clone();
        assert!(run.solve_held_shape(&mut off, true).unwrap().is_none());
        run.params = OffsetParams {
            held_shape_iterations: 0,
            ..params.clone()
        };
        assert!(run.solve_held_shape(&mut off, false).unwrap().is_none());
        // Without the sharp term there are no input angles to go back to.
        run.params = OffsetParams {
            sharp: false,
            ..params
        };
        assert!(run.solve_held_shape(&mut off, false).unwrap().is_none());
        assert_eq!(off.positions, before.positions);
    }

    #[test]
    fn the_compensation_goes_by_the_vertices_the_guard_never_held() {
        let (_, mut run) = cube_run(4, 0.03);
        while run.steps_done() < run.plan.len() {
            run.step(&mut NoProgress, &CancelToken::new()).unwrap();
        }
        // Nothing was held on the cube: both medians are the same.
        assert!(!run.ever_held.iter().any(|&h| h));
        let both: Vec<Option<f64>> = run.report.measured.iter().map(|&m| Some(m)).collect();
        assert_eq!(run.report.measured_unheld, both);
        let t = run.report.target;
        // Held vertices far short, the others 2% short: the schedule's miss.
        run.report.measured = vec![0.8 * t];
        run.report.measured_unheld = vec![Some(0.98 * t)];
        assert!(run.wants_compensation(), "2% short");
        // The others on target: nothing to compensate, however short the median.
        run.report.measured_unheld = vec![Some(0.999 * t)];
        assert!(!run.wants_compensation(), "what held vertices lack");
        // Every vertex was held at some step: nothing to go by.
        run.report.measured_unheld = vec![None];
        assert!(!run.wants_compensation(), "all held");
    }

    #[test]
    fn a_compensation_that_misses_by_more_is_given_back() {
        let (_, mut run) = cube_run(4, 0.03);
        let t = run.report.target;
        run.report.measured = vec![0.99 * t, 0.98 * t];
        run.report.measured_unheld = run.report.measured.iter().map(|&m| Some(m)).collect();
        assert!(run.last_compensation_made_it_worse(), "1% -> 2% short");
        run.report.measured = vec![0.98 * t, 1.01 * t];
        run.report.measured_unheld = run.report.measured.iter().map(|&m| Some(m)).collect();
        assert!(
            !run.last_compensation_made_it_worse(),
            "2% short -> 1% over"
        );
        run.report.measured = vec![0.98 * t];
        run.report.measured_unheld = vec![Some(0.98 * t)];
        assert!(!run.last_compensation_made_it_worse(), "nothing to compare");

        run.report.measured.clear();
        run.report.measured_unheld.clear();
        run.step(&mut NoProgress, &CancelToken::new()).unwrap();
        let before = run.history[0].clone();
        assert_ne!(run.history[1], before, "the step moved nothing");
        run.give_back_last_step();
        assert_eq!(run.history[1], before);
        assert_eq!(run.steps_done(), 1);
        assert!(!run.wants_compensation());
        let remeasured = run.report.measured.last().copied().unwrap() / run.norm.scale;
        assert!(
            remeasured.abs() < 1e-12,
            "the input is at distance 0: {remeasured}"
        );
    }
}
