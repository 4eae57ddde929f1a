//! Levenberg–Marquardt over a sparse Jacobian with a fixed pattern (paper A.2).
//!
//! Damping is `lambda * d * I`, with `d` the mean squared column norm of the
//! field rows only (docs/DESIGN.md section 4): Marquardt's `diag(J^T J)` would let the stiff
//! sharp-feature rows damp every step to nothing.

use super::linear_solver::{DampedSolver, LinearSolver};
use super::sparse_solve::{JacobianPattern, SolveError};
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
    /// Turns a solved increment `dx` of the damped normal equations into the
    /// step in the unknowns, in place: the identity unless the Jacobian was
    /// given in other coordinates (see `offset::step_subspace`).
    fn map_step(&self, _dx: &mut [f64]) {}
}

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
    fn map_step(&self, dx: &mut [f64]) {
        self.inner.map_step(dx);
    }
}

/// Options of the solver, with the paper's update rule as defaults.
#[derive(Clone, Copy, Debug)]
pub struct LmOptions {
    /// Iteration cap. Default 30.
    pub max_iterations: usize,
    /// Initial damping factor. Default 1e-2.
    pub lambda: f64,
    /// A trial point is accepted while `E_new <= accept * E_old` (paper: 1.05).
    pub accept: f64,
    /// Stop when two accepted iterations together lower the energy by less than
    /// this fraction (the energy has reached its floor). Default 0.02.
    pub min_decrease: f64,
    /// Stop after this many rejected trial points in a row. Default 4.
    pub max_rejections: usize,
    /// Solver of the damped normal equations. Default [`LinearSolver::default`].
    pub linear_solver: LinearSolver,
    /// Largest change of any unknown in one trial step; a longer step is scaled
    /// down along its direction, and a scaled trial that is rejected is retried
    /// along the same direction at half its length (no new solve). Default
    /// infinity (no cap); the offsetter passes half a sigma.
    pub max_step: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            lambda: 1e-2,
            accept: 1.05,
            min_decrease: 0.02,
            max_rejections: 4,
            linear_solver: LinearSolver::default(),
            max_step: f64::INFINITY,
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
    /// Damped systems solved (a capped trial retried at half length needs none).
    pub solves: usize,
}

fn energy(r: &[f64]) -> f64 {
    let e: f64 = r.iter().map(|x| x * x).sum();
    if e.is_finite() { e } else { f64::INFINITY }
}

/// Minimises `problem` from `x` (updated in place). `on_iteration` may return
/// `false` to stop early (cancellation).
pub fn levenberg_marquardt(
    problem: &mut dyn LeastSquares,
    x: &mut Vec<f64>,
    options: &LmOptions,
    on_iteration: &mut dyn FnMut(&LmIteration) -> bool,
) -> Result<LmReport, SolveError> {
    let mut report = LmReport::default();
    let t = Instant::now();
    let pattern = problem.pattern();
    let damping_rows = problem.damping_rows().min(pattern.num_rows());
    let n = pattern.num_cols;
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
    if problem.converged(&r) {
        report.converged = true;
        report.lambda = lambda;
        report.residuals = r;
        return Ok(report);
    }
    let mut jac = Vec::new();
    let mut scale = 0.0;
    let mut fresh = true;
    let mut trial = vec![0.0; x.len()];
    let mut dx = Vec::new();
    let mut r_trial = Vec::new();
    let mut accepted_energies = vec![e];
    let mut rejections = 0;
    // Longest change of an unknown a trial may make; halved when a capped
    // trial is rejected, doubled back (up to `max_step`) when one is accepted.
    let mut radius = options.max_step;
    // Whether `dx` solves the damped system at the current `x` and `lambda`.
    let mut solved = false;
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
        }
        if !solved {
            let t = Instant::now();
            let damping = vec![lambda * scale; n];
            match normal.solve(&jac, &r, &damping, &mut dx) {
                Ok(cg) => report.linear_iterations += cg.map_or(0, |c| c.iterations),
                Err(SolveError::NotPositiveDefinite) => {
                    lambda *= 3.0;
                    report.time_solve += t.elapsed().as_secs_f64();
                    continue;
                }
                Err(err) => return Err(err),
            }
            problem.map_step(&mut dx);
            report.time_solve += t.elapsed().as_secs_f64();
            report.solves += 1;
            solved = true;
        }
        // A step capped in length (ours): the undamped Gauss-Newton step of an
        // offset moved vertices by up to 8 sigma where the linear model holds for
        // a fraction of that, and four rejections at x3 did not damp it enough.
        let longest = dx.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let shrink = if longest > radius {
            radius / longest
        } else {
            1.0
        };
        for ((t, xi), d) in trial.iter_mut().zip(x.iter()).zip(&dx) {
            *t = xi + shrink * d;
        }
        let t = Instant::now();
        problem.residuals(&trial, &mut r_trial);
        report.time_residuals += t.elapsed().as_secs_f64();
        let e_trial = energy(&r_trial);
        let accepted = e_trial.is_finite() && e_trial <= options.accept * e;
        if !accepted && shrink < 1.0 {
            // The cap bound and the trial failed: the linear model held for
            // less than the cap (on joint, capped steps that the model said
            // would lower the energy by 6-24% raised it 2,000-fold, folding
            // small faces over). More damping barely shortens a capped step,
            // so retry the same direction at half the length, which costs a
            // residual evaluation instead of a factorization.
            radius = 0.5 * shrink * longest;
        } else {
            if e_trial < e {
                lambda *= 0.5;
            } else {
                lambda *= 3.0;
            }
            solved = false;
        }
        if accepted {
            rejections = 0;
            accepted_energies.push(e_trial);
            radius = (2.0 * radius).min(options.max_step);
        } else {
            rejections += 1;
        }
        if accepted {
            std::mem::swap(x, &mut trial);
            std::mem::swap(&mut r, &mut r_trial);
            e = e_trial;
            fresh = true;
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
        if !go_on || rejections >= options.max_rejections {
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

    #[test]
    fn a_rejected_capped_trial_is_retried_shorter_without_a_new_solve() {
        let mut x = rosenbrock_start();
        let options = LmOptions {
            max_iterations: 200,
            min_decrease: 0.0,
            max_step: 1.0,
            ..Default::default()
        };
        let report =
            levenberg_marquardt(&mut Rosenbrock(5), &mut x, &options, &mut |_| true).unwrap();
        assert!(report.converged, "{report:?}");
        assert!(x.iter().all(|v| (v - 1.0).abs() < 1e-9), "{x:?}");
        // Some iterations reused the previous direction at half its length.
        assert!(report.solves < report.iterations, "{report:?}");
    }

    #[test]
    fn solves_rosenbrock_with_either_linear_solver() {
        use crate::offset::pcg::{PcgOptions, Preconditioner};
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
            assert!(
                report
                    .energies
                    .windows(2)
                    .all(|w| w[1] <= 1.05 * w[0] + 1e-300)
            );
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
