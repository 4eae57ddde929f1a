//! Which solver Levenberg–Marquardt uses for its damped normal equations, and
//! one front for both: sparse Cholesky (exact) or matrix-free PCG (inexact).

use super::pcg::{Pcg, PcgOptions, PcgReport};
use super::sparse_solve::{JacobianPattern, NormalEquations, SolveError};
use serde::Serialize;

/// The linear solver of each LM iteration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum LinearSolver {
    /// faer's supernodal sparse Cholesky of `J^T J + D`: symbolic analysis once
    /// per step, one numeric factorization per LM iteration; exact.
    Cholesky,
    /// Preconditioned conjugate gradients over `J` (no `J^T J` formed); inexact.
    Pcg(PcgOptions),
}

impl Default for LinearSolver {
    /// Cholesky. Measured with `wnoffset bench solve`: block-Jacobi PCG
    /// at tolerance 1e-2 solves the joint's step system (62,706 unknowns) in
    /// 0.3 s against 2.6 s, but where LM makes progress (fandisk without
    /// preparation) its inexact steps cost more LM iterations (21 + 30 against
    /// 18 + 16 over two steps) and end at 13-49% higher energies; at tolerance
    /// 1e-3 it is slower than Cholesky at 62k unknowns. Exact steps stay the default.
    fn default() -> Self {
        LinearSolver::Cholesky
    }
}

/// The state of the chosen solver for one Jacobian pattern.
pub(crate) enum DampedSolver {
    Cholesky(Box<NormalEquations>),
    Pcg(Box<Pcg>, PcgOptions),
}

impl DampedSolver {
    /// Analyses `pattern` for `kind` (faer's symbolic factorization, or CG's
    /// transpose and block index).
    pub(crate) fn new(pattern: JacobianPattern, kind: &LinearSolver) -> Result<Self, SolveError> {
        Ok(match kind {
            LinearSolver::Cholesky => {
                DampedSolver::Cholesky(Box::new(NormalEquations::new(pattern)?))
            }
            LinearSolver::Pcg(o) => DampedSolver::Pcg(Box::new(Pcg::new(pattern)?), *o),
        })
    }

    /// The pattern the solver was built for.
    pub(crate) fn pattern(&self) -> &JacobianPattern {
        match self {
            DampedSolver::Cholesky(n) => n.pattern(),
            DampedSolver::Pcg(p, _) => p.pattern(),
        }
    }

    /// Takes new Jacobian values (pattern order).
    pub(crate) fn assemble(&mut self, jac: &[f64]) -> Result<(), SolveError> {
        match self {
            DampedSolver::Cholesky(n) => n.assemble(jac).map(|_| ()),
            DampedSolver::Pcg(p, _) => p.assemble(jac),
        }
    }

    /// `dx` of `(J^T J + diag(damping)) dx = -J^T r` (into `out`), and CG's report
    /// (`None` for Cholesky). `tolerance` is CG's relative residual for this
    /// solve (the caller's, no tighter than [`PcgOptions::tolerance`]).
    pub(crate) fn solve(
        &mut self,
        jac: &[f64],
        residuals: &[f64],
        damping: &[f64],
        tolerance: f64,
        out: &mut Vec<f64>,
    ) -> Result<Option<PcgReport>, SolveError> {
        match self {
            DampedSolver::Cholesky(n) => {
                *out = n.solve(jac, residuals, damping)?;
                Ok(None)
            }
            DampedSolver::Pcg(p, o) => {
                let options = PcgOptions {
                    tolerance: tolerance.max(o.tolerance),
                    ..*o
                };
                let (dx, report) = p.solve(jac, residuals, damping, &options)?;
                out.clear();
                out.extend_from_slice(dx);
                Ok(Some(report))
            }
        }
    }
}
