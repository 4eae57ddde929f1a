//! Levenberg–Marquardt steps restricted to the directions in which a vertex's
//! move changes the surface (ours).
//!
//! Sliding a vertex within its flat neighbourhood, or along its feature line,
//! changes neither the field residuals (to first order) nor the dihedral
//! angles of the sharp term. Those directions are all but absent from
//! `J^T J`, only the damping bounds them, and the Gauss–Newton step moves
//! some vertices in them by many times the model's size. On NH-Rep
//! 00007974_5 prepared at sigma 0.002 the longest component was 48 (the model
//! is 1 across), nearly all of it along planes and feature lines, and the
//! step-length cap then scaled the whole step down by 2e-5: LM moved nothing
//! and stopped after two iterations. The relaxation (A.5) decides the
//! tangential placement after the solve in any case.
//!
//! So each vertex gets an orthonormal frame whose leading axes are the ones
//! it may move along: a smooth vertex its normal, a vertex on a feature line
//! (or an open boundary) the plane across the line, a corner all three. The
//! Jacobian's three columns of a vertex are rotated into the frame and the
//! columns of the locked axes are zeroed: the damped normal equations then
//! give those axes an increment of exactly 0 (as [`FixedUnknowns`] does for
//! whole unknowns), and the step solves the linear model within the allowed
//! directions, which projecting a full step afterwards would not. The solved
//! increments are rotated back by [`LeastSquares::map_step`].
//!
//! [`FixedUnknowns`]: super::lm::FixedUnknowns

use super::lm::LeastSquares;
use super::relax::VertexRole;
use super::sparse_solve::JacobianPattern;
use crate::mesh::TriMesh;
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
/// end) freely. A vertex without a usable normal or tangent (no faces, a
/// degenerate neighbourhood) stays free.
///
/// - `mesh`: `|V|` positions and the faces that give the normals.
/// - `roles`: one [`VertexRole`] per vertex, as the relaxation uses them.
pub fn vertex_frames(mesh: &TriMesh, roles: &[VertexRole]) -> Vec<VertexFrame> {
    mesh.vertex_normals()
        .into_iter()
        .zip(roles)
        .map(|(n, role)| match *role {
            VertexRole::Free => n.map_or(VertexFrame::FREE, VertexFrame::normal),
            VertexRole::Line(p, q, _) => (mesh.positions[q as usize] - mesh.positions[p as usize])
                .try_normalize()
                .map_or(VertexFrame::FREE, VertexFrame::across),
            VertexRole::Fixed => VertexFrame::FREE,
        })
        .collect()
}

/// `inner` with every vertex's increments confined to its frame's free axes.
/// The first `3 |V|` unknowns must be the vertex coordinates (x, y, z of each
/// vertex in turn); further unknowns (quadric parameters) move freely.
pub struct SubspaceSteps<'a> {
    inner: &'a mut dyn LeastSquares,
    frames: Vec<VertexFrame>,
    /// Positions in pattern order of the x, y and z entries of one vertex in
    /// one row, for every (row, restricted vertex) pair that has all three.
    blocks: Vec<([usize; 3], u32)>,
    /// Entries of restricted vertices whose row lacks one of the three
    /// coordinates: they are zeroed, since their rotation is unknown.
    partial: Vec<usize>,
}

impl<'a> SubspaceSteps<'a> {
    /// Wraps `inner`; `frames[v]` is vertex `v`'s frame (one per vertex).
    pub fn new(inner: &'a mut dyn LeastSquares, frames: Vec<VertexFrame>) -> Self {
        let pattern = inner.pattern();
        let (blocks, partial) = vertex_blocks(&pattern, &frames);
        Self {
            inner,
            frames,
            blocks,
            partial,
        }
    }
}

/// The (x, y, z) entry triples of restricted vertices in each row of `pattern`.
fn vertex_blocks(
    pattern: &JacobianPattern,
    frames: &[VertexFrame],
) -> (Vec<([usize; 3], u32)>, Vec<usize>) {
    let restricted = |c: u32| frames.get(c as usize / 3).is_some_and(|f| f.free < 3);
    let mut blocks = Vec::new();
    let mut partial = Vec::new();
    let mut row: Vec<(u32, usize)> = Vec::new();
    for r in 0..pattern.num_rows() {
        row.clear();
        for k in pattern.row_ptr[r]..pattern.row_ptr[r + 1] {
            let c = pattern.cols[k];
            if restricted(c) {
                row.push((c, k));
            }
        }
        row.sort_unstable();
        let mut i = 0;
        while i < row.len() {
            let v = row[i].0 / 3;
            let mut slots = [usize::MAX; 3];
            let mut j = i;
            while j < row.len() && row[j].0 / 3 == v {
                slots[(row[j].0 % 3) as usize] = row[j].1;
                j += 1;
            }
            if slots.iter().all(|&s| s != usize::MAX) {
                blocks.push((slots, v));
            } else {
                partial.extend(slots.into_iter().filter(|&s| s != usize::MAX));
            }
            i = j;
        }
    }
    (blocks, partial)
}

impl LeastSquares for SubspaceSteps<'_> {
    fn pattern(&self) -> JacobianPattern {
        self.inner.pattern()
    }
    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.inner.residuals(x, out);
    }
    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.inner.jacobian(x, out);
        for &(slots, v) in &self.blocks {
            let frame = &self.frames[v as usize];
            let g = DVec3::new(out[slots[0]], out[slots[1]], out[slots[2]]);
            for (i, &s) in slots.iter().enumerate() {
                out[s] = if i < frame.free as usize {
                    g.dot(frame.axes[i])
                } else {
                    0.0
                };
            }
        }
        for &k in &self.partial {
            out[k] = 0.0;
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
        for (v, frame) in self.frames.iter().enumerate() {
            if frame.free == 3 || 3 * v + 2 >= dx.len() {
                continue;
            }
            let d = &mut dx[3 * v..3 * v + 3];
            let step: DVec3 = frame
                .axes
                .iter()
                .zip(d.iter())
                .take(frame.free as usize)
                .map(|(axis, di)| *axis * *di)
                .sum();
            d.copy_from_slice(&step.to_array());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::offset::lm::{LmOptions, levenberg_marquardt};

    /// Two points pulled onto targets, `x - target`; each row holds a whole
    /// vertex block (as the field and sharp rows do), so the rotation applies.
    struct Pull {
        target: Vec<f64>,
    }

    impl LeastSquares for Pull {
        fn pattern(&self) -> JacobianPattern {
            let mut p = JacobianPattern::new(6);
            for v in 0..2u32 {
                for _ in 0..3 {
                    p.push_row([3 * v, 3 * v + 1, 3 * v + 2]);
                }
            }
            p
        }
        fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
            out.clear();
            out.extend(x.iter().zip(&self.target).map(|(a, b)| a - b));
        }
        fn jacobian(&mut self, _x: &[f64], out: &mut Vec<f64>) {
            // Row (v, i) depends on coordinate i of vertex v alone.
            out.clear();
            for _v in 0..2 {
                for i in 0..3 {
                    out.extend((0..3).map(|j| if i == j { 1.0 } else { 0.0 }));
                }
            }
        }
        fn damping_rows(&self) -> usize {
            6
        }
        fn converged(&self, r: &[f64]) -> bool {
            r.iter().all(|v| v.abs() < 1e-12)
        }
    }

    #[test]
    fn steps_stay_in_each_vertexs_free_directions() {
        // Point 0 may move along n only, point 1 across the z axis only.
        let n = DVec3::new(1.0, 2.0, 2.0) / 3.0;
        let target = vec![3.0, 1.0, -2.0, 1.0, 2.0, 5.0];
        let mut problem = Pull {
            target: target.clone(),
        };
        let frames = vec![VertexFrame::normal(n), VertexFrame::across(DVec3::Z)];
        let mut restricted = SubspaceSteps::new(&mut problem, frames);
        let mut x = vec![0.0; 6];
        let options = LmOptions {
            min_decrease: 0.0,
            max_iterations: 50,
            ..LmOptions::default()
        };
        levenberg_marquardt(&mut restricted, &mut x, &options, &mut |_| true).unwrap();
        // Point 0 ends at its target's projection onto the line along n.
        let p0 = DVec3::from_slice(&x[0..3]);
        let expect = n * n.dot(DVec3::from_slice(&target[0..3]));
        assert!(p0.distance(expect) < 1e-6, "{p0} against {expect}");
        // Point 1 reaches its target's x and y and keeps z = 0 exactly.
        assert!(
            (x[3] - 1.0).abs() < 1e-6 && (x[4] - 2.0).abs() < 1e-6,
            "{x:?}"
        );
        assert_eq!(x[5], 0.0);
        // Unrestricted, the same problem reaches both targets.
        let mut free = Pull { target };
        let mut y = vec![0.0; 6];
        levenberg_marquardt(&mut free, &mut y, &options, &mut |_| true).unwrap();
        assert!(
            (y[2] + 2.0).abs() < 1e-6 && (y[5] - 5.0).abs() < 1e-6,
            "{y:?}"
        );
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
        let frames = vertex_frames(&mesh, &roles);
        assert_eq!(frames[0].free, 1);
        assert!(frames[0].axes[0].distance(DVec3::Z) < 1e-12);
        assert_eq!(frames[1].free, 2);
        let t = DVec3::new(1.0, 1.0, 0.0).normalize();
        assert!(frames[1].axes[2].distance(t) < 1e-12);
        assert!(frames[1].axes[0].dot(t).abs() < 1e-12 && frames[1].axes[1].dot(t).abs() < 1e-12);
        assert_eq!(frames[2], VertexFrame::FREE);
    }
}
