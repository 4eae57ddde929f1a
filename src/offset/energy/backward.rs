//! E_W of the backward scheme (paper eq. 12): at the barycentres `s_i` of the
//! step-start mesh, the field of the new mesh must reach `W_k(s_i) + o_i`.

use crate::field::{
    AngularRule, Kernel, SmoothedWindingNumber, TriangleFrame, corner_gradients,
    triangle_gradient_integrals,
};
use crate::least_squares::{JacobianPattern, split_runs};
use crate::mesh::{Topology, TriMesh};
use crate::spatial::Bvh;
use glam::DVec3;
use rayon::prelude::*;

/// The fixed data of one step's field residuals.
///
/// Each row is in length units (ours): `sqrt(|s_i| / mean |s|) (W(s_i) -
/// target_i) / |grad W_k(s_i)|`, the field's error turned into the distance
/// it stands for at the sample (by A5's spatial gradient of the step-start
/// field), weighted by the sample's share of the area. So a row's size means
/// the same on every model and at every sigma, and the hinge rows (lengths
/// too) can be weighed against it.
#[derive(Clone, Debug)]
pub struct BackwardField {
    /// Sample points: barycentres of the step-start mesh.
    pub samples: Vec<DVec3>,
    /// `sqrt(|s_i| / mean |s|) / |grad W_k(s_i)|`: the row weight that turns
    /// the field error into an area-weighted length.
    pub weights: Vec<f64>,
    /// `W_k(s_i)`, the step-start field at each sample.
    pub start_values: Vec<f64>,
    /// The range each sample's target may take ([`SideValues::range`]).
    pub ranges: Vec<(f64, f64)>,
    /// Target values `W_k(s_i) + o_i`.
    pub targets: Vec<f64>,
    /// For each sample, the vertices its Jacobian row may depend on (sorted).
    vertex_ptr: Vec<usize>,
    vertices: Vec<u32>,
}

/// The target field value `W_k(s_i) + o_i` at a sample whose step-start field is
/// `w`, for expected offset `o_hat` (signed), within the sample's own range
/// `range` (see [`SideValues::range`]): `w + o_hat` clamped to it.
///
/// The paper (A.14) clamps `w + o_hat` to `[0.05, 0.95]`, where the field of an
/// embedded closed surface lives: a target outside it would ask for an
/// embedding with issues. The range generalises that bound (ours): it is
/// `[m - 0.95, m - 0.05]` with `m` the larger of the plain winding numbers on
/// the two sides of the sample (the side inside its part). That is the
/// paper's rule on a closed surface (`m = 1`) and on a face two touching
/// parts share (1 on both sides), which may then move apart but not grow
/// into each other (paper VI-C, Fig. 12); `[1.05, 1.95]` for a face buried
/// in another part of an interpenetrating assembly, whose field near 1.5
/// the paper's clamp would drag inward; and `w0 -+ 0.45` for an open sheet
/// whose winding number on the sheet is `w0` (a shell seen mostly from
/// outside has `w0` near 0.13, where the paper's clamp would stop an inward
/// offset at 0.05).
pub fn offset_target(w: f64, o_hat: f64, range: (f64, f64)) -> f64 {
    let (lo, hi) = range;
    if !w.is_finite() || lo.is_nan() || hi.is_nan() || lo > hi {
        // `clamp` panics on NaN or crossed bounds; a non-finite field is
        // reported upstream.
        return w;
    }
    (w + o_hat).clamp(lo, hi)
}

/// The plain winding number just outside (the side the face normal points
/// to) and just inside a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SideValues {
    /// On the normal's side.
    pub outside: f64,
    /// Against the normal.
    pub inside: f64,
}

impl SideValues {
    /// A closed surface's sample: 0 outside, 1 inside.
    pub const CLOSED: SideValues = SideValues {
        outside: 0.0,
        inside: 1.0,
    };

    /// The range a target at this sample may take (see [`offset_target`]).
    pub fn range(&self) -> (f64, f64) {
        let m = self.outside.max(self.inside);
        (m - 0.95, m - 0.05)
    }
}

/// The plain winding number (`plain`: the field of `mesh` at a vanishing
/// sigma) a little off each face's barycentre on either side; one per face.
pub fn side_values(mesh: &TriMesh, plain: &SmoothedWindingNumber) -> Vec<SideValues> {
    let mut points = Vec::with_capacity(2 * mesh.num_faces());
    for f in 0..mesh.num_faces() {
        let c = mesh.face_centroid(f);
        let cross = mesh.face_cross(f);
        // A ten-thousandth of the face's size: the face's own solid angle is
        // then within about 1e-4 of a half sphere, and no other face is nearer.
        let off = cross.normalize_or_zero() * 1e-4 * (0.5 * cross.length()).sqrt();
        points.push(c + off);
        points.push(c - off);
    }
    plain
        .values(&points)
        .chunks_exact(2)
        .map(|w| SideValues {
            outside: w[0],
            inside: w[1],
        })
        .collect()
}

impl BackwardField {
    /// Samples the step-start `mesh` (its field `field`) for expected offset
    /// `o_hat` (signed, > 0 outward), with Jacobian rows limited to the
    /// `max_vertices` nearest vertices within `radius` of each sample (paper A.2).
    pub fn new(
        mesh: &TriMesh,
        field: &SmoothedWindingNumber,
        o_hat: f64,
        max_vertices: usize,
        radius: f64,
    ) -> Self {
        let sides = vec![SideValues::CLOSED; mesh.num_faces()];
        Self::with_offsets(mesh, field, &sides, &|_| o_hat, max_vertices, radius)
    }

    /// As [`BackwardField::new`], with the expected offset of the sample of face
    /// `f` given by `o_hat(f)` (per-part or per-patch distances, 0 for fixed parts)
    /// and each sample's sides ([`side_values`], one per face).
    pub fn with_offsets(
        mesh: &TriMesh,
        field: &SmoothedWindingNumber,
        sides: &[SideValues],
        o_hat: &(dyn Fn(usize) -> f64 + Sync),
        max_vertices: usize,
        radius: f64,
    ) -> Self {
        let samples: Vec<DVec3> = (0..mesh.num_faces())
            .map(|f| mesh.face_centroid(f))
            .collect();
        let mean_area = mesh.total_area() / mesh.num_faces().max(1) as f64;
        // A gradient below a tenth of a plane's (the field between two close
        // sheets, or far from the surface) would blow the row up: floored.
        let floor = 0.1 / ((2.0 * std::f64::consts::PI).sqrt() * field.sigma());
        let start = field.samples(&samples);
        let weights = start
            .iter()
            .enumerate()
            .map(|(f, w)| (mesh.face_area(f) / mean_area).sqrt() / w.gradient.length().max(floor))
            .collect();
        let start_values: Vec<f64> = start.iter().map(|w| w.value).collect();
        let ranges: Vec<(f64, f64)> = sides.iter().map(SideValues::range).collect();
        let targets = start_values
            .iter()
            .zip(&ranges)
            .enumerate()
            .map(|(f, (&w, &range))| offset_target(w, o_hat(f), range))
            .collect();
        let boxes: Vec<(DVec3, DVec3)> = mesh.positions.iter().map(|p| (*p, *p)).collect();
        let bvh = Bvh::build(&boxes, 8);
        let lists: Vec<Vec<u32>> = samples
            .par_iter()
            .enumerate()
            .map_init(Vec::new, |stack, (f, &q)| {
                let mut near: Vec<(f64, u32)> = Vec::new();
                bvh.for_each_near(q, radius, stack, |slot| {
                    let v = bvh.order[slot];
                    let d2 = (mesh.positions[v as usize] - q).length_squared();
                    if d2 <= radius * radius {
                        near.push((d2, v));
                    }
                });
                // The face's own corners always belong to its row.
                for v in mesh.faces[f] {
                    if !near.iter().any(|&(_, u)| u == v) {
                        near.push(((mesh.positions[v as usize] - q).length_squared(), v));
                    }
                }
                if near.len() > max_vertices {
                    near.select_nth_unstable_by(max_vertices - 1, |a, b| a.0.total_cmp(&b.0));
                    near.truncate(max_vertices);
                }
                let mut ids: Vec<u32> = near.into_iter().map(|(_, v)| v).collect();
                ids.sort_unstable();
                ids
            })
            .collect();
        let mut vertex_ptr = Vec::with_capacity(lists.len() + 1);
        vertex_ptr.push(0);
        let mut vertices = Vec::new();
        for l in &lists {
            vertices.extend_from_slice(l);
            vertex_ptr.push(vertices.len());
        }
        Self {
            samples,
            weights,
            start_values,
            ranges,
            targets,
            vertex_ptr,
            vertices,
        }
    }

    /// Replaces each sample's target by `ideal` (the field the step's
    /// sharp offset has at the sample), where that value lies in the
    /// sample's own range (see [`offset_target`]): beyond it the sharp
    /// offset overlaps itself or another part there, and the paper's target
    /// stays. Returns how many targets changed.
    ///
    /// Why (ours): a sharp offset's smoothed field is not the plane's next
    /// to a crease. At a convex 90 degree crease the mitered wedge has
    /// about `Phi(0.524)^2 = 0.49` at the old crease where eq. 12 asks for
    /// `0.25 + 0.2 = 0.45`, so the energy's minimiser would round the
    /// crease off. Away from creases the sharp offset moves each smooth
    /// sheet by the step's plane distance, so its field also makes the step
    /// exact on curved faces, where eq. 12's target is a plane's: taken only
    /// within 3 sigma of a feature edge, shell1 (an open curved shell) at
    /// +2% ended at p95 1.044 and dihedral mean 0.087 degrees, against
    /// 1.001 and 0.048 with the targets everywhere (fandisk and groups at
    /// +2% the same to 0.004).
    pub fn set_sharp_targets(&mut self, ideal: &[f64]) -> usize {
        let mut changed = 0;
        for ((t, &w), &(lo, hi)) in self.targets.iter_mut().zip(ideal).zip(&self.ranges) {
            if (lo..=hi).contains(&w) {
                *t = w;
                changed += 1;
            }
        }
        changed
    }

    /// Number of residual rows (one per sample).
    pub fn num_rows(&self) -> usize {
        self.samples.len()
    }

    fn row_vertices(&self, i: usize) -> &[u32] {
        &self.vertices[self.vertex_ptr[i]..self.vertex_ptr[i + 1]]
    }

    /// Appends this energy's rows to `pattern` (unknowns `3 v + axis`).
    pub fn push_pattern(&self, pattern: &mut JacobianPattern) {
        for i in 0..self.num_rows() {
            pattern.push_row(
                self.row_vertices(i)
                    .iter()
                    .flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2]),
            );
        }
    }

    /// Number of Jacobian values of these rows.
    pub fn nnz(&self) -> usize {
        3 * self.vertices.len()
    }

    /// Weighted residuals `sqrt|s_i| (W(s_i) - target_i)` for the field of the new mesh.
    pub fn residuals(&self, field: &SmoothedWindingNumber, out: &mut [f64]) {
        self.residuals_of_values(&field.values(&self.samples), out);
    }

    /// [`BackwardField::residuals`] at the step-start mesh itself, from its
    /// field values at the samples (`start_values`), without evaluating a
    /// field. Why: every solve starts there (`Start::None`), and the
    /// samples' values are already known from the rows' weights; on
    /// prepared joint (67,128 samples) the evaluation and the field's build
    /// took about 0.7 s of a 7 s step. They are the value-and-gradient
    /// walk's values, which differ from the value walk's by the field's
    /// error (4.3e-5 at most on that part).
    pub fn start_residuals(&self, out: &mut [f64]) {
        self.residuals_of_values(&self.start_values, out);
    }

    fn residuals_of_values(&self, w: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate().take(self.num_rows()) {
            *o = self.weights[i] * (w[i] - self.targets[i]);
        }
    }

    /// Unweighted field errors `W(s_i) - target_i` from weighted residuals.
    pub fn field_errors<'a>(&'a self, residuals: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        residuals
            .iter()
            .zip(&self.weights)
            .map(|(r, w)| if *w > 0.0 { r / w } else { 0.0 })
    }

    /// Jacobian values of these rows, in pattern order, at positions `x`.
    ///
    /// By A1/A4, `dW(s)/dv` only involves the faces around `v`, so each row
    /// integrates exactly the one-rings of its vertices (no BVH, no far field).
    /// The angular quadrature uses `order` nodes: the Jacobian is an
    /// approximation already (truncated to the row's vertices), 4 nodes keep its
    /// error near 1e-3 relative.
    pub fn jacobian(
        &self,
        x: &[DVec3],
        topo: &Topology,
        faces: &[[u32; 3]],
        sigma: f64,
        order: usize,
        out: &mut [f64],
    ) {
        let kernel = Kernel::new(sigma);
        let Some(rule) = AngularRule::new(sigma, 6.0, order) else {
            out.fill(0.0);
            return;
        };
        // Each face serves the rows of all its vertices' neighbours: its edge
        // data once, not once per row.
        let frames: Vec<Option<(TriangleFrame, f64)>> = faces
            .par_iter()
            .map(|ids| TriangleFrame::from_corners(ids.map(|v| x[v as usize])))
            .collect();
        let nnz = self.nnz();
        let rows = split_runs(
            &mut out[..nnz],
            self.vertex_ptr.windows(2).map(|w| 3 * (w[1] - w[0])),
        );
        rows.into_par_iter()
            .enumerate()
            .for_each_init(Vec::new, |ring, (i, row)| {
                row.fill(0.0);
                let q = self.samples[i];
                let verts = self.row_vertices(i);
                ring.clear();
                for &v in verts {
                    ring.extend_from_slice(topo.vertex_faces(v as usize));
                }
                ring.sort_unstable();
                ring.dedup();
                for &f in ring.iter() {
                    let ids = faces[f as usize];
                    let Some((frame, area)) = &frames[f as usize] else {
                        continue;
                    };
                    let t = triangle_gradient_integrals(&kernel, &rule, frame, q);
                    if t.gauss == 0.0 {
                        continue;
                    }
                    let g = corner_gradients(&frame.v, frame.n, *area, &t);
                    for (c, v) in ids.iter().enumerate() {
                        if let Ok(k) = verts.binary_search(v) {
                            let gv = g[c] * self.weights[i];
                            row[3 * k] += gv.x;
                            row[3 * k + 1] += gv.y;
                            row[3 * k + 2] += gv.z;
                        }
                    }
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::{SideValues, offset_target};

    #[test]
    fn targets_stay_in_the_samples_own_range() {
        let closed = SideValues::CLOSED.range();
        // A closed surface: the paper's rule.
        assert!((offset_target(0.5, 0.2, closed) - 0.7).abs() < 1e-15);
        assert!((offset_target(0.9, 0.2, closed) - 0.95).abs() < 1e-15);
        assert!((offset_target(0.1, -0.2, closed) - 0.05).abs() < 1e-15);
        // Buried in a second part: the same step, one layer up.
        let buried = SideValues {
            outside: 1.0,
            inside: 2.0,
        }
        .range();
        assert!((offset_target(1.5, 0.2, buried) - 1.7).abs() < 1e-15);
        assert!((offset_target(1.5, -0.2, buried) - 1.3).abs() < 1e-15);
        assert!((offset_target(1.9, 0.2, buried) - 1.95).abs() < 1e-15);
        // An open shell seen mostly from outside: inward is not clamped at 0.05.
        let shell = SideValues {
            outside: -0.37,
            inside: 0.63,
        }
        .range();
        assert!((offset_target(0.13, -0.2, shell) + 0.07).abs() < 1e-15);
        // A face two touching parts share: it may move apart, not into the other.
        let contact = SideValues {
            outside: 1.0,
            inside: 1.0,
        }
        .range();
        assert!((offset_target(0.98, 0.2, contact) - 0.95).abs() < 1e-15);
        assert!((offset_target(0.98, -0.2, contact) - 0.78).abs() < 1e-15);
        assert!(offset_target(f64::NAN, 0.2, closed).is_nan());
    }
}
