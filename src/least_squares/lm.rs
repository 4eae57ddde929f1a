//! Levenberg–Marquardt over a sparse Jacobian with a fixed pattern (paper A.2).
//!
//! Damping is `lambda * d * I`, with `d` the mean squared column norm of the
//! field rows only (docs/DESIGN.md section 4): Marquardt's `diag(J^T J)` would let the stiff
//! sharp-feature rows damp every step to nothing.

use super::linear_solver::{DampedSolver, LinearSolver};
use super::sparse_solve::{JacobianPattern, SolveError};
use rayon::prelude::*;
use std::time::Instant;

/// A nonlinear least-squares problem `min |r(x)|^2`.
pub trait LeastSquares {
    /// The fixed sparsity pattern of the Jacobian.
    fn pattern(&self) -> JacobianPattern;
    /// Residuals at `x` into `out` (resized by the callee); non-finite values reject `x`.
    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>);
    /// Jacobian values at `x`, in pattern order, into `out`.
    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>);
    /// How many leading rows set the damping scale.
    fn damping_rows(&self) -> usize;
    /// Whether the residual is good enough to stop.
    fn converged(&self, residuals: &[f64]) -> bool;
    /// RMS of the unweighted field errors in `residuals`, when the problem has them.
    fn field_error_rms(&self, _residuals: &[f64]) -> Option<f64> {
        None
    }
    /// Groups of unknowns that share a trust radius (a vertex's coordinates);
    /// unknowns in no group have none. Default: no groups.
    fn groups(&self) -> Vec<std::ops::Range<usize>> {
        Vec::new()
    }
    /// After residuals that could not be evaluated (a non-finite value: the
    /// trial is no point of the problem, e.g. it folds a face), the groups
    /// (indices into [`LeastSquares::groups`]) whose moves made it so.
    /// Default: none, and the whole trial is rejected.
    fn offenders(&self) -> Vec<usize> {
        Vec::new()
    }
}

/// How often one solved step is retried with the offending groups'
/// radii shrunk before it counts as rejected.
const MAX_LOCAL_RETRIES: usize = 8;

/// `inner` with some unknowns held where they are: their Jacobian columns are
/// zeroed, so the damped normal equations decouple them and give them an
/// increment of exactly 0 (the damping keeps the system definite).
pub struct FixedUnknowns<'a> {
    inner: &'a mut dyn LeastSquares,
    /// Positions in the Jacobian values whose column is fixed.
    zeroed: Vec<usize>,
}

impl<'a> FixedUnknowns<'a> {
    /// Wraps `inner`; `fixed[c]` says whether unknown `c` stays (missing entries: free).
    pub fn new(inner: &'a mut dyn LeastSquares, fixed: &[bool]) -> Self {
        let pattern = inner.pattern();
        let zeroed = pattern
            .cols
            .iter()
            .enumerate()
            .filter(|(_, c)| fixed.get(**c as usize).copied().unwrap_or(false))
            .map(|(k, _)| k)
            .collect();
        Self { inner, zeroed }
    }
}

impl LeastSquares for FixedUnknowns<'_> {
    fn pattern(&self) -> JacobianPattern {
        self.inner.pattern()
    }
    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.inner.residuals(x, out);
    }
    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.inner.jacobian(x, out);
        for &k in &self.zeroed {
            if let Some(v) = out.get_mut(k) {
                *v = 0.0;
            }
        }
    }
    fn damping_rows(&self) -> usize {
        self.inner.damping_rows()
    }
    fn converged(&self, residuals: &[f64]) -> bool {
        self.inner.converged(residuals)
    }
    fn field_error_rms(&self, residuals: &[f64]) -> Option<f64> {
        self.inner.field_error_rms(residuals)
    }
    fn groups(&self) -> Vec<std::ops::Range<usize>> {
        self.inner.groups()
    }
    fn offenders(&self) -> Vec<usize> {
        self.inner.offenders()
    }
}

/// Options of the solver.
#[derive(Clone, Copy, Debug)]
pub struct LmOptions {
    /// Iteration cap. Default 30.
    pub max_iterations: usize,
    /// Initial damping factor (relative to the damping scale). Default 1e-2.
    pub lambda: f64,
    /// A trial is accepted when its gain ratio (actual over predicted
    /// decrease of the energy) is above this. Default 1e-4: any decrease the
    /// model foresaw counts, so a good direction is never thrown away.
    pub min_gain: f64,
    /// Stop when two accepted iterations together lower the energy by less than
    /// this fraction (the energy has reached its floor). Default 0.02.
    pub min_decrease: f64,
    /// Stop after this many rejected trials in a row. Default 6.
    pub max_rejections: usize,
    /// Stop once an accepted trial lowers the energy by less than this
    /// fraction of the energy the solve started from: what is left to gain
    /// is negligible for the caller. Default 0 (off); the offsetter's steps
    /// pass 1e-4.
    pub min_relative_gain: f64,
    /// After an accepted trial whose gain ratio is at least this, the next
    /// iteration keeps the Jacobian (a chord step): the linear model held,
    /// and a Jacobian costs as much as several residual evaluations.
    /// Default 0.9; above 1 the Jacobian is always recomputed.
    pub keep_jacobian_gain: f64,
    /// Solver of the damped normal equations. Default [`LinearSolver::default`].
    pub linear_solver: LinearSolver,
    /// Initial trust radius of each group of unknowns ([`LeastSquares::groups`]:
    /// a vertex's coordinates), in the unknowns' units. A step longer than
    /// its group's radius is shortened to it, that group alone. Default
    /// infinity (no radius); the offsetter passes one sigma.
    pub radius: f64,
    /// Largest radius a group's may grow to. Default infinity.
    pub max_radius: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            lambda: 1e-2,
            min_gain: 1e-4,
            min_decrease: 0.02,
            max_rejections: 6,
            min_relative_gain: 0.0,
            keep_jacobian_gain: 0.9,
            linear_solver: LinearSolver::default(),
            radius: f64::INFINITY,
            max_radius: f64::INFINITY,
        }
    }
}

/// One iteration as reported to the caller.
#[derive(Clone, Copy, Debug)]
pub struct LmIteration {
    /// From 1.
    pub iteration: usize,
    /// Energy of the current (accepted) iterate.
    pub energy: f64,
    /// Damping after the update.
    pub lambda: f64,
    /// Whether the trial point was taken.
    pub accepted: bool,
}

/// What a solve did.
#[derive(Clone, Debug, Default)]
pub struct LmReport {
    /// Energy before the first iteration.
    pub initial_energy: f64,
    /// Energy of the result.
    pub final_energy: f64,
    /// Energy after each iteration.
    pub energies: Vec<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Trials accepted.
    pub accepted: usize,
    /// For each accepted trial, its length over the length of the damped
    /// Gauss–Newton step it came from (below 1 where trust radii shortened it).
    pub step_ratios: Vec<f64>,
    /// For each trial, its gain ratio (actual over predicted decrease).
    pub gains: Vec<f64>,
    /// Whether the problem's convergence test passed.
    pub converged: bool,
    /// Final damping factor (to warm-start the next step).
    pub lambda: f64,
    /// Residuals at the result.
    pub residuals: Vec<f64>,
    /// Seconds in residual evaluations.
    pub time_residuals: f64,
    /// Seconds in Jacobian evaluations.
    pub time_jacobian: f64,
    /// Seconds in assembling and solving the normal equations (symbolic analysis included).
    pub time_solve: f64,
    /// CG iterations over all linear solves (0 with Cholesky).
    pub linear_iterations: usize,
    /// Damped systems solved.
    pub solves: usize,
}

fn energy(r: &[f64]) -> f64 {
    let e: f64 = r.iter().map(|x| x * x).sum();
    if e.is_finite() { e } else { f64::INFINITY }
}

/// `|r + J dx|^2`, the linear model's energy after the step `dx`.
fn model_energy(p: &JacobianPattern, jac: &[f64], r: &[f64], dx: &[f64]) -> f64 {
    (0..p.num_rows())
        .into_par_iter()
        .map(|row| {
            let jd: f64 = (p.row_ptr[row]..p.row_ptr[row + 1])
                .map(|k| jac[k] * dx[p.cols[k] as usize])
                .sum();
            let m = r[row] + jd;
            m * m
        })
        .sum()
}

/// Minimises `problem` from `x` (updated in place) by Levenberg–Marquardt
/// with a trust region per group of unknowns. `on_iteration` may return
/// `false` to stop early (cancellation).
///
/// Each iteration solves `(J^T J + lambda d I) dx = -J^T r` (`d` the damping
/// scale of [`damping_scale`]), shortens each group's part of `dx` to the
/// group's radius, and compares the energy's actual decrease with the one
/// the linear model predicts. Their ratio, the gain, decides: a trial is
/// taken when the gain is above `min_gain`; lambda then falls the more the
/// better the model held (Nielsen's rule) and the radii of the groups that
/// were shortened grow, and on a rejection lambda rises and every group's
/// radius shrinks to half its last move. An inexact (PCG) solve is asked for
/// no more accuracy than the model last showed: its tolerance is half the
/// last gain's miss, `|1 - gain|`, within `[1e-3, 0.1]`.
pub fn levenberg_marquardt(
    problem: &mut dyn LeastSquares,
    x: &mut Vec<f64>,
    options: &LmOptions,
    on_iteration: &mut dyn FnMut(&LmIteration) -> bool,
) -> Result<LmReport, SolveError> {
    levenberg_marquardt_until(problem, x, options, on_iteration, &|| false)
}

/// [`levenberg_marquardt`] that also stops, within an iteration, as soon as
/// `stop()` holds: it is asked after the Jacobian, the linear solve and each
/// trial's residuals. `x` then stays at the last accepted point.
///
/// Why: an iteration of a large part takes a second; a user's Cancel should
/// not wait for it.
pub fn levenberg_marquardt_until(
    problem: &mut dyn LeastSquares,
    x: &mut Vec<f64>,
    options: &LmOptions,
    on_iteration: &mut dyn FnMut(&LmIteration) -> bool,
    stop: &dyn Fn() -> bool,
) -> Result<LmReport, SolveError> {
    let mut report = LmReport::default();
    let t = Instant::now();
    let pattern = problem.pattern();
    let damping_rows = problem.damping_rows().min(pattern.num_rows());
    let n = pattern.num_cols;
    let groups = problem.groups();
    let mut radius = vec![options.radius; groups.len()];
    let mut ungrouped = vec![true; n];
    for g in &groups {
        ungrouped[g.clone()].iter_mut().for_each(|u| *u = false);
    }
    let mut normal = DampedSolver::new(pattern, &options.linear_solver)?;
    report.time_solve += t.elapsed().as_secs_f64();

    let mut r = Vec::new();
    let t = Instant::now();
    problem.residuals(x, &mut r);
    report.time_residuals += t.elapsed().as_secs_f64();
    let mut e = energy(&r);
    report.initial_energy = e;
    report.final_energy = e;
    let mut lambda = options.lambda;
    let mut nu = 2.0;
    if problem.converged(&r) {
        report.converged = true;
        report.lambda = lambda;
        report.residuals = r;
        return Ok(report);
    }
    let mut jac = Vec::new();
    let mut scale = 0.0;
    let mut fresh = true;
    let mut jacobian_at_x = false;
    let mut trial = vec![0.0; x.len()];
    let mut dx = Vec::new();
    let mut r_trial = Vec::new();
    let mut accepted_energies = vec![e];
    let mut rejections = 0;
    let mut tolerance = 0.1;
    let mut negligible = false;
    for it in 1..=options.max_iterations {
        if fresh {
            let t = Instant::now();
            problem.jacobian(x, &mut jac);
            report.time_jacobian += t.elapsed().as_secs_f64();
            let t = Instant::now();
            normal.assemble(&jac)?;
            scale = damping_scale(normal.pattern(), &jac, damping_rows);
            report.time_solve += t.elapsed().as_secs_f64();
            fresh = false;
            jacobian_at_x = true;
            if stop() {
                break;
            }
        }
        let t = Instant::now();
        let damping = vec![lambda * scale; n];
        match normal.solve(&jac, &r, &damping, tolerance, &mut dx) {
            Ok(cg) => report.linear_iterations += cg.map_or(0, |c| c.iterations),
            Err(SolveError::NotPositiveDefinite) => {
                lambda *= nu;
                nu *= 2.0;
                report.time_solve += t.elapsed().as_secs_f64();
                continue;
            }
            Err(err) => return Err(err),
        }
        report.solves += 1;
        report.time_solve += t.elapsed().as_secs_f64();
        if stop() {
            break;
        }
        let full = dx.iter().map(|d| d * d).sum::<f64>().sqrt();
        let solved_dx = dx.clone();
        // Each group's part of the step within its radius, that group alone;
        // a trial the problem cannot take (a fold) shrinks the radii of the
        // groups it names and is tried again along the same solution.
        let mut shortened = vec![false; groups.len()];
        let mut e_trial;
        let mut predicted;
        let mut retries = 0;
        loop {
            dx.copy_from_slice(&solved_dx);
            let mut least = 1.0f64;
            for ((g, rad), short) in groups.iter().zip(&radius).zip(&mut shortened) {
                let len = dx[g.clone()].iter().map(|d| d * d).sum::<f64>().sqrt();
                *short = len > *rad;
                if *short {
                    let s = rad / len;
                    least = least.min(s);
                    dx[g.clone()].iter_mut().for_each(|d| *d *= s);
                }
            }
            // Unknowns in no group (a quadric's parameters) follow the most
            // shortened group: at full length they would overrun what the
            // shortened vertices can follow.
            for (d, &free) in dx.iter_mut().zip(&ungrouped) {
                if free {
                    *d *= least;
                }
            }
            predicted = e - model_energy(normal.pattern(), &jac, &r, &dx);
            if predicted <= 0.0 && least < 1.0 {
                // Shortened group by group the step may leave the model's
                // descent; shortened as a whole it cannot (the damped step
                // minimises the model plus a penalty, so the model falls all
                // along the way to it).
                for (d, s) in dx.iter_mut().zip(&solved_dx) {
                    *d = least * s;
                }
                predicted = e - model_energy(normal.pattern(), &jac, &r, &dx);
            }
            for ((t, xi), d) in trial.iter_mut().zip(x.iter()).zip(&dx) {
                *t = xi + d;
            }
            let t = Instant::now();
            problem.residuals(&trial, &mut r_trial);
            report.time_residuals += t.elapsed().as_secs_f64();
            e_trial = energy(&r_trial);
            if stop() {
                break;
            }
            let offenders = if e_trial.is_finite() {
                Vec::new()
            } else {
                problem.offenders()
            };
            if offenders.is_empty() || retries == MAX_LOCAL_RETRIES {
                break;
            }
            retries += 1;
            for g in offenders {
                if let (Some(range), Some(rad)) = (groups.get(g), radius.get_mut(g)) {
                    let len = dx[range.clone()].iter().map(|d| d * d).sum::<f64>().sqrt();
                    *rad = 0.25 * len.min(*rad);
                }
            }
        }
        if stop() {
            break;
        }
        let taken = dx.iter().map(|d| d * d).sum::<f64>().sqrt();
        let gain = if predicted > 0.0 && e_trial.is_finite() {
            (e - e_trial) / predicted
        } else {
            f64::NEG_INFINITY
        };
        report.gains.push(gain);
        let accepted = gain > options.min_gain;
        if accepted {
            lambda *= (1.0 - (2.0 * gain - 1.0).powi(3)).max(1.0 / 3.0);
            nu = 2.0;
            if gain > 0.75 {
                for (rad, _) in radius.iter_mut().zip(&shortened).filter(|(_, s)| **s) {
                    *rad = (2.0 * *rad).min(options.max_radius);
                }
            }
            report.accepted += 1;
            report
                .step_ratios
                .push(if full > 0.0 { taken / full } else { 1.0 });
            rejections = 0;
            accepted_energies.push(e_trial);
            std::mem::swap(x, &mut trial);
            std::mem::swap(&mut r, &mut r_trial);
            let decrease = e - e_trial;
            e = e_trial;
            fresh = gain < options.keep_jacobian_gain;
            jacobian_at_x = false;
            negligible = decrease < options.min_relative_gain * report.initial_energy;
        } else {
            lambda *= nu;
            nu *= 2.0;
            for (g, rad) in groups.iter().zip(&mut radius) {
                let len = dx[g.clone()].iter().map(|d| d * d).sum::<f64>().sqrt();
                if len > 0.0 {
                    *rad = rad.min(0.5 * len);
                }
            }
            rejections += 1;
            // A rejected chord step says the kept Jacobian no longer
            // describes `x`: the next trial gets a fresh one.
            fresh = !jacobian_at_x;
        }
        if gain.is_finite() {
            tolerance = (0.5 * (1.0 - gain).abs()).clamp(1e-3, 0.1);
        }
        report.iterations = it;
        report.energies.push(e);
        let go_on = on_iteration(&LmIteration {
            iteration: it,
            energy: e,
            lambda,
            accepted,
        });
        if accepted && problem.converged(&r) {
            report.converged = true;
            break;
        }
        if !go_on || rejections >= options.max_rejections || (accepted && negligible) {
            break;
        }
        if let [.., before, _, now] = accepted_energies.as_slice()
            && accepted
            && *now > (1.0 - options.min_decrease) * before
        {
            break;
        }
    }
    report.final_energy = e;
    report.lambda = lambda;
    report.residuals = r;
    Ok(report)
}

/// The damping scale `d`: mean squared column norm of the first `rows` rows of
/// the Jacobian (`jac`, pattern order) over the columns those rows use.
pub fn damping_scale(p: &JacobianPattern, jac: &[f64], rows: usize) -> f64 {
    let mut colsq = vec![0.0; p.num_cols];
    // Rows past the pattern or the values are ignored rather than trusted.
    for row in 0..rows.min(p.num_rows()) {
        for k in p.row_ptr[row]..p.row_ptr[row + 1] {
            if let Some(j) = jac.get(k) {
                colsq[p.cols[k] as usize] += j * j;
            }
        }
    }
    let used: Vec<f64> = colsq.into_iter().filter(|&c| c > 0.0).collect();
    if used.is_empty() {
        1.0
    } else {
        used.iter().sum::<f64>() / used.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Extended Rosenbrock: r = (10 (x2 - x1^2), 1 - x1) per pair; minimum at 1.
    struct Rosenbrock(usize);

    impl LeastSquares for Rosenbrock {
        fn pattern(&self) -> JacobianPattern {
            let mut p = JacobianPattern::new(2 * self.0);
            for i in 0..self.0 as u32 {
                p.push_row([2 * i, 2 * i + 1]);
                p.push_row([2 * i]);
            }
            p
        }
        fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
            out.clear();
            for i in 0..self.0 {
                out.push(10.0 * (x[2 * i + 1] - x[2 * i] * x[2 * i]));
                out.push(1.0 - x[2 * i]);
            }
        }
        fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
            out.clear();
            for i in 0..self.0 {
                out.extend([-20.0 * x[2 * i], 10.0, -1.0]);
            }
        }
        fn damping_rows(&self) -> usize {
            2 * self.0
        }
        fn converged(&self, r: &[f64]) -> bool {
            energy(r) < 1e-20
        }
    }

    /// The classic start (-1.2, 1) for each of 5 pairs.
    fn rosenbrock_start() -> Vec<f64> {
        (0..10)
            .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
            .collect()
    }

    #[test]
    fn fixed_unknowns_do_not_move_at_all() {
        let mut x = rosenbrock_start();
        let start = x.clone();
        let options = LmOptions {
            max_iterations: 200,
            min_decrease: 0.0,
            ..Default::default()
        };
        let mut problem = Rosenbrock(5);
        let fixed = [false, false, true, true, false, true];
        let mut pinned = FixedUnknowns::new(&mut problem, &fixed);
        levenberg_marquardt(&mut pinned, &mut x, &options, &mut |_| true).unwrap();
        for (i, (a, b)) in x.iter().zip(&start).enumerate() {
            if fixed.get(i).copied().unwrap_or(false) {
                assert_eq!(a.to_bits(), b.to_bits(), "unknown {i} moved");
            }
        }
        // The free pairs still reach the minimum; pair 1 is pinned, pair 2 half pinned.
        assert!(
            (x[0] - 1.0).abs() < 1e-9 && (x[1] - 1.0).abs() < 1e-9,
            "{x:?}"
        );
        assert!(x[6..].iter().all(|v| (v - 1.0).abs() < 1e-9), "{x:?}");
    }

    /// Rosenbrock whose pairs are groups with a trust radius each.
    struct GroupedRosenbrock(Rosenbrock);

    impl LeastSquares for GroupedRosenbrock {
        fn pattern(&self) -> JacobianPattern {
            self.0.pattern()
        }
        fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
            self.0.residuals(x, out);
        }
        fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
            self.0.jacobian(x, out);
        }
        fn damping_rows(&self) -> usize {
            self.0.damping_rows()
        }
        fn converged(&self, r: &[f64]) -> bool {
            self.0.converged(r)
        }
        fn groups(&self) -> Vec<std::ops::Range<usize>> {
            (0..self.0.0).map(|i| 2 * i..2 * i + 2).collect()
        }
    }

    #[test]
    fn trust_radii_shorten_long_steps_and_every_accepted_step_lowers_the_energy() {
        let mut x = rosenbrock_start();
        let options = LmOptions {
            max_iterations: 200,
            min_decrease: 0.0,
            lambda: 1e-6,
            radius: 0.05,
            max_radius: 0.2,
            ..Default::default()
        };
        let report = levenberg_marquardt(
            &mut GroupedRosenbrock(Rosenbrock(5)),
            &mut x,
            &options,
            &mut |_| true,
        )
        .unwrap();
        assert!(report.converged, "{report:?}");
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-9), "{x:?}");
        // Nearly undamped from (-1.2, 1), the first steps are far longer
        // than the radius and were shortened to it.
        assert!(report.step_ratios[0] < 0.5, "{:?}", report.step_ratios);
        assert!(report.step_ratios.iter().all(|r| *r <= 1.0 + 1e-12));
        // Only decreases are taken (gain above min_gain > 0).
        assert_eq!(report.accepted, report.step_ratios.len());
        assert!(report.energies.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(report.gains.len(), report.iterations);
    }

    #[test]
    fn solves_rosenbrock_with_either_linear_solver() {
        use crate::least_squares::{PcgOptions, Preconditioner};
        let pcg = |preconditioner| {
            LinearSolver::Pcg(PcgOptions {
                preconditioner,
                ..PcgOptions::default()
            })
        };
        let mut iterations = Vec::new();
        for solver in [
            LinearSolver::Cholesky,
            pcg(Preconditioner::Jacobi),
            pcg(Preconditioner::BlockJacobi),
            LinearSolver::Pcg(PcgOptions {
                warm_start: true,
                ..PcgOptions::default()
            }),
        ] {
            let mut x = rosenbrock_start();
            let options = LmOptions {
                max_iterations: 200,
                min_decrease: 0.0,
                linear_solver: solver,
                ..Default::default()
            };
            let report =
                levenberg_marquardt(&mut Rosenbrock(5), &mut x, &options, &mut |_| true).unwrap();
            assert!(report.converged, "{solver:?}: {report:?}");
            assert!(
                x.iter().all(|v| (v - 1.0).abs() < 1e-9),
                "{solver:?}: {x:?}"
            );
            assert!(report.energies.windows(2).all(|w| w[1] <= w[0]));
            assert_eq!(
                report.linear_iterations == 0,
                solver == LinearSolver::Cholesky
            );
            iterations.push(report.iterations);
        }
        // Inexact steps may cost LM iterations, but not many on a small problem.
        assert!(
            iterations.iter().all(|&i| i <= 2 * iterations[0] + 5),
            "{iterations:?}"
        );
    }
}
