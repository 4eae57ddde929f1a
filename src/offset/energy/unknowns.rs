//! The step's unknowns by vertex role (ours): a smooth vertex moves along its
//! normal, a vertex on a feature line (or an open boundary) in the plane
//! across the line, a corner freely, each from where the step starts.
//!
//! Why: sliding a vertex within its flat neighbourhood, or along its feature
//! line, changes neither the field rows (to first order) nor the hinge rows.
//! With three coordinates per vertex those directions are all but absent
//! from `J^T J`, only the damping bounds them, and Gauss–Newton slides
//! vertices in them by many times the model's size. Left out of the problem,
//! the near null space is gone and every unknown is a length the solve must
//! decide. The tangential placement is the relaxation's (paper A.5).
//!
//! [`RoleUnknowns`] wraps a problem over vertex coordinates (`3 v + axis`,
//! then any further unknowns such as quadric parameters) into one over the
//! free axes of each vertex: the inner Jacobian's three entries of a vertex
//! in a row are contracted with its axes, and a locked axis has no column.

use crate::least_squares::JacobianPattern;
use crate::least_squares::LeastSquares;
use crate::mesh::quadric_fit::{eigen3, outer};
use glam::DVec3;

/// The directions one vertex may move in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexFrame {
    /// Orthonormal axes; the first `free` are the allowed directions.
    pub axes: [DVec3; 3],
    /// How many leading axes may move: 1 (normal), 2 (across a line) or 3.
    pub free: u8,
}

impl VertexFrame {
    /// No restriction (the coordinate axes, all free).
    pub const FREE: VertexFrame = VertexFrame {
        axes: [DVec3::X, DVec3::Y, DVec3::Z],
        free: 3,
    };

    /// Moves along the unit `normal` only.
    pub fn normal(normal: DVec3) -> Self {
        let u = normal.any_orthonormal_vector();
        VertexFrame {
            axes: [normal, u, normal.cross(u)],
            free: 1,
        }
    }

    /// Moves across the unit `tangent` of a line, not along it.
    pub fn across(tangent: DVec3) -> Self {
        let u = tangent.any_orthonormal_vector();
        VertexFrame {
            axes: [u, tangent.cross(u), tangent],
            free: 2,
        }
    }
}

/// Sheets whose normals differ by less than this many degrees move as one:
/// a crease that shallow moves its vertex along the mean normal to within
/// `1 / cos(5 degrees) - 1 = 0.4%` of the step, and the field cannot tell
/// where along the seam such a vertex sits.
pub const DISTINCT_SHEET_DEGREES: f64 = 10.0;

/// The frame of a vertex from the unit normals of its smooth sheets (the
/// fans of its faces between feature edges, see `MiterSheets`): along the
/// normal where they agree (a smooth vertex, a vertex on an open border,
/// and a corner where only tangent seams meet), in the plane across the
/// crease where they span one direction of turn (a crease line), freely
/// where they span more (a corner of three or more faces). That is where
/// the sharp offset moves a vertex: where its moved sheets meet. A vertex
/// without sheets stays free.
pub fn sheet_frame(normals: &[DVec3]) -> VertexFrame {
    let Some(&first) = normals.first() else {
        return VertexFrame::FREE;
    };
    let cos_same = DISTINCT_SHEET_DEGREES.to_radians().cos();
    let mean = normals.iter().sum::<DVec3>();
    if normals.iter().all(|n| n.dot(first) >= cos_same) {
        return mean
            .try_normalize()
            .map_or(VertexFrame::FREE, VertexFrame::normal);
    }
    // The directions the normals span: the crease's tangent is the one
    // they all (nearly) lie across.
    let m = normals
        .iter()
        .fold(glam::DMat3::ZERO, |m, n| m + outer(*n, *n));
    let (values, vectors) = eigen3(m);
    let sin_same = DISTINCT_SHEET_DEGREES.to_radians().sin();
    if values[0] <= sin_same * sin_same * normals.len() as f64 {
        VertexFrame::across(vectors[0])
    } else {
        VertexFrame::FREE
    }
}

/// One entry of the reduced Jacobian: the inner entries of a vertex's x, y
/// and z in one row (`u32::MAX` where the row lacks that coordinate) and the
/// axis they are contracted with; or a pass-through entry (`axis == 3`).
#[derive(Clone, Copy, Debug)]
struct Entry {
    inner: [u32; 3],
    axis: u8,
    vertex: u32,
}

/// A problem over vertex coordinates seen through the vertices' free axes,
/// from base positions (the step's start): unknown `t` gives the position
/// `base[v] + sum_a t[first[v] + a] axes[v][a]`.
pub struct RoleUnknowns<'a> {
    inner: &'a mut dyn LeastSquares,
    base: Vec<DVec3>,
    frames: Vec<VertexFrame>,
    /// First reduced column of each vertex, then the total over vertices.
    first: Vec<u32>,
    /// Unknowns after the vertex coordinates (quadric parameters), passed through.
    extra: usize,
    entries: Vec<Entry>,
    pattern: JacobianPattern,
    /// The inner problem's unknowns at the last evaluation (scratch).
    x3: Vec<f64>,
    jac3: Vec<f64>,
}

impl<'a> RoleUnknowns<'a> {
    /// Wraps `inner`, whose first `3 |base|` unknowns are vertex coordinates;
    /// `frames[v]` is vertex `v`'s frame and `base[v]` its position at
    /// reduced unknowns 0. `extra` values follow the coordinates in the
    /// inner unknowns and pass through.
    pub fn new(
        inner: &'a mut dyn LeastSquares,
        base: Vec<DVec3>,
        frames: Vec<VertexFrame>,
        extra: usize,
    ) -> Self {
        let mut first = Vec::with_capacity(frames.len() + 1);
        let mut c = 0u32;
        for f in &frames {
            first.push(c);
            c += u32::from(f.free);
        }
        first.push(c);
        let vertex_cols = c as usize;
        let inner_pattern = inner.pattern();
        let n3 = 3 * frames.len();
        let mut pattern = JacobianPattern::new(vertex_cols + extra);
        let mut entries = Vec::with_capacity(inner_pattern.nnz());
        let mut row: Vec<(u32, u32)> = Vec::new();
        for r in 0..inner_pattern.num_rows() {
            row.clear();
            row.extend(
                (inner_pattern.row_ptr[r]..inner_pattern.row_ptr[r + 1])
                    .map(|k| (inner_pattern.cols[k], k as u32)),
            );
            row.sort_unstable();
            let mut cols = Vec::with_capacity(row.len());
            let mut i = 0;
            while i < row.len() {
                let c = row[i].0 as usize;
                if c >= n3 {
                    cols.push((vertex_cols + c - n3) as u32);
                    entries.push(Entry {
                        inner: [row[i].1, u32::MAX, u32::MAX],
                        axis: 3,
                        vertex: u32::MAX,
                    });
                    i += 1;
                    continue;
                }
                let v = c / 3;
                let mut slots = [u32::MAX; 3];
                while i < row.len() && (row[i].0 as usize) / 3 == v && (row[i].0 as usize) < n3 {
                    slots[row[i].0 as usize % 3] = row[i].1;
                    i += 1;
                }
                for a in 0..frames[v].free {
                    cols.push(first[v] + u32::from(a));
                    entries.push(Entry {
                        inner: slots,
                        axis: a,
                        vertex: v as u32,
                    });
                }
            }
            pattern.push_row(cols);
        }
        Self {
            inner,
            base,
            frames,
            first,
            extra,
            entries,
            pattern,
            x3: Vec::new(),
            jac3: Vec::new(),
        }
    }

    /// The vertex positions at reduced unknowns `t`.
    pub fn positions(&self, t: &[f64]) -> Vec<DVec3> {
        (0..self.frames.len())
            .map(|v| self.position(v, t))
            .collect()
    }

    fn position(&self, v: usize, t: &[f64]) -> DVec3 {
        let f = &self.frames[v];
        let c = self.first[v] as usize;
        (0..f.free as usize).fold(self.base[v], |p, a| p + f.axes[a] * t[c + a])
    }

    /// The inner unknowns (coordinates, then the extra values) at `t`.
    fn expand(&mut self, t: &[f64]) {
        let n = self.frames.len();
        self.x3.clear();
        self.x3.reserve(3 * n + self.extra);
        for v in 0..n {
            self.x3.extend(self.position(v, t).to_array());
        }
        let vertex_cols = self.first[n] as usize;
        self.x3.extend_from_slice(&t[vertex_cols..]);
    }

    /// The reduced unknowns' column ranges per vertex (for per-vertex trust
    /// radii); extra unknowns are in no range.
    pub fn vertex_columns(&self) -> Vec<std::ops::Range<usize>> {
        self.first
            .windows(2)
            .map(|w| w[0] as usize..w[1] as usize)
            .collect()
    }

    /// Reduced unknowns that start at the base, with `extra` values appended.
    pub fn zero_with(&self, extra: &[f64]) -> Vec<f64> {
        let mut t = vec![0.0; self.first[self.frames.len()] as usize];
        t.extend_from_slice(extra);
        t
    }
}

impl LeastSquares for RoleUnknowns<'_> {
    fn pattern(&self) -> JacobianPattern {
        self.pattern.clone()
    }

    fn residuals(&mut self, t: &[f64], out: &mut Vec<f64>) {
        self.expand(t);
        let x3 = std::mem::take(&mut self.x3);
        self.inner.residuals(&x3, out);
        self.x3 = x3;
    }

    fn jacobian(&mut self, t: &[f64], out: &mut Vec<f64>) {
        self.expand(t);
        let x3 = std::mem::take(&mut self.x3);
        let mut jac3 = std::mem::take(&mut self.jac3);
        self.inner.jacobian(&x3, &mut jac3);
        self.x3 = x3;
        out.clear();
        out.extend(self.entries.iter().map(|e| {
            let get = |k: u32| jac3.get(k as usize).copied().unwrap_or(0.0);
            if e.axis == 3 {
                return get(e.inner[0]);
            }
            let g = DVec3::new(get(e.inner[0]), get(e.inner[1]), get(e.inner[2]));
            g.dot(self.frames[e.vertex as usize].axes[e.axis as usize])
        }));
        self.jac3 = jac3;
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
        self.vertex_columns()
    }

    /// The inner problem's offenders are vertices, and the groups are the
    /// vertices' columns in vertex order.
    fn offenders(&self) -> Vec<usize> {
        self.inner.offenders()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::least_squares::{LmOptions, levenberg_marquardt};

    /// Two points pulled onto targets, `x - target`, each row holding a
    /// whole vertex block (as the field and hinge rows do), then one extra
    /// unknown pulled to 7.
    struct Pull {
        target: Vec<f64>,
    }

    impl LeastSquares for Pull {
        fn pattern(&self) -> JacobianPattern {
            let mut p = JacobianPattern::new(7);
            for v in 0..2u32 {
                for _ in 0..3 {
                    p.push_row([3 * v, 3 * v + 1, 3 * v + 2]);
                }
            }
            p.push_row([6]);
            p
        }
        fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
            out.clear();
            out.extend(x[..6].iter().zip(&self.target).map(|(a, b)| a - b));
            out.push(x[6] - 7.0);
        }
        fn jacobian(&mut self, _x: &[f64], out: &mut Vec<f64>) {
            out.clear();
            for _v in 0..2 {
                for i in 0..3 {
                    out.extend((0..3).map(|j| if i == j { 1.0 } else { 0.0 }));
                }
            }
            out.push(1.0);
        }
        fn damping_rows(&self) -> usize {
            6
        }
        fn converged(&self, r: &[f64]) -> bool {
            r.iter().all(|v| v.abs() < 1e-12)
        }
    }

    #[test]
    fn each_vertex_moves_along_its_free_axes_only() {
        // Point 0 may move along n only, point 1 across the z axis only.
        let n = DVec3::new(1.0, 2.0, 2.0) / 3.0;
        let target = vec![3.0, 1.0, -2.0, 1.0, 2.0, 5.0];
        let mut problem = Pull {
            target: target.clone(),
        };
        let base = vec![DVec3::ZERO, DVec3::new(0.0, 0.0, 0.5)];
        let frames = vec![VertexFrame::normal(n), VertexFrame::across(DVec3::Z)];
        let mut reduced = RoleUnknowns::new(&mut problem, base, frames, 1);
        // One column for point 0, two for point 1, one extra.
        assert_eq!(reduced.pattern().num_cols, 4);
        assert_eq!(reduced.vertex_columns(), vec![0..1, 1..3]);
        let mut t = reduced.zero_with(&[0.0]);
        let options = LmOptions {
            min_decrease: 0.0,
            max_iterations: 50,
            ..LmOptions::default()
        };
        levenberg_marquardt(&mut reduced, &mut t, &options, &mut |_| true).unwrap();
        let p = reduced.positions(&t);
        // Point 0 ends at its target's projection onto the line along n.
        let expect = n * n.dot(DVec3::from_slice(&target[0..3]));
        assert!(p[0].distance(expect) < 1e-6, "{} against {expect}", p[0]);
        // Point 1 reaches its target's x and y and keeps z = 0.5 exactly.
        assert!(
            (p[1].x - 1.0).abs() < 1e-6 && (p[1].y - 2.0).abs() < 1e-6,
            "{p:?}"
        );
        assert_eq!(p[1].z, 0.5);
        // The extra unknown passes through.
        assert!((t[3] - 7.0).abs() < 1e-6, "{t:?}");
    }

    #[test]
    fn frames_follow_the_sheets() {
        // One sheet, or sheets that barely turn: along their mean normal.
        let f = sheet_frame(&[DVec3::Z]);
        assert_eq!(f.free, 1);
        assert!(f.axes[0].distance(DVec3::Z) < 1e-12);
        let seam = [DVec3::Z, DVec3::new(0.1, 0.0, 1.0).normalize()];
        assert_eq!(sheet_frame(&seam).free, 1);
        // A 90 degree crease along y: free across it, locked along it.
        let crease = sheet_frame(&[DVec3::Z, DVec3::X]);
        assert_eq!(crease.free, 2);
        assert!(crease.axes[2].cross(DVec3::Y).length() < 1e-9);
        // Three crease sheets around one line (a fan folding about y twice).
        let fold = sheet_frame(&[DVec3::Z, DVec3::X, DVec3::new(1.0, 0.0, 1.0).normalize()]);
        assert_eq!(fold.free, 2);
        // A cube's corner: free.
        assert_eq!(sheet_frame(&[DVec3::X, DVec3::Y, DVec3::Z]).free, 3);
        assert_eq!(sheet_frame(&[]), VertexFrame::FREE);
    }
}
