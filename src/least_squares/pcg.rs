//! Preconditioned conjugate gradients on the damped normal equations
//! `(J^T J + diag(d)) dx = -J^T r`, matrix-free over the row-compressed Jacobian:
//! each iteration is one product with `J` and one with `J^T`, never `J^T J`.
//!
//! Truncated (inexact) CG is the usual inner solver of Levenberg–Marquardt at
//! scale: started from zero, every CG iterate lowers the damped quadratic model
//! `m(dx) = |r + J dx|^2 + dx^T D dx` monotonically, so a step cut short by the
//! tolerance or the iteration cap is still a descent step, and the LM acceptance
//! test (actual energies) is unaffected. [`PcgReport::model_decrease`] is the
//! model's decrease for the step actually returned, valid for inexact steps
//! (the exact-solve shortcut `dx^T (D dx - J^T r)` is not).

use super::sparse_solve::{JacobianPattern, SolveError, Transpose};
use rayon::prelude::*;
use serde::Serialize;

/// Unknowns per preconditioner block: the three coordinates of a vertex.
const BLOCK: usize = 3;
/// Rows (or columns) per rayon task in the mat-vecs: about 24 nonzeros a row
/// make smaller tasks cost more in scheduling than they compute.
const ROWS_PER_TASK: usize = 512;
/// Preconditioner blocks per rayon task in the vector updates.
const BLOCKS_PER_TASK: usize = 1024;

/// The preconditioner `M ~ J^T J + diag(d)` applied as `M^-1` each iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Preconditioner {
    /// The diagonal of the damped matrix.
    Jacobi,
    /// The 3x3 diagonal blocks of consecutive unknown triples (one vertex's
    /// coordinates; a trailing partial block when the count is not a multiple of 3).
    /// Couples a vertex's coordinates, which a field row along the normal mixes.
    BlockJacobi,
}

/// Options of the CG solve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PcgOptions {
    /// Stop when `|b - A dx| <= tolerance * |b|` (Euclidean norms, `b = -J^T r`).
    /// Default 1e-2: LM only needs a descent step of about the right length.
    pub tolerance: f64,
    /// Iteration cap; the iterate reached is returned (a truncated step). Default 200.
    pub max_iterations: usize,
    /// Default [`Preconditioner::BlockJacobi`].
    pub preconditioner: Preconditioner,
    /// Start from the previous solve's solution when that lowers the model (after a
    /// rejected LM step the system differs only in its damping). Default false:
    /// inside LM it defeats the damping, since CG, started from the rejected long
    /// step, stops at once near it, so LM is rejected again (fandisk without
    /// preparation, step 1: 4 rejections and no progress, where cold starts make
    /// 10 accepted iterations).
    pub warm_start: bool,
}

impl Default for PcgOptions {
    fn default() -> Self {
        Self {
            tolerance: 1e-2,
            max_iterations: 200,
            preconditioner: Preconditioner::BlockJacobi,
            warm_start: false,
        }
    }
}

/// What one CG solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PcgReport {
    /// CG iterations (mat-vec pairs) run.
    pub iterations: usize,
    /// `|b - A dx| / |b|` at the returned `dx` (from the CG recursion).
    pub relative_residual: f64,
    /// Whether the tolerance was reached within the cap.
    pub converged: bool,
    /// Whether the solve started from the previous solution.
    pub warm_started: bool,
    /// `m(0) - m(dx)` of the damped model `m(dx) = |r + J dx|^2 + dx^T D dx`
    /// (`= dx . (b + r_cg)`), positive for every CG iterate from zero.
    pub model_decrease: f64,
}

/// One row's entries in one block: positions in the pattern's `cols` of the
/// block's (up to) three columns, `NONE` where the row misses one.
type BlockRow = [u32; BLOCK];
const NONE: u32 = u32::MAX;

/// Reusable CG state for one Jacobian pattern (one offset step): the transpose
/// index, the preconditioner's block structure and every work vector, so a
/// solve allocates nothing.
pub struct Pcg {
    pattern: JacobianPattern,
    transpose: Transpose,
    /// Per block, the rows touching it (`block_rows[block_ptr[b]..block_ptr[b + 1]]`).
    block_ptr: Vec<usize>,
    block_rows: Vec<BlockRow>,
    /// Undamped diagonal blocks of `J^T J`, row-major 3x3 (zero-padded).
    blocks: Vec<[f64; 9]>,
    /// Inverse of the damped preconditioner blocks (diagonal only for Jacobi).
    inverse: Vec<[f64; 9]>,
    /// Last solution (warm start).
    previous: Vec<f64>,
    has_previous: bool,
    b: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    /// One entry per row: `J p`.
    t: Vec<f64>,
    /// The values of `J` in column order (streamed by the `J^T` products).
    jt: Vec<f64>,
}

impl Pcg {
    /// Prepares CG for Jacobians with `pattern` (`num_rows x num_cols`).
    pub fn new(pattern: JacobianPattern) -> Result<Self, SolveError> {
        let n = pattern.num_cols;
        let transpose = Transpose::new(&pattern);
        let num_blocks = n.div_ceil(BLOCK);
        // Merge the (row-sorted) entry lists of a block's columns by row.
        let per_block: Vec<Vec<BlockRow>> = (0..num_blocks)
            .into_par_iter()
            .map(|blk| {
                let mut rows: Vec<(u32, usize, u32)> = Vec::new();
                for slot in 0..BLOCK {
                    let c = BLOCK * blk + slot;
                    if c < n {
                        rows.extend(transpose.column(c).iter().map(|&(row, k)| (row, slot, k)));
                    }
                }
                rows.sort_unstable_by_key(|&(row, slot, _)| (row, slot));
                let mut out: Vec<BlockRow> = Vec::new();
                let mut last = None;
                for (row, slot, k) in rows {
                    if last != Some(row) {
                        out.push([NONE; BLOCK]);
                        last = Some(row);
                    }
                    if let Some(entry) = out.last_mut() {
                        entry[slot] = k;
                    }
                }
                out
            })
            .collect();
        let mut block_ptr = Vec::with_capacity(num_blocks + 1);
        block_ptr.push(0);
        let mut block_rows = Vec::new();
        for rows in &per_block {
            block_rows.extend_from_slice(rows);
            block_ptr.push(block_rows.len());
        }
        let rows = pattern.num_rows();
        Ok(Self {
            transpose,
            block_ptr,
            block_rows,
            blocks: vec![[0.0; 9]; num_blocks],
            inverse: vec![[0.0; 9]; num_blocks],
            previous: vec![0.0; n],
            has_previous: false,
            b: vec![0.0; n],
            x: vec![0.0; n],
            r: vec![0.0; n],
            z: vec![0.0; n],
            p: vec![0.0; n],
            q: vec![0.0; n],
            t: vec![0.0; rows],
            jt: vec![0.0; pattern.nnz()],
            pattern,
        })
    }

    /// The pattern the solver was built for.
    pub fn pattern(&self) -> &JacobianPattern {
        &self.pattern
    }

    /// Takes new Jacobian values (`pattern.nnz()`, pattern order): computes the
    /// undamped 3x3 diagonal blocks of `J^T J` and forgets the warm start (the
    /// system changed).
    pub fn assemble(&mut self, jac: &[f64]) -> Result<(), SolveError> {
        check_len("Jacobian values", self.pattern.nnz(), jac.len())?;
        let (ptr, rows) = (&self.block_ptr, &self.block_rows);
        self.blocks
            .par_iter_mut()
            .with_min_len(BLOCKS_PER_TASK)
            .enumerate()
            .for_each(|(blk, m)| {
                *m = [0.0; 9];
                for entry in &rows[ptr[blk]..ptr[blk + 1]] {
                    let u = entry.map(|k| if k == NONE { 0.0 } else { jac[k as usize] });
                    for a in 0..BLOCK {
                        for c in 0..BLOCK {
                            m[BLOCK * a + c] += u[a] * u[c];
                        }
                    }
                }
            });
        self.transpose.gather(jac, &mut self.jt);
        self.has_previous = false;
        Ok(())
    }

    /// Solves `(J^T J + diag(damping)) dx = -J^T r` approximately with the last
    /// assembled Jacobian `jac` (`pattern.nnz()`; the values given to
    /// [`Pcg::assemble`], which the `J^T` products read), `residuals` (`num_rows`) and
    /// `damping` (`num_cols`, > 0). Returns `dx` (`num_cols`) and what CG did.
    pub fn solve(
        &mut self,
        jac: &[f64],
        residuals: &[f64],
        damping: &[f64],
        options: &PcgOptions,
    ) -> Result<(&[f64], PcgReport), SolveError> {
        let n = self.pattern.num_cols;
        check_len("Jacobian values", self.pattern.nnz(), jac.len())?;
        check_len("residuals", self.pattern.num_rows(), residuals.len())?;
        check_len("damping entries", n, damping.len())?;
        if damping.iter().any(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(SolveError::NotPositiveDefinite);
        }
        self.factor_preconditioner(damping, options.preconditioner)?;
        // b = -J^T r.
        self.transpose
            .mul_gathered(&self.jt, residuals, &mut self.b, None);
        for v in &mut self.b {
            *v = -*v;
        }
        let b_norm = dot(&self.b, &self.b).sqrt();
        let mut report = PcgReport::default();
        if b_norm == 0.0 || !b_norm.is_finite() {
            if !b_norm.is_finite() {
                return Err(SolveError::NotPositiveDefinite);
            }
            self.x.fill(0.0);
            report.converged = true;
            return Ok((&self.x, report));
        }
        // r = b - A x0; keep a warm start only if it beats dx = 0 on the model.
        self.r.copy_from_slice(&self.b);
        self.x.fill(0.0);
        if options.warm_start && self.has_previous {
            self.x.copy_from_slice(&self.previous);
            self.apply_matrix(jac, damping, Vector::X);
            let mut gain = 0.0;
            for i in 0..n {
                self.r[i] = self.b[i] - self.q[i];
                gain += self.x[i] * (self.b[i] + self.r[i]);
            }
            if gain > 0.0 {
                report.warm_started = true;
            } else {
                self.x.fill(0.0);
                self.r.copy_from_slice(&self.b);
            }
        }
        let target = options.tolerance.max(0.0) * b_norm;
        let mut r_norm = dot(&self.r, &self.r).sqrt();
        let mut rz = self.precondition();
        self.p.copy_from_slice(&self.z);
        while r_norm > target && report.iterations < options.max_iterations {
            let pq = self.apply_matrix(jac, damping, Vector::P);
            if !(pq > 0.0 && pq.is_finite()) {
                // Only rounding can do this to an SPD matrix: keep what CG reached.
                if report.iterations == 0 && !report.warm_started {
                    return Err(SolveError::NotPositiveDefinite);
                }
                break;
            }
            let alpha = rz / pq;
            let (x, r, p, q) = (&mut self.x, &mut self.r, &self.p, &self.q);
            let rr = x
                .par_chunks_mut(BLOCKS_PER_TASK)
                .zip(r.par_chunks_mut(BLOCKS_PER_TASK))
                .zip(
                    p.par_chunks(BLOCKS_PER_TASK)
                        .zip(q.par_chunks(BLOCKS_PER_TASK)),
                )
                .map(|((x, r), (p, q))| {
                    let mut s = 0.0;
                    for i in 0..x.len() {
                        x[i] += alpha * p[i];
                        r[i] -= alpha * q[i];
                        s += r[i] * r[i];
                    }
                    s
                })
                .collect::<Vec<f64>>();
            r_norm = sum_in_order(&rr).sqrt();
            report.iterations += 1;
            if r_norm <= target {
                break;
            }
            let rz_new = self.precondition();
            let beta = rz_new / rz;
            rz = rz_new;
            self.p
                .par_chunks_mut(BLOCKS_PER_TASK)
                .zip(self.z.par_chunks(BLOCKS_PER_TASK))
                .for_each(|(p, z)| {
                    for (p, z) in p.iter_mut().zip(z) {
                        *p = z + beta * *p;
                    }
                });
        }
        if self.x.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NotPositiveDefinite);
        }
        report.relative_residual = r_norm / b_norm;
        report.converged = r_norm <= target;
        report.model_decrease = (0..n).map(|i| self.x[i] * (self.b[i] + self.r[i])).sum();
        self.previous.copy_from_slice(&self.x);
        self.has_previous = true;
        Ok((&self.x, report))
    }

    /// Inverts the damped preconditioner blocks into `self.inverse`.
    fn factor_preconditioner(
        &mut self,
        damping: &[f64],
        kind: Preconditioner,
    ) -> Result<(), SolveError> {
        let n = damping.len();
        let blocks = &self.blocks;
        let ok = self
            .inverse
            .par_iter_mut()
            .with_min_len(BLOCKS_PER_TASK)
            .enumerate()
            .all(|(blk, inv)| {
                let mut m = blocks[blk];
                for a in 0..BLOCK {
                    let c = BLOCK * blk + a;
                    // Padding of a partial block: identity, never applied.
                    m[4 * a] += if c < n { damping[c] } else { 1.0 };
                }
                match kind {
                    Preconditioner::Jacobi => {
                        *inv = [0.0; 9];
                        (0..BLOCK).all(|a| {
                            inv[4 * a] = 1.0 / m[4 * a];
                            m[4 * a] > 0.0 && inv[4 * a].is_finite()
                        })
                    }
                    Preconditioner::BlockJacobi => match invert_spd3(&m) {
                        Some(i) => {
                            *inv = i;
                            true
                        }
                        None => false,
                    },
                }
            });
        if ok {
            Ok(())
        } else {
            Err(SolveError::NotPositiveDefinite)
        }
    }

    /// `z = M^-1 r`; returns `r . z`.
    fn precondition(&mut self) -> f64 {
        let inv = &self.inverse;
        let partials = self
            .z
            .par_chunks_mut(BLOCK * BLOCKS_PER_TASK)
            .zip(self.r.par_chunks(BLOCK * BLOCKS_PER_TASK))
            .enumerate()
            .map(|(task, (z, r))| {
                let mut s = 0.0;
                for (j, (z, r)) in z.chunks_mut(BLOCK).zip(r.chunks(BLOCK)).enumerate() {
                    let m = &inv[task * BLOCKS_PER_TASK + j];
                    for a in 0..z.len() {
                        let mut v = 0.0;
                        for (c, rc) in r.iter().enumerate() {
                            v += m[BLOCK * a + c] * rc;
                        }
                        z[a] = v;
                        s += v * r[a];
                    }
                }
                s
            })
            .collect::<Vec<f64>>();
        sum_in_order(&partials)
    }

    /// `q = (J^T J + diag(d)) v` for `v` = `x` or `p`; returns `v . q`.
    fn apply_matrix(&mut self, jac: &[f64], damping: &[f64], which: Vector) -> f64 {
        let v = match which {
            Vector::X => &self.x,
            Vector::P => &self.p,
        };
        let pat = &self.pattern;
        self.t
            .par_iter_mut()
            .with_min_len(ROWS_PER_TASK)
            .enumerate()
            .for_each(|(row, t)| {
                let span = pat.row_ptr[row]..pat.row_ptr[row + 1];
                *t = pat.cols[span.clone()]
                    .iter()
                    .zip(&jac[span])
                    .map(|(&c, j)| j * v[c as usize])
                    .sum();
            });
        self.transpose
            .mul_gathered(&self.jt, &self.t, &mut self.q, Some((damping, v)));
        dot(v, &self.q)
    }
}

/// Which work vector a mat-vec reads.
#[derive(Clone, Copy)]
enum Vector {
    X,
    P,
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), SolveError> {
    if expected == got {
        Ok(())
    } else {
        Err(SolveError::Size {
            what,
            expected,
            got,
        })
    }
}

/// `a . b`, from partial sums over fixed chunks (see [`sum_in_order`]).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let partials: Vec<f64> = a
        .par_chunks(BLOCKS_PER_TASK)
        .zip(b.par_chunks(BLOCKS_PER_TASK))
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>())
        .collect();
    sum_in_order(&partials)
}

/// The chunks' partial sums, added in order: a parallel `sum` adds them in
/// an order that depends on the thread count, and that rounding, carried
/// through the solves and the untangle guard's decisions, made the same run
/// end differently (nut-open at -2%: dihedral mean 1.96 on one thread, 3.61
/// on two; sh2 at -2%, through the residual norm and the preconditioned
/// `r . z` that were still summed that way: 7.37 on one thread, 5.85 on two).
fn sum_in_order(partials: &[f64]) -> f64 {
    partials.iter().sum()
}

/// Inverse of a symmetric positive definite 3x3 (row-major) by Cholesky;
/// `None` when a pivot is not positive.
fn invert_spd3(m: &[f64; 9]) -> Option<[f64; 9]> {
    let l00 = m[0].sqrt();
    let l10 = m[3] / l00;
    let l20 = m[6] / l00;
    let d1 = m[4] - l10 * l10;
    let l11 = d1.sqrt();
    let l21 = (m[7] - l20 * l10) / l11;
    let d2 = m[8] - l20 * l20 - l21 * l21;
    let l22 = d2.sqrt();
    if !(m[0] > 0.0 && d1 > 0.0 && d2 > 0.0) {
        return None;
    }
    // L^-1 (lower triangular), then M^-1 = L^-T L^-1.
    let i00 = 1.0 / l00;
    let i11 = 1.0 / l11;
    let i22 = 1.0 / l22;
    let i10 = -l10 * i00 * i11;
    let i21 = -l21 * i11 * i22;
    let i20 = -(l20 * i00 + l21 * i10) * i22;
    let li = [[i00, 0.0, 0.0], [i10, i11, 0.0], [i20, i21, i22]];
    let mut out = [0.0; 9];
    for a in 0..3 {
        for c in 0..3 {
            out[3 * a + c] = (0..3).map(|k| li[k][a] * li[k][c]).sum();
        }
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::least_squares::NormalEquations;

    /// A small deterministic pseudo-random generator (no dependency for tests).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
        fn below(&mut self, n: usize) -> usize {
            (((self.next() + 1.0) * 0.5 * n as f64) as usize).min(n - 1)
        }
    }

    /// A mesh-like random Jacobian: `vertices` triples of unknowns, rows over
    /// a few random vertices each, like the field rows.
    fn random_system(
        seed: u64,
        vertices: usize,
        rows: usize,
    ) -> (JacobianPattern, Vec<f64>, Vec<f64>) {
        let mut g = Lcg(seed);
        let mut p = JacobianPattern::new(3 * vertices);
        for _ in 0..rows {
            let mut vs: Vec<u32> = (0..4).map(|_| g.below(vertices) as u32).collect();
            vs.sort_unstable();
            vs.dedup();
            p.push_row(vs.iter().flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2]));
        }
        let jac = (0..p.nnz()).map(|_| g.next()).collect();
        let r = (0..rows).map(|_| g.next()).collect();
        (p, jac, r)
    }

    /// Max-norm of `(J^T J + D) dx + J^T r`.
    fn equation_error(p: &JacobianPattern, jac: &[f64], r: &[f64], d: &[f64], dx: &[f64]) -> f64 {
        let mut g: Vec<f64> = d.iter().zip(dx).map(|(d, x)| d * x).collect();
        for (row, &rr) in r.iter().enumerate().take(p.num_rows()) {
            let span = p.row_ptr[row]..p.row_ptr[row + 1];
            let jr: f64 = p.cols[span.clone()]
                .iter()
                .zip(&jac[span.clone()])
                .map(|(&c, j)| j * dx[c as usize])
                .sum::<f64>()
                + rr;
            for k in span {
                g[p.cols[k] as usize] += jac[k] * jr;
            }
        }
        g.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    #[test]
    fn matches_the_cholesky_solution_on_random_normal_equations() {
        for (seed, kind) in [
            (1, Preconditioner::Jacobi),
            (2, Preconditioner::BlockJacobi),
            (3, Preconditioner::BlockJacobi),
        ] {
            // Underdetermined like the offset step (fewer rows than unknowns).
            let (p, jac, r) = random_system(seed, 60, 150);
            let d = vec![1e-2; p.num_cols];
            let mut ne = NormalEquations::new(p.clone()).unwrap();
            ne.assemble(&jac).unwrap();
            let exact = ne.solve(&jac, &r, &d).unwrap();
            let mut pcg = Pcg::new(p.clone()).unwrap();
            pcg.assemble(&jac).unwrap();
            let options = PcgOptions {
                tolerance: 1e-12,
                max_iterations: 2000,
                preconditioner: kind,
                warm_start: false,
            };
            let (dx, report) = pcg.solve(&jac, &r, &d, &options).unwrap();
            assert!(report.converged, "{report:?}");
            let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = dx
                .iter()
                .zip(&exact)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                err <= 1e-8 * scale,
                "{kind:?}: |dx - llt| = {err}, |llt| = {scale}"
            );
            assert!(equation_error(&p, &jac, &r, &d, dx) < 1e-9);
            assert!(report.model_decrease > 0.0);
        }
    }

    #[test]
    fn block_jacobi_needs_fewer_iterations_on_coupled_coordinates() {
        // Rows that mix a vertex's coordinates strongly (like a normal direction).
        let (p, mut jac, r) = random_system(7, 200, 500);
        for (k, j) in jac.iter_mut().enumerate() {
            *j += if k % 3 == 0 { 5.0 } else { 0.0 };
        }
        let d = vec![1e-3; p.num_cols];
        let mut iters = Vec::new();
        for kind in [Preconditioner::Jacobi, Preconditioner::BlockJacobi] {
            let mut pcg = Pcg::new(p.clone()).unwrap();
            pcg.assemble(&jac).unwrap();
            let options = PcgOptions {
                tolerance: 1e-8,
                max_iterations: 5000,
                preconditioner: kind,
                warm_start: false,
            };
            let (dx, report) = pcg.solve(&jac, &r, &d, &options).unwrap();
            assert!(report.converged);
            assert!(equation_error(&p, &jac, &r, &d, dx) < 1e-6);
            iters.push(report.iterations);
        }
        assert!(
            iters[1] < iters[0],
            "Jacobi {} vs block {}",
            iters[0],
            iters[1]
        );
    }

    #[test]
    fn truncated_steps_still_lower_the_model_and_warm_starts_help() {
        let (p, jac, r) = random_system(11, 100, 250);
        let mut pcg = Pcg::new(p.clone()).unwrap();
        pcg.assemble(&jac).unwrap();
        let d = vec![1e-3; p.num_cols];
        // Few iterations: far from converged, yet a descent step.
        let short = PcgOptions {
            tolerance: 1e-12,
            max_iterations: 3,
            preconditioner: Preconditioner::BlockJacobi,
            warm_start: true,
        };
        let (dx, report) = pcg.solve(&jac, &r, &d, &short).unwrap();
        assert_eq!(report.iterations, 3);
        assert!(!report.converged);
        assert!(report.model_decrease > 0.0);
        // The model decrease reported matches |r|^2 - |r + J dx|^2 - dx^T D dx.
        let mut after: f64 = d.iter().zip(dx).map(|(d, x)| d * x * x).sum();
        for (row, &rr) in r.iter().enumerate().take(p.num_rows()) {
            let span = p.row_ptr[row]..p.row_ptr[row + 1];
            let jr: f64 = p.cols[span.clone()]
                .iter()
                .zip(&jac[span])
                .map(|(&c, j)| j * dx[c as usize])
                .sum();
            after += (rr + jr).powi(2);
        }
        let before: f64 = r.iter().map(|v| v * v).sum();
        assert!((before - after - report.model_decrease).abs() < 1e-9 * before);
        // More damping (a rejected LM step): the warm start is taken and saves work.
        let d2 = vec![3e-3; p.num_cols];
        let full = PcgOptions {
            max_iterations: 1000,
            tolerance: 1e-8,
            ..short
        };
        let (_, cold) = {
            let mut fresh = Pcg::new(p.clone()).unwrap();
            fresh.assemble(&jac).unwrap();
            let (x, rep) = fresh.solve(&jac, &r, &d2, &full).unwrap();
            (x.to_vec(), rep)
        };
        pcg.solve(&jac, &r, &d, &full).unwrap();
        let (_, warm) = pcg.solve(&jac, &r, &d2, &full).unwrap();
        assert!(warm.warm_started && warm.converged);
        assert!(warm.iterations <= cold.iterations, "{warm:?} vs {cold:?}");
        // A new Jacobian forgets the warm start.
        pcg.assemble(&jac).unwrap();
        let (_, again) = pcg.solve(&jac, &r, &d2, &full).unwrap();
        assert!(!again.warm_started);
    }

    #[test]
    fn the_solve_is_bit_for_bit_the_same_on_any_thread_count() {
        // Large enough for many chunks of every reduction; a truncated solve,
        // so that the iterations' roundings all reach the result.
        let (p, jac, r) = random_system(13, 20_000, 30_000);
        let d = vec![1e-3; p.num_cols];
        let options = PcgOptions {
            tolerance: 1e-10,
            max_iterations: 40,
            preconditioner: Preconditioner::BlockJacobi,
            warm_start: false,
        };
        let solve_on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut pcg = Pcg::new(p.clone()).unwrap();
                pcg.assemble(&jac).unwrap();
                let (dx, report) = pcg.solve(&jac, &r, &d, &options).unwrap();
                (dx.to_vec(), report.iterations)
            })
        };
        let one = solve_on(1);
        for threads in [2, 3, 8] {
            assert!(
                solve_on(threads) == one,
                "{threads} threads differ from one"
            );
        }
    }

    #[test]
    fn rejects_mis_sized_input_and_handles_a_zero_gradient() {
        let (p, jac, r) = random_system(5, 10, 20);
        let mut pcg = Pcg::new(p.clone()).unwrap();
        assert!(matches!(
            pcg.assemble(&jac[1..]),
            Err(SolveError::Size { .. })
        ));
        pcg.assemble(&jac).unwrap();
        let d = vec![1.0; p.num_cols];
        let o = PcgOptions::default();
        assert!(pcg.solve(&jac, &r[1..], &d, &o).is_err());
        assert!(pcg.solve(&jac, &r, &d[1..], &o).is_err());
        let zero = vec![0.0; r.len()];
        let (dx, rep) = pcg.solve(&jac, &zero, &d, &o).unwrap();
        assert!(dx.iter().all(|&v| v == 0.0) && rep.converged && rep.iterations == 0);
    }

    #[test]
    fn inverts_spd_blocks() {
        let m = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let inv = invert_spd3(&m).unwrap();
        for a in 0..3 {
            for c in 0..3 {
                let v: f64 = (0..3).map(|k| m[3 * a + k] * inv[3 * k + c]).sum();
                assert!((v - if a == c { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        assert!(invert_spd3(&[1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]).is_none());
    }
}
