//! The step loop of Algorithm 1: plan steps from the target distance, run one
//! Levenberg–Marquardt solve per step, relax, measure, compensate.

use super::energy::backward::BackwardField;
use super::energy::forward::ForwardField;
use super::energy::sharp::{self, Hinge};
use super::error::OffsetError;
use super::lm::{LeastSquares, LmOptions, levenberg_marquardt};
use super::params::{OffsetParams, Scheme, SharpResidual};
use super::progress::{CancelToken, Progress, ProgressEvent};
use super::relax::{VertexRole, relax, vertex_roles};
use super::schedule::{compensation, plan_steps, plane_step};
use super::sparse_solve::JacobianPattern;
use super::untangle::{AllowedPairs, UntangleOptions, UntangleReport, untangle};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::mesh::{EdgeKind, Normalization, SurfaceLocator, Topology, TriMesh, classify_edges};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Gauss–Legendre order of the angular quadrature in Jacobians.
const JACOBIAN_ORDER: usize = 4;
/// At most this many compensating steps are added after the plan.
const MAX_COMPENSATIONS: usize = 2;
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
    /// RMS of `W(s_i) - target_i` after the solve.
    pub field_rms: f64,
    /// Seconds: whole step, field residuals, Jacobians, linear algebra, relaxation.
    pub seconds: StepTimes,
    /// The self-intersection repair after the step.
    pub untangle: UntangleReport,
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
}

/// The whole run.
#[derive(Clone, Debug, Serialize)]
pub struct OffsetReport {
    /// Parameters used.
    pub params: OffsetParams,
    /// Target distance in model units (signed).
    pub target: f64,
    /// Sigma in model units.
    pub sigma: f64,
    /// Every step.
    pub steps: Vec<StepReport>,
    /// Median distance of smooth-region vertices to the input after each measurement (model units).
    pub measured: Vec<f64>,
    /// Whether the run was cancelled before finishing.
    pub cancelled: bool,
}

/// An offset run that can be advanced step by step (the editor) or run to the end (the CLI).
pub struct Offsetter {
    params: OffsetParams,
    norm: Normalization,
    faces: Vec<[u32; 3]>,
    patches: Option<Vec<u32>>,
    topo: Topology,
    hinges: Vec<Hinge>,
    roles: Vec<VertexRole>,
    locator: SurfaceLocator,
    /// Positions (normalised units) after each completed step; entry 0 is the input.
    history: Vec<Vec<DVec3>>,
    plan: Vec<f64>,
    compensations: usize,
    target_unit: f64,
    lambda: f64,
    /// Intersecting pairs that are not a step's fault (the input's own).
    allowed: AllowedPairs,
    report: OffsetReport,
}

impl Offsetter {
    /// Prepares a run on `mesh` (model units) with `params`.
    pub fn new(mesh: &TriMesh, params: &OffsetParams) -> Result<Self, OffsetError> {
        params.validate().map_err(OffsetError::InvalidParams)?;
        if mesh.faces.is_empty() {
            return Err(OffsetError::EmptyMesh);
        }
        let norm = Normalization::from_mesh(mesh);
        let mut unit = mesh.clone();
        norm.apply(&mut unit);
        let topo = Topology::new(&unit);
        let kinds = classify_edges(&unit, &topo, params.feature_angle);
        let is_feature: Vec<bool> = kinds.iter().map(|k| *k != EdgeKind::Smooth).collect();
        let roles = vertex_roles(&topo, &is_feature);
        let allowed = if params.untangle {
            AllowedPairs::of(&unit, &topo)?
        } else {
            AllowedPairs::default()
        };
        let hinges = sharp::hinges(&unit, &topo, params.sharp_residual);
        let target_unit = params.distance.absolute(mesh.major_axis()) / norm.scale;
        let plan = plan_steps(target_unit, params.sigma, params.o_hat);
        let report = OffsetReport {
            params: params.clone(),
            target: target_unit * norm.scale,
            sigma: params.sigma * norm.scale,
            steps: Vec::new(),
            measured: Vec::new(),
            cancelled: false,
        };
        Ok(Self {
            params: params.clone(),
            norm,
            faces: unit.faces.clone(),
            patches: unit.patches.clone(),
            locator: SurfaceLocator::new(&unit),
            topo,
            hinges,
            roles,
            allowed,
            history: vec![unit.positions],
            plan,
            compensations: 0,
            target_unit,
            lambda: LmOptions::default().lambda,
            report,
        })
    }

    /// Steps planned so far (grows when a compensating step is added).
    pub fn planned_steps(&self) -> usize {
        self.plan.len()
    }

    /// Steps completed.
    pub fn steps_done(&self) -> usize {
        self.history.len() - 1
    }

    /// Whether every planned step (and compensation) is done.
    pub fn is_done(&self) -> bool {
        self.steps_done() >= self.plan.len() && !self.wants_compensation()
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

    /// Median distance (normalised units, signed like the target) of smooth-region
    /// vertices of the current mesh to the input.
    fn measure(&self) -> f64 {
        let x = &self.history[self.steps_done()];
        let mut d: Vec<f64> = (0..x.len())
            .into_par_iter()
            .filter(|&v| self.roles[v] == VertexRole::Free && !self.topo.vertex_faces(v).is_empty())
            .filter_map(|v| self.locator.closest(x[v]).map(|c| c.distance))
            .collect();
        if d.is_empty() {
            return 0.0;
        }
        let mid = d.len() / 2;
        d.select_nth_unstable_by(mid, f64::total_cmp);
        d[mid] * self.target_unit.signum()
    }

    fn wants_compensation(&self) -> bool {
        self.params.compensate
            && self.compensations < MAX_COMPENSATIONS
            && self.steps_done() >= self.plan.len()
            && self.target_unit != 0.0
            && self.report.measured.last().is_some_and(|&m| {
                (m / self.norm.scale - self.target_unit).abs()
                    > COMPENSATE_ABOVE * self.target_unit.abs()
            })
    }

    /// Runs the next step; `Ok(None)` when the run is complete.
    pub fn step(
        &mut self,
        progress: &mut dyn Progress,
        cancel: &CancelToken,
    ) -> Result<Option<StepReport>, OffsetError> {
        if self.steps_done() >= self.plan.len() {
            if self.report.measured.is_empty() && self.params.compensate {
                let m = self.measure();
                self.report.measured.push(m * self.norm.scale);
            }
            if !self.wants_compensation() {
                return Ok(None);
            }
            let m = self.report.measured.last().copied().unwrap_or(0.0) / self.norm.scale;
            let o = compensation(self.target_unit, m, self.params.sigma, self.params.o_hat);
            self.plan.push(o);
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
        let sigma = self.params.sigma;
        let field_k = SmoothedWindingNumber::new(&mesh_k, sigma, FieldOptions::default())?;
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
        let mut problem: Box<dyn LeastSquares> = match self.params.scheme {
            Scheme::Backward => Box::new(BackwardProblem {
                field: BackwardField::new(
                    &mesh_k,
                    &field_k,
                    o_hat,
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
            }),
            Scheme::Forward => Box::new(ForwardProblem {
                field: ForwardField::new(&mesh_k, &field_k, o_hat, self.params.forward_stability),
                old: field_k,
                hinges,
                sharp_weight,
                kind: self.params.sharp_residual,
                num_vertices: mesh_k.num_vertices(),
            }),
        };
        // Start from the mitered displacement of every vertex (ours): LM then only corrects.
        let start = if self.params.mitered_start {
            mitered_guess(&mesh_k, &self.topo, plane_step(sigma, o_hat))
        } else {
            mesh_k.positions.clone()
        };
        let mut x: Vec<f64> = start.iter().flat_map(|p| p.to_array()).collect();
        let options = LmOptions {
            max_iterations: self.params.max_lm_iterations,
            lambda: self.lambda,
            ..LmOptions::default()
        };
        let mut cancelled = false;
        let lm = levenberg_marquardt(problem.as_mut(), &mut x, &options, &mut |it| {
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
        // Warm start, but never from a value so small the next step starts undamped.
        self.lambda = lm.lambda.clamp(1e-6, 1e2);
        let mut mesh = mesh_k;
        mesh.positions = positions(&x);
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(OffsetError::NonFinite { step });
        }
        let field_rms = problem.field_error_rms(&lm.residuals).unwrap_or(f64::NAN);
        let t_relax = Instant::now();
        if self.params.relax {
            relax(&mut mesh, &self.topo, &self.roles);
        }
        let relax_time = t_relax.elapsed().as_secs_f64();
        let t_untangle = Instant::now();
        let untangled = if self.params.untangle {
            let start = &self.history[self.steps_done()];
            let (report, pairs) = untangle(
                start,
                &mut mesh,
                &self.topo,
                &self.allowed,
                &UntangleOptions::default(),
            )?;
            self.allowed.advance(&pairs);
            report
        } else {
            UntangleReport::default()
        };
        let untangle_time = t_untangle.elapsed().as_secs_f64();
        self.history.push(mesh.positions);
        let report = StepReport {
            step,
            o_hat,
            compensating,
            iterations: lm.iterations,
            energies: std::iter::once(lm.initial_energy)
                .chain(lm.energies.iter().copied())
                .collect(),
            converged: lm.converged,
            field_rms,
            seconds: StepTimes {
                total: t_step.elapsed().as_secs_f64(),
                residuals: lm.time_residuals,
                jacobian: lm.time_jacobian,
                solve: lm.time_solve,
                relax: relax_time,
                untangle: untangle_time,
            },
            untangle: untangled,
        };
        progress.event(&ProgressEvent::StepFinished {
            step,
            iterations: lm.iterations,
            energy: lm.final_energy,
        });
        self.report.steps.push(report.clone());
        if self.steps_done() >= self.plan.len() && self.params.compensate {
            let m = self.measure();
            self.report.measured.push(m * self.norm.scale);
        }
        if cancelled {
            self.report.cancelled = true;
        }
        Ok(Some(report))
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

/// Each vertex moved so that its incident face planes move by `delta` (signed):
/// the least-squares solution of `n_f . d = delta` over its faces (area
/// weighted), regularised towards `delta` times the vertex normal so edges and
/// flat regions stay determined. A corner of a cube gets the exact miter.
fn mitered_guess(mesh: &TriMesh, topo: &Topology, delta: f64) -> Vec<DVec3> {
    const REGULARISE: f64 = 1e-3;
    (0..mesh.num_vertices())
        .into_par_iter()
        .map(|v| {
            let p = mesh.positions[v];
            let mut m = glam::DMat3::ZERO;
            let mut rhs = DVec3::ZERO;
            let mut normal = DVec3::ZERO;
            let mut area = 0.0;
            for &f in topo.vertex_faces(v) {
                let c = mesh.face_cross(f as usize);
                let a = 0.5 * c.length();
                if a <= 0.0 {
                    continue;
                }
                let n = c / (2.0 * a);
                m += glam::DMat3::from_cols(n * n.x, n * n.y, n * n.z) * a;
                rhs += n * (a * delta);
                normal += n * a;
                area += a;
            }
            if area <= 0.0 {
                return p;
            }
            let nbar = normal.normalize_or_zero();
            m += glam::DMat3::IDENTITY * (REGULARISE * area);
            rhs += nbar * (REGULARISE * area * delta);
            let d = m.inverse() * rhs;
            // A needle tip's miter is unbounded; the field corrects what the clamp leaves.
            let limit = 3.0 * delta.abs();
            let d = if d.is_finite() {
                d.clamp_length_max(limit)
            } else {
                nbar * delta
            };
            p + d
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
}

impl BackwardProblem<'_> {
    fn field_of(&mut self, x: &[f64]) -> Option<SmoothedWindingNumber> {
        self.mesh.positions = positions(x);
        SmoothedWindingNumber::new(&self.mesh, self.sigma, FieldOptions::default()).ok()
    }
}

impl LeastSquares for BackwardProblem<'_> {
    fn pattern(&self) -> JacobianPattern {
        let mut p = JacobianPattern::new(3 * self.mesh.num_vertices());
        self.field.push_pattern(&mut p);
        push_sharp_pattern(&mut p, self.hinges);
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let rows = self.field.num_rows();
        out.clear();
        out.resize(rows + self.hinges.len(), f64::NAN);
        if let Some(f) = self.field_of(x) {
            self.field.residuals(&f, &mut out[..rows]);
        }
        sharp_residuals(
            self.hinges,
            &self.mesh.positions,
            self.sharp_weight,
            self.kind,
            &mut out[rows..],
        );
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let nnz = self.field.nnz();
        out.clear();
        out.resize(nnz + 12 * self.hinges.len(), 0.0);
        self.mesh.positions = positions(x);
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
            &mut out[nnz..],
        );
    }

    fn damping_rows(&self) -> usize {
        self.field.num_rows()
    }

    fn converged(&self, r: &[f64]) -> bool {
        self.field_error_rms(r)
            .is_some_and(|rms| rms < self.tolerance)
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
