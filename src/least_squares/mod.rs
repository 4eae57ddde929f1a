//! Sparse nonlinear least squares: Levenberg–Marquardt over a Jacobian with
//! a fixed sparsity pattern (`lm.rs`, paper A.2), its damped normal
//! equations solved by sparse Cholesky (faer; `sparse_solve.rs`) or by
//! preconditioned conjugate gradients (`pcg.rs`), the choice between them
//! (`linear_solver.rs`). Knows nothing of meshes: the offset engine states
//! its problems through [`LeastSquares`].

mod linear_solver;
mod lm;
mod pcg;
mod sparse_solve;

pub use linear_solver::LinearSolver;
pub use lm::{
    FixedUnknowns, LeastSquares, LmIteration, LmOptions, LmReport, damping_scale,
    levenberg_marquardt, levenberg_marquardt_until,
};
pub use pcg::{Pcg, PcgOptions, PcgReport, Preconditioner};
pub(crate) use sparse_solve::split_runs;
pub use sparse_solve::{JacobianPattern, NormalEquations, SolveError};
