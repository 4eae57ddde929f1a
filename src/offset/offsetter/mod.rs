//! The step loop of Algorithm 1: plan steps from the target distance, run one
//! Levenberg–Marquardt solve per step, relax, measure, compensate.

mod guarded;
mod measure;
mod rewind;
mod step;
mod system;

use measure::{GroupControl, median};
use system::{miter_patches, primitive_shapes};

use super::controls::Controls;
use super::energy::backward::{BackwardField, SideValues, side_values};
use super::energy::forward::ForwardField;
use super::energy::quadric::{QuadricPatch, QuadricTerm, select_patches};
use super::energy::sharp::{self, Hinge};
use super::energy::step_problem::{BackwardProblem, ForwardProblem, invalid_vertices};
use super::energy::unknowns::{RoleUnknowns, VertexFrame, sheet_frame};
use super::error::OffsetError;
use super::held_shape::{HeldShapeOptions, HeldShapeReport, solve_held_shape};
use super::mitered_start::{MiterSheets, Start};
use super::params::{HELD_RELAX_RINGS, HELD_SHAPE_RINGS, OffsetParams, Scheme, SolveOptions};
use super::progress::{CancelToken, Progress, ProgressEvent};
use super::relax::{
    LineSpacing, VertexRole, relax_and_project, relax_region_and_project, vertex_roles,
};
use super::report::{Motion, OffsetReport, StepReport, StepTimes};
use super::schedule::{compensation, o_hat_for, plan_steps, plane_step};
use super::sliver_repair::{SliverRepairOptions, SliverReport, repair_slivers};
use super::untangle::{AllowedPairs, UntangleOptions, UntangleReport, untangle};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::least_squares::{FixedUnknowns, LeastSquares, LmOptions, levenberg_marquardt_until};
use crate::mesh::patches::{DEFAULT_CLASSIFY_TOLERANCE, classify_patches};
use crate::mesh::quadric_fit::{Shape, SurfaceKind};
use crate::mesh::{
    EdgeKind, Normalization, Topology, TriMesh, classify_edges, segment_by_features,
};
use crate::metrics::{PLAIN_GWN_SIGMA, SIGN_FIELD_BETA, is_kept, kept_vertices_with};
use crate::spatial::SurfaceLocator;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

/// A step given back whole is split into two of half its distance while its
/// expected offset is above `o_hat / MAX_STEP_SPLIT` (a full default step can
/// be split four times: 0.2, 0.103, 0.052, 0.026, 0.013).
const MAX_STEP_SPLIT: f64 = 8.0;
/// At most this many compensating steps are added after the plan.
const MAX_COMPENSATIONS: usize = 2;

/// The run stops when this many steps in a row were given back whole by the
/// untangle guard: the surface cannot move on without new self-intersections
/// or flipped faces, and each further try costs a full step. Measured on the
/// gallery's reports: the longest such run that a moving
/// step still followed was 4 (sh2 at -2%); the runs that went on, 43 steps on
/// sh2 -2% and 110 on the wing at +2%, never moved the surface again.
pub const MAX_STALLED_STEPS: usize = 8;
/// A step with quadric patches converges once their vertices are within this
/// many sigma (RMS) of their quadrics.
const QUADRIC_TOLERANCE_SIGMAS: f64 = 1e-3;
/// A compensating step follows while the median distance of the smooth
/// vertices the exact offset keeps surface for misses the target by more
/// than this fraction.
pub const COMPENSATE_ABOVE: f64 = 0.003;

/// One step's nonlinear least-squares system, as [`Offsetter::step`] solves it.
pub struct StepSystem<'a> {
    /// Residuals and Jacobian over vertex coordinates (`3 v + axis`, then
    /// any quadric parameters): field rows first, then hinge rows, then
    /// quadric rows.
    pub problem: Box<dyn LeastSquares + 'a>,
    /// Each vertex's free axes (its role at the step start).
    pub frames: Vec<VertexFrame>,
    /// The positions the solve starts from (normalised units): the step's
    /// sharp offset, or the step-start mesh (`StartOptions::kind`).
    pub start: Vec<DVec3>,
    /// The quadric parameters' start values (empty without quadric patches).
    pub extra: Vec<f64>,
    /// The Levenberg–Marquardt options the step uses.
    pub lm_options: LmOptions,
    /// Field rows whose target comes from the sharp offset.
    pub sharp_targets: usize,
}

impl StepSystem<'_> {
    /// The problem over each vertex's free axes from the start, and its
    /// unknowns at the start (zero, then the quadric parameters).
    pub fn reduced(&mut self) -> (RoleUnknowns<'_>, Vec<f64>) {
        let reduced = RoleUnknowns::new(
            self.problem.as_mut(),
            self.start.clone(),
            self.frames.clone(),
            self.extra.len(),
        );
        let t = reduced.zero_with(&self.extra);
        (reduced, t)
    }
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
    /// Vertices the exact offset by the target keeps surface for
    /// ([`crate::metrics::kept_vertices`]); `None` where it keeps none.
    kept: Option<Vec<bool>>,
    target_unit: f64,
    lambda: f64,
    /// Intersecting pairs that are not a step's fault (the input's own).
    allowed: AllowedPairs,
    report: OffsetReport,
    /// After each completed step (entry 0: before the first), what the next
    /// step starts from besides the positions ([`Offsetter::rewind`]).
    carries: Vec<rewind::StepCarry>,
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
        if controls.is_active() && params.solve.scheme != Scheme::Backward {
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
        let allowed = if params.guard.untangle {
            AllowedPairs::of(&unit, &topo)?
        } else {
            AllowedPairs::default()
        };
        let hinges = sharp::hinges(&unit, &topo, params.solve.sharp_residual);
        let feature_hinge = hinges
            .iter()
            .map(|h| topo.find_edge(h.a, h.b).is_some_and(|e| is_feature[e]))
            .collect();
        let quadric_patches =
            select_patches(&unit, &params.solve.quadric).map_err(OffsetError::InvalidParams)?;
        let mut target_unit = params.distance.absolute(mesh.major_axis()) / norm.scale;
        if !controls.is_active() {
            refuse_nothing_left(mesh, &topo, params)?;
        }
        let locator = SurfaceLocator::new(&unit);
        let groups = controls
            .is_active()
            .then(|| GroupControl::new(mesh, &unit, &locator, controls, target_unit, norm.scale));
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
                solve: SolveOptions {
                    linear_solver: Some(params.solver()),
                    ..params.solve.clone()
                },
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
        let kept =
            Some(kept_vertices_with(&unit, &locator, target_unit)).filter(|k| k.iter().any(|&k| k));
        let mut run = Self {
            params: params.clone(),
            norm,
            faces: unit.faces.clone(),
            patches: unit.patches.clone(),
            locator,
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
            kept,
            target_unit,
            lambda: LmOptions::default().lambda,
            report,
            carries: Vec::new(),
        };
        run.carries.push(run.carry());
        Ok(run)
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

    /// Distance one full step moves a plane, model units.
    pub fn step_distance(&self) -> f64 {
        plane_step(self.params.sigma, self.params.o_hat) * self.norm.scale
    }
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

/// Each vertex's trust radius at the start of a step's solve, in sigmas:
/// the field's linear model holds over about a sigma (ours).
const TRUST_RADIUS_SIGMAS: f64 = 1.0;
/// The largest trust radius a vertex's may grow to, in sigmas: a crease's
/// miter can ask for three step distances, 1.6 sigma.
const MAX_TRUST_RADIUS_SIGMAS: f64 = 4.0;
/// A step's solve stops once an accepted trial lowers its energy by less
/// than this fraction of the step's start energy (ours): measured on shell1
/// +2%, 1e-3 left p05 at 0.979 of the target and 1e-4 at 0.993, for 30%
/// more iterations.
const MIN_RELATIVE_GAIN: f64 = 1e-4;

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

    /// Feature hinges keep the input's rest angle (a cube's edges), smooth
    /// ones take the step start's (a sphere, whose relaxation slides
    /// vertices along it and so changes its dihedral angles).
    #[test]
    fn feature_hinges_keep_the_input_angle_and_smooth_ones_follow_the_step() {
        let sphere = crate::mesh::icosphere(3, 0.5);
        let params = OffsetParams {
            distance: Distance::Absolute(0.06),
            sigma: 0.03,
            ..OffsetParams::default()
        };
        for (mesh, features) in [
            (box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 6), 12 * 6),
            (sphere, 0),
        ] {
            let mut run = Offsetter::new(&mesh, &params).unwrap();
            let input_rests: Vec<f64> = run.hinges.iter().map(|h| h.rest).collect();
            // 12 cube edges of 6 segments each; a sphere has none.
            assert_eq!(run.feature_hinge.iter().filter(|&&f| f).count(), features);
            for _ in 0..2 {
                run.step(&mut NoProgress, &CancelToken::new()).unwrap();
            }
            let kind = params.solve.sharp_residual;
            // Step 2 took its smooth rests from the mesh after step 1.
            let after_one = run.history[1].clone();
            let mut moved = 0;
            for ((h, &feature), rest) in run.hinges.iter().zip(&run.feature_hinge).zip(&input_rests)
            {
                if feature {
                    assert_eq!(h.rest.to_bits(), rest.to_bits(), "a feature hinge moved");
                } else {
                    let want = sharp::value(h, &after_one, kind);
                    assert!((h.rest - want).abs() < 1e-12, "{} vs {want}", h.rest);
                    moved += usize::from(h.rest != *rest);
                }
            }
            if features == 0 {
                assert!(moved > 0, "relaxation changed no smooth dihedral");
            }
        }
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
        let (_, mut run) = cube_run(24, 0.03);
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
        run.params.repair.held_relax_passes = 0;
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
                .map(|h| sharp::residual(h, &m.positions, params.solve.sharp_residual).abs())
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
        run.params.repair.held_shape_iterations = 0;
        assert!(run.solve_held_shape(&mut off, false).unwrap().is_none());
        // Without the sharp term there are no input angles to go back to.
        run.params.repair.held_shape_iterations = params.repair.held_shape_iterations;
        run.params.solve.sharp = false;
        assert!(run.solve_held_shape(&mut off, false).unwrap().is_none());
        assert_eq!(off.positions, before.positions);
    }

    /// The closed part's side values without a field are what the plain
    /// winding number (the slow path) gives, within that field's own error
    /// (beta 1.5: up to 2.3e-3 on this cube, nearly the same on both sides
    /// of a face, whose jump is 1 within 1.1e-3, its points lying 1e-4 of
    /// the face's size off it); two nested parts, whose inner faces have
    /// winding numbers 1 and 2 beside them, are left to the field.
    #[test]
    fn a_closed_embedded_part_takes_its_side_values_without_the_field() {
        let (_, run) = cube_run(4, 0.03);
        let unit = run.current_unit();
        let fast = run.side_values(&unit).unwrap();
        let slow = system::plain_side_values(&unit).unwrap();
        assert!(fast.iter().all(|s| *s == SideValues::CLOSED));
        let worst = slow.iter().fold((0.0f64, 0.0f64), |(o, j), s| {
            (
                o.max(s.outside.abs()),
                j.max((s.inside - s.outside - 1.0).abs()),
            )
        });
        eprintln!(
            "plain field: |outside| up to {:.2e}, jump off 1 by up to {:.2e}",
            worst.0, worst.1
        );
        for (f, s) in slow.iter().enumerate() {
            assert!(
                s.outside.abs() < 5e-3 && (s.inside - s.outside - 1.0).abs() < 2e-3,
                "face {f}: {s:?}"
            );
        }
        let mut nested = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 4);
        nested.append(&box_mesh(DVec3::splat(-0.2), DVec3::splat(0.2), 4));
        let params = OffsetParams {
            distance: Distance::Absolute(0.03),
            sigma: 0.03,
            ..OffsetParams::default()
        };
        let run = Offsetter::new(&nested, &params).unwrap();
        let unit = run.current_unit();
        let sides = run.side_values(&unit).unwrap();
        let inner_face = nested.num_faces() - 1;
        assert!(
            (sides[inner_face].inside - 2.0).abs() < 5e-3,
            "{:?}",
            sides[inner_face]
        );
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
        // The cube keeps its surface at this distance; were it to keep none,
        // nothing could reach the target.
        assert!(run.kept.as_ref().is_some_and(|k| k.iter().all(|&k| k)));
        run.report.measured_unheld = vec![Some(0.98 * t)];
        run.kept = None;
        assert!(!run.wants_compensation(), "no surface kept");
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
