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

use crate::mesh::TriMesh;
use crate::offset::lm::LeastSquares;
use crate::offset::relax::VertexRole;
use crate::offset::sparse_solve::JacobianPattern;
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

/// The frame of every vertex of `mesh` (the step-start mesh) from its role:
/// a free vertex moves along its area-weighted normal, a line vertex across
/// the chord between its two line neighbours, a fixed one (a corner, a line's
/// end) freely. A vertex on an open border and on no crease moves along its
/// normal too, as an open sheet's border does when the sheet is offset
/// (paper Fig. 13): the field barely sees where along the sheet a border
/// ends, and free to slide outward or back it ended short of the offset.
/// A vertex without a usable normal or tangent (no faces, a degenerate
/// neighbourhood) stays free.
///
/// - `mesh`: `|V|` positions and the faces that give the normals.
/// - `roles`: one [`VertexRole`] per vertex, as the relaxation uses them.
/// - `border_only`: per vertex, whether all its feature edges are open
///   border edges (and it has some).
pub fn vertex_frames(
    mesh: &TriMesh,
    roles: &[VertexRole],
    border_only: &[bool],
) -> Vec<VertexFrame> {
    mesh.vertex_normals()
        .into_iter()
        .zip(roles)
        .zip(border_only.iter().copied().chain(std::iter::repeat(false)))
        .map(|((n, role), border)| match *role {
            _ if border => n.map_or(VertexFrame::FREE, VertexFrame::normal),
            VertexRole::Free => n.map_or(VertexFrame::FREE, VertexFrame::normal),
            VertexRole::Line(p, q, _) => (mesh.positions[q as usize] - mesh.positions[p as usize])
                .try_normalize()
                .map_or(VertexFrame::FREE, VertexFrame::across),
            VertexRole::Fixed => VertexFrame::FREE,
        })
        .collect()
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offset::lm::{LmOptions, levenberg_marquardt};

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
    fn frames_follow_the_roles() {
        // A unit square in z = 0 as two faces: every vertex's normal is +z.
        let mesh = TriMesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let roles = [
            VertexRole::Free,
            VertexRole::Line(0, 2, None),
            VertexRole::Fixed,
            VertexRole::Free,
        ];
        let frames = vertex_frames(&mesh, &roles, &[]);
        assert_eq!(frames[0].free, 1);
        assert!(frames[0].axes[0].distance(DVec3::Z) < 1e-12);
        assert_eq!(frames[1].free, 2);
        let t = DVec3::new(1.0, 1.0, 0.0).normalize();
        assert!(frames[1].axes[2].distance(t) < 1e-12);
        assert!(frames[1].axes[0].dot(t).abs() < 1e-12 && frames[1].axes[1].dot(t).abs() < 1e-12);
        assert_eq!(frames[2], VertexFrame::FREE);
    }
}
