//! Damped normal equations `(J^T J + diag(d)) dx = -J^T r` over a Jacobian whose
//! sparsity pattern is fixed for a whole offset step, solved by faer's sparse
//! Cholesky with the symbolic analysis (AMD ordering, elimination tree) done once.

use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{MatMut, Side};
use rayon::prelude::*;

/// Row-compressed sparsity pattern of a Jacobian: row `i` has nonzeros in
/// columns `cols[row_ptr[i]..row_ptr[i + 1]]` (distinct within a row).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JacobianPattern {
    /// Number of unknowns (columns).
    pub num_cols: usize,
    /// Row starts into `cols`, `num_rows + 1` entries.
    pub row_ptr: Vec<usize>,
    /// Column of each nonzero.
    pub cols: Vec<u32>,
}

impl JacobianPattern {
    /// An empty pattern over `num_cols` unknowns.
    pub fn new(num_cols: usize) -> Self {
        Self {
            num_cols,
            row_ptr: vec![0],
            cols: Vec::new(),
        }
    }

    /// Appends a row with the given (distinct) columns.
    pub fn push_row(&mut self, cols: impl IntoIterator<Item = u32>) {
        self.cols.extend(cols);
        self.row_ptr.push(self.cols.len());
    }

    /// Number of rows.
    pub fn num_rows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of nonzeros.
    pub fn nnz(&self) -> usize {
        self.cols.len()
    }
}

/// Why a linear solve failed.
#[derive(Debug, thiserror::Error)]
pub enum SolveError {
    /// The damped system was not numerically positive definite.
    #[error("the damped normal equations are not positive definite (increase the damping)")]
    NotPositiveDefinite,
    /// faer could not analyse or factor the matrix (out of memory, bad pattern).
    #[error("sparse factorization failed: {0}")]
    Factorization(String),
    /// The right-hand side does not match the pattern.
    #[error("expected {expected} {what}, got {got}")]
    Size {
        /// What was mis-sized.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

/// Cuts `buf` into consecutive runs of the given lengths, so that parallel
/// workers can each own one run (a CSR row or a CSC column).
pub(crate) fn split_runs(
    mut buf: &mut [f64],
    lengths: impl Iterator<Item = usize>,
) -> Vec<&mut [f64]> {
    let mut runs = Vec::with_capacity(lengths.size_hint().0);
    for len in lengths {
        let (head, tail) = std::mem::take(&mut buf).split_at_mut(len);
        runs.push(head);
        buf = tail;
    }
    runs
}

/// Transpose of a [`JacobianPattern`]: for each column, the (row, position in
/// `cols`) of its entries, rows ascending. Lets column-wise work (`J^T y`,
/// columns of `J^T J`) run in parallel without write conflicts.
pub(crate) struct Transpose {
    col_ptr: Vec<usize>,
    entries: Vec<(u32, u32)>,
}

impl Transpose {
    /// Builds the transpose by a counting sort over the columns.
    pub(crate) fn new(pattern: &JacobianPattern) -> Self {
        let n = pattern.num_cols;
        let mut col_ptr = vec![0usize; n + 1];
        for &c in &pattern.cols {
            col_ptr[c as usize + 1] += 1;
        }
        for c in 0..n {
            col_ptr[c + 1] += col_ptr[c];
        }
        let mut fill = col_ptr.clone();
        let mut entries = vec![(0u32, 0u32); pattern.cols.len()];
        for row in 0..pattern.num_rows() {
            for k in pattern.row_ptr[row]..pattern.row_ptr[row + 1] {
                let c = pattern.cols[k] as usize;
                entries[fill[c]] = (row as u32, k as u32);
                fill[c] += 1;
            }
        }
        Self { col_ptr, entries }
    }

    /// The (row, position in `cols`) of column `c`'s entries.
    pub(crate) fn column(&self, c: usize) -> &[(u32, u32)] {
        &self.entries[self.col_ptr[c]..self.col_ptr[c + 1]]
    }

    /// `out = J^T y` (+ `diag * v` elementwise when given), `J` given by its
    /// values `jac` in pattern order, `y` one entry per row, `out` one per column.
    pub(crate) fn mul_transposed(
        &self,
        jac: &[f64],
        y: &[f64],
        out: &mut [f64],
        diag: Option<(&[f64], &[f64])>,
    ) {
        self.mul_with(|_, k| jac[k as usize], y, out, diag);
    }

    /// `out[i] = jac[k_i]` over the transposed entries: the values of `J` in
    /// column order, so repeated `J^T y` products stream them (see [`Self::mul_gathered`]).
    pub(crate) fn gather(&self, jac: &[f64], out: &mut [f64]) {
        out.par_iter_mut()
            .zip(&self.entries)
            .for_each(|(o, &(_, k))| *o = jac[k as usize]);
    }

    /// [`Self::mul_transposed`] with the values already in column order (`gather`).
    pub(crate) fn mul_gathered(
        &self,
        gathered: &[f64],
        y: &[f64],
        out: &mut [f64],
        diag: Option<(&[f64], &[f64])>,
    ) {
        self.mul_with(|i, _| gathered[i], y, out, diag);
    }

    /// `out[c] = sum value(i, k) y[row]` over column `c`'s entries `i = (row, k)`.
    fn mul_with(
        &self,
        value: impl Fn(usize, u32) -> f64 + Sync,
        y: &[f64],
        out: &mut [f64],
        diag: Option<(&[f64], &[f64])>,
    ) {
        // Columns per rayon task: a column has about 16 entries.
        const COLUMNS_PER_TASK: usize = 512;
        out.par_iter_mut()
            .with_min_len(COLUMNS_PER_TASK)
            .enumerate()
            .for_each(|(c, o)| {
                let span = self.col_ptr[c]..self.col_ptr[c + 1];
                let mut s: f64 = self.entries[span.clone()]
                    .iter()
                    .zip(span)
                    .map(|(&(row, k), i)| value(i, k) * y[row as usize])
                    .sum();
                if let Some((d, v)) = diag {
                    s += d[c] * v[c];
                }
                *o = s;
            });
    }
}

/// The normal equations of one step, ready for repeated numeric factorizations.
pub struct NormalEquations {
    pattern: JacobianPattern,
    transpose: Transpose,
    /// Lower-triangular pattern of `J^T J` (CSC, rows sorted within a column, diagonal first).
    symbolic: SymbolicSparseColMat<usize>,
    llt: SymbolicLlt<usize>,
    values: Vec<f64>,
}

impl NormalEquations {
    /// Analyses the pattern of `J^T J` for `pattern` (done once per offset step).
    pub fn new(pattern: JacobianPattern) -> Result<Self, SolveError> {
        let n = pattern.num_cols;
        let transpose = Transpose::new(&pattern);
        // Column c of the lower triangle holds every column c' >= c sharing a row with c.
        let columns: Vec<Vec<usize>> = (0..n)
            .into_par_iter()
            .map(|c| {
                let mut rows = vec![c];
                for &(row, _) in transpose.column(c) {
                    let r = row as usize;
                    for &c2 in &pattern.cols[pattern.row_ptr[r]..pattern.row_ptr[r + 1]] {
                        if c2 as usize > c {
                            rows.push(c2 as usize);
                        }
                    }
                }
                rows.sort_unstable();
                rows.dedup();
                rows
            })
            .collect();
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0usize);
        let mut row_idx = Vec::new();
        for rows in &columns {
            row_idx.extend_from_slice(rows);
            col_ptr.push(row_idx.len());
        }
        let values = vec![0.0; row_idx.len()];
        let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let llt = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower)
            .map_err(|e| SolveError::Factorization(format!("{e:?}")))?;
        Ok(Self {
            pattern,
            transpose,
            symbolic,
            llt,
            values,
        })
    }

    /// The pattern the equations were built for.
    pub fn pattern(&self) -> &JacobianPattern {
        &self.pattern
    }

    /// Number of stored nonzeros of the lower triangle of `J^T J`.
    pub fn nnz(&self) -> usize {
        self.values.len()
    }

    /// Fills `J^T J` from the Jacobian values (same layout as the pattern's `cols`)
    /// and returns the diagonal of `J^T J` (used to scale the damping).
    pub fn assemble(&mut self, jac: &[f64]) -> Result<Vec<f64>, SolveError> {
        if jac.len() != self.pattern.nnz() {
            return Err(SolveError::Size {
                what: "Jacobian values",
                expected: self.pattern.nnz(),
                got: jac.len(),
            });
        }
        let col_ptr = self.symbolic.col_ptr();
        let row_idx = self.symbolic.row_idx();
        let p = &self.pattern;
        let transpose = &self.transpose;
        // Each column writes only its own slots: no races.
        let slices = split_runs(&mut self.values, col_ptr.windows(2).map(|w| w[1] - w[0]));
        slices.into_par_iter().enumerate().for_each(|(c, out)| {
            out.fill(0.0);
            let rows = &row_idx[col_ptr[c]..col_ptr[c + 1]];
            for &(row, k) in transpose.column(c) {
                let jc = jac[k as usize];
                let r = row as usize;
                let span = p.row_ptr[r]..p.row_ptr[r + 1];
                for (&c2, &j2) in p.cols[span.clone()].iter().zip(&jac[span]) {
                    let c2 = c2 as usize;
                    if c2 >= c
                        && let Ok(slot) = rows.binary_search(&c2)
                    {
                        out[slot] += jc * j2;
                    }
                }
            }
        });
        Ok((0..p.num_cols).map(|c| self.values[col_ptr[c]]).collect())
    }

    /// Solves `(J^T J + diag(damping)) dx = -J^T r` with the last assembled `J^T J`.
    pub fn solve(
        &mut self,
        jac: &[f64],
        residuals: &[f64],
        damping: &[f64],
    ) -> Result<Vec<f64>, SolveError> {
        let n = self.pattern.num_cols;
        if jac.len() != self.pattern.nnz() {
            return Err(SolveError::Size {
                what: "Jacobian values",
                expected: self.pattern.nnz(),
                got: jac.len(),
            });
        }
        if residuals.len() != self.pattern.num_rows() {
            return Err(SolveError::Size {
                what: "residuals",
                expected: self.pattern.num_rows(),
                got: residuals.len(),
            });
        }
        if damping.len() != n {
            return Err(SolveError::Size {
                what: "damping entries",
                expected: n,
                got: damping.len(),
            });
        }
        let col_ptr = self.symbolic.col_ptr();
        let mut values = self.values.clone();
        for c in 0..n {
            values[col_ptr[c]] += damping[c];
        }
        let mut rhs = vec![0.0; n];
        self.transpose
            .mul_transposed(jac, residuals, &mut rhs, None);
        for v in &mut rhs {
            *v = -*v;
        }
        let mat = SparseColMatRef::new(self.symbolic.as_ref(), &values);
        let llt = Llt::try_new_with_symbolic(self.llt.clone(), mat, Side::Lower)
            .map_err(|_| SolveError::NotPositiveDefinite)?;
        use faer::linalg::solvers::Solve;
        llt.solve_in_place(MatMut::from_column_major_slice_mut(&mut rhs, n, 1));
        if rhs.iter().any(|x| !x.is_finite()) {
            return Err(SolveError::NotPositiveDefinite);
        }
        Ok(rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_small_least_squares_problem_like_dense_normal_equations() {
        // J (4 x 3) with a fixed pattern, compared with the dense solution.
        let mut p = JacobianPattern::new(3);
        p.push_row([0, 1]);
        p.push_row([1, 2]);
        p.push_row([2, 0]);
        p.push_row([1]);
        let jac = [1.0, 2.0, -1.0, 0.5, 3.0, 1.0, 4.0];
        let r = [0.3, -1.0, 2.0, 0.7];
        let d = [0.1, 0.2, 0.3];
        let mut ne = NormalEquations::new(p.clone()).unwrap();
        ne.assemble(&jac).unwrap();
        let dx = ne.solve(&jac, &r, &d).unwrap();
        // Dense J.
        let mut dense = [[0.0; 3]; 4];
        for (row, line) in dense.iter_mut().enumerate() {
            for k in p.row_ptr[row]..p.row_ptr[row + 1] {
                line[p.cols[k] as usize] = jac[k];
            }
        }
        // Check (J^T J + D) dx + J^T r = 0.
        for i in 0..3 {
            let mut s = d[i] * dx[i];
            for row in 0..4 {
                let jr: f64 = (0..3).map(|j| dense[row][j] * dx[j]).sum();
                s += dense[row][i] * (jr + r[row]);
            }
            assert!(s.abs() < 1e-12, "residual {s} in equation {i}");
        }
    }
}
