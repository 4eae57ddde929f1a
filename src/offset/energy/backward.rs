//! E_W of the backward scheme (paper eq. 12): at the barycentres `s_i` of the
//! step-start mesh, the field of the new mesh must reach `W_k(s_i) + o_i`.

use crate::field::{
    AngularRule, Kernel, SmoothedWindingNumber, TriangleFrame, corner_gradients,
    triangle_gradient_integrals,
};
use crate::mesh::{Topology, TriMesh};
use crate::offset::sparse_solve::{JacobianPattern, split_runs};
use crate::spatial::Bvh;
use glam::DVec3;
use rayon::prelude::*;

/// The fixed data of one step's field residuals.
#[derive(Clone, Debug)]
pub struct BackwardField {
    /// Sample points: barycentres of the step-start mesh.
    pub samples: Vec<DVec3>,
    /// `sqrt(|s_i|)`: the face areas weight the squared residuals.
    pub weights: Vec<f64>,
    /// Target values `W_k(s_i) + o_i`.
    pub targets: Vec<f64>,
    /// For each sample, the vertices its Jacobian row may depend on (sorted).
    vertex_ptr: Vec<usize>,
    vertices: Vec<u32>,
}

/// The target field value `W_k(s_i) + o_i` at a sample whose step-start field is
/// `w`, for expected offset `o_hat` (signed).
///
/// The paper (A.14) clamps `w + o_hat` to `[0.05, 0.95]`, where the field of an
/// embedded surface lives. A face buried in another part of an interpenetrating
/// assembly sees `w` near 1.5, not 0.5: that clamp would ask for a change of
/// -0.55 there and drag the part inward. So the clamp is taken within the
/// sample's own layer `[n + 0.05, n + 0.95]`, `n = floor(w)`; for a single
/// embedded surface (`0 <= w < 1`) this is exactly the paper's rule.
pub fn offset_target(w: f64, o_hat: f64) -> f64 {
    if !w.is_finite() {
        // `clamp` panics on NaN bounds; a non-finite field is reported upstream.
        return w;
    }
    let layer = w.floor();
    (w + o_hat).clamp(layer + 0.05, layer + 0.95)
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
        Self::with_offsets(mesh, field, &|_| o_hat, max_vertices, radius)
    }

    /// As [`BackwardField::new`], with the expected offset of the sample of face
    /// `f` given by `o_hat(f)` (per-part or per-patch distances, 0 for fixed parts).
    pub fn with_offsets(
        mesh: &TriMesh,
        field: &SmoothedWindingNumber,
        o_hat: &(dyn Fn(usize) -> f64 + Sync),
        max_vertices: usize,
        radius: f64,
    ) -> Self {
        let samples: Vec<DVec3> = (0..mesh.num_faces())
            .map(|f| mesh.face_centroid(f))
            .collect();
        let weights = (0..mesh.num_faces())
            .map(|f| mesh.face_area(f).sqrt())
            .collect();
        let targets = field
            .values(&samples)
            .into_iter()
            .enumerate()
            .map(|(f, w)| offset_target(w, o_hat(f)))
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
            targets,
            vertex_ptr,
            vertices,
        }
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
        let w = field.values(&self.samples);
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
    use super::offset_target;

    #[test]
    fn targets_stay_in_the_samples_own_layer() {
        // A single embedded surface: the paper's rule.
        assert!((offset_target(0.5, 0.2) - 0.7).abs() < 1e-15);
        assert!((offset_target(0.9, 0.2) - 0.95).abs() < 1e-15);
        assert!((offset_target(0.1, -0.2) - 0.05).abs() < 1e-15);
        // Buried in a second part: the same step, one layer up, not a pull to 0.95.
        assert!((offset_target(1.5, 0.2) - 1.7).abs() < 1e-15);
        assert!((offset_target(1.5, -0.2) - 1.3).abs() < 1e-15);
        assert!((offset_target(1.9, 0.2) - 1.95).abs() < 1e-15);
        assert!(offset_target(f64::NAN, 0.2).is_nan());
    }
}
