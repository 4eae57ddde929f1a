//! E_W of the forward scheme (paper eq. 2, for the comparison of Fig. 6): the new
//! barycentres must lie on the offset contour of the *old* field, plus a
//! stability term `|V - V_k|^2` without which the problem is under-constrained.

use crate::field::SmoothedWindingNumber;
use crate::least_squares::JacobianPattern;
use crate::mesh::TriMesh;
use crate::offset::energy::backward::{SideValues, offset_target};
use glam::DVec3;

/// The fixed data of one forward step.
#[derive(Clone, Debug)]
pub struct ForwardField {
    faces: Vec<[u32; 3]>,
    weights: Vec<f64>,
    targets: Vec<f64>,
    start: Vec<DVec3>,
    stability: f64,
}

impl ForwardField {
    /// For step-start `mesh` with field `field`: barycentres must move to
    /// `W_k(s) - o_hat` of the old field, clamped within the sample's layer as
    /// [`offset_target`] does (lower W is outward).
    /// `stability` weighs `|V - V_k|^2` relative to the field rows' typical scale.
    pub fn new(mesh: &TriMesh, field: &SmoothedWindingNumber, o_hat: f64, stability: f64) -> Self {
        let samples: Vec<DVec3> = (0..mesh.num_faces())
            .map(|f| mesh.face_centroid(f))
            .collect();
        let weights: Vec<f64> = (0..mesh.num_faces())
            .map(|f| mesh.face_area(f).sqrt())
            .collect();
        let targets = field
            .values(&samples)
            .into_iter()
            .map(|w| offset_target(w, -o_hat, SideValues::CLOSED.range()))
            .collect();
        // Field rows have Jacobian entries ~ sqrt(area) g(0) / 3 with g(0) = 1 / (sqrt(2 pi) sigma).
        let mean_w = weights.iter().sum::<f64>() / weights.len().max(1) as f64;
        let scale = mean_w / (3.0 * (2.0 * std::f64::consts::PI).sqrt() * field.sigma());
        Self {
            faces: mesh.faces.clone(),
            weights,
            targets,
            start: mesh.positions.clone(),
            stability: stability * scale,
        }
    }

    /// Number of rows: one per face, then three per vertex.
    pub fn num_rows(&self) -> usize {
        self.faces.len() + 3 * self.start.len()
    }

    /// Number of rows that measure the field (the first ones).
    pub fn num_field_rows(&self) -> usize {
        self.faces.len()
    }

    /// Appends the rows to `pattern`.
    pub fn push_pattern(&self, pattern: &mut JacobianPattern) {
        for f in &self.faces {
            pattern.push_row(f.iter().flat_map(|&v| [3 * v, 3 * v + 1, 3 * v + 2]));
        }
        for c in 0..3 * self.start.len() as u32 {
            pattern.push_row([c]);
        }
    }

    /// Number of Jacobian values.
    pub fn nnz(&self) -> usize {
        9 * self.faces.len() + 3 * self.start.len()
    }

    /// Barycentres of the faces at positions `x`: the forward scheme's sample points.
    fn barycentres(&self, x: &[DVec3]) -> Vec<DVec3> {
        self.faces
            .iter()
            .map(|f| (x[f[0] as usize] + x[f[1] as usize] + x[f[2] as usize]) / 3.0)
            .collect()
    }

    /// Residuals at positions `x` in the (fixed) old field.
    pub fn residuals(&self, field: &SmoothedWindingNumber, x: &[DVec3], out: &mut [f64]) {
        let w = field.values(&self.barycentres(x));
        for i in 0..self.faces.len() {
            out[i] = self.weights[i] * (w[i] - self.targets[i]);
        }
        let base = self.faces.len();
        for (v, (p, p0)) in x.iter().zip(&self.start).enumerate() {
            let d = (*p - *p0) * self.stability;
            out[base + 3 * v] = d.x;
            out[base + 3 * v + 1] = d.y;
            out[base + 3 * v + 2] = d.z;
        }
    }

    /// Jacobian values in pattern order.
    pub fn jacobian(&self, field: &SmoothedWindingNumber, x: &[DVec3], out: &mut [f64]) {
        let s = field.samples(&self.barycentres(x));
        for i in 0..self.faces.len() {
            let g = s[i].gradient * (self.weights[i] / 3.0);
            for k in 0..3 {
                out[9 * i + 3 * k] = g.x;
                out[9 * i + 3 * k + 1] = g.y;
                out[9 * i + 3 * k + 2] = g.z;
            }
        }
        let base = 9 * self.faces.len();
        for v in out[base..base + 3 * self.start.len()].iter_mut() {
            *v = self.stability;
        }
    }
}
