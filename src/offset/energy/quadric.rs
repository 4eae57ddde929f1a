//! Quadric regularization (paper VI-D1, eq. 13-16): the vertices of each
//! selected patch stay on a quadric `v^T A v + 2 v^T B + C = 0` whose 10
//! parameters are extra unknowns of the step.
//!
//! Rows, per patch P: `sqrt(w_qpos) (v^T A v + 2 v^T B + C)` for every vertex
//! of P (E_qpos, eq. 15), then one `sqrt(w_qreg,P) (sqrt(|A|_F^2 + 2|B|^2) - 1)`
//! (E_qreg, eq. 16) that keeps the parameters away from the trivial zero
//! quadric. Weights (paper VI-D1): `w_qpos = 1e10 |f| / |V|`,
//! `w_qreg = 1e9 |f| |P| / |V|`, `|f|` the mean face area of the step.

use crate::least_squares::JacobianPattern;
use crate::mesh::TriMesh;
use crate::mesh::patches::{classify_patches, patch_members};
use crate::mesh::quadric_fit::{Quadric, SurfaceKind, fit_plane, fit_quadric};
use crate::offset::params::{AUTO_QUADRIC_MIN_VERTICES, AUTO_QUADRIC_TOLERANCE, QuadricPatches};
use glam::DVec3;
use rayon::prelude::*;

/// Number of parameters of one quadric.
pub const PARAMS: usize = 10;

/// A patch whose vertices are regularized towards one quadric.
#[derive(Clone, Debug, PartialEq)]
pub struct QuadricPatch {
    /// Patch id (as in the mesh's patches).
    pub id: u32,
    /// Its vertices, sorted and distinct.
    pub vertices: Vec<u32>,
}

/// `Q(v)` for the parameters `q` (eq. 13).
pub fn position_residual(v: DVec3, q: &[f64; PARAMS]) -> f64 {
    Quadric { q: *q }.value(v)
}

/// Gradient of [`position_residual`] with respect to `v` and to `q`.
pub fn position_gradient(v: DVec3, q: &[f64; PARAMS]) -> (DVec3, [f64; PARAMS]) {
    (Quadric { q: *q }.gradient(v), Quadric::features(v))
}

/// `sqrt(|A|_F^2 + 2|B|^2) - 1` (eq. 16, before squaring).
pub fn regularization_residual(q: &[f64; PARAMS]) -> f64 {
    Quadric { q: *q }.norm() - 1.0
}

/// Gradient of [`regularization_residual`] with respect to `q`: `W q / norm`,
/// `W` the weights of the squared entries (off-diagonal entries of A and all of B count twice).
pub fn regularization_gradient(q: &[f64; PARAMS]) -> [f64; PARAMS] {
    const W: [f64; PARAMS] = [1.0, 2.0, 2.0, 1.0, 2.0, 1.0, 2.0, 2.0, 2.0, 0.0];
    let n = Quadric { q: *q }.norm();
    if n <= 0.0 {
        return [0.0; PARAMS];
    }
    std::array::from_fn(|k| W[k] * q[k] / n)
}

/// The least-squares quadric of a patch's vertices (norm 1): a plane as its
/// linear quadric when the vertices are planar (a planar point set has a
/// 4-dimensional family of exact quadrics, any of which would let vertices
/// leave the plane along the second sheet), else the smallest eigenvector fit.
pub fn initial_quadric(points: &[DVec3]) -> [f64; PARAMS] {
    let extent = points
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let size = (extent.1 - extent.0).max_element().max(f64::MIN_POSITIVE);
    if let Some(plane) = fit_plane(points)
        && plane.rms <= 1e-6 * size
    {
        return plane.shape.to_quadric().q;
    }
    match fit_quadric(points) {
        Some(q) => q.q,
        // Too few points for a quadric: their plane, or nothing to hold.
        None => fit_plane(points).map_or([0.0; PARAMS], |p| p.shape.to_quadric().q),
    }
}

/// The patches of `mesh` (normalised, with patch ids) that `selection` names,
/// with their vertices; the message says what is wrong with the selection.
pub fn select_patches(
    mesh: &TriMesh,
    selection: &QuadricPatches,
) -> Result<Vec<QuadricPatch>, String> {
    let ids = match selection {
        QuadricPatches::None => return Ok(Vec::new()),
        QuadricPatches::Auto | QuadricPatches::Ids(_) if mesh.patches.is_none() => {
            return Err(
                "quadric regularization needs patch ids (a .faceid file, OBJ groups, --patches FILE or --segment)"
                    .into(),
            );
        }
        QuadricPatches::Auto | QuadricPatches::Ids(_) => mesh.patches.as_deref().unwrap_or(&[]),
    };
    let members = patch_members(mesh, ids);
    let chosen: Vec<u32> = match selection {
        QuadricPatches::Ids(wanted) => {
            if let Some(bad) = wanted.iter().find(|id| !members.contains_key(id)) {
                let known: Vec<String> = members.keys().map(u32::to_string).collect();
                return Err(format!(
                    "patch {bad} does not exist (patch ids: {})",
                    known.join(", ")
                ));
            }
            let mut w = wanted.clone();
            w.sort_unstable();
            w.dedup();
            w
        }
        _ => classify_patches(mesh, ids, AUTO_QUADRIC_TOLERANCE)
            .into_iter()
            .filter(|p| {
                p.vertices >= AUTO_QUADRIC_MIN_VERTICES
                    && p.relative_rms.is_some_and(|r| r <= AUTO_QUADRIC_TOLERANCE)
                    && p.fit.is_some_and(|f| f.shape.kind() != SurfaceKind::Plane)
            })
            .map(|p| p.id)
            .collect(),
    };
    Ok(chosen
        .into_iter()
        .filter_map(|id| {
            let (_, vertices) = members.get(&id)?;
            Some(QuadricPatch {
                id,
                vertices: vertices.clone(),
            })
        })
        .collect())
}

/// The quadric rows of one step.
#[derive(Clone, Debug)]
pub struct QuadricTerm {
    patches: Vec<QuadricPatch>,
    /// Column of the first quadric parameter (`3 |V|`).
    first_param: usize,
    /// `sqrt(w_qpos)`.
    pos_weight: f64,
    /// `sqrt(w_qreg, P)` per patch.
    reg_weights: Vec<f64>,
}

impl QuadricTerm {
    /// The term for `patches` of a mesh with `num_vertices` vertices and mean
    /// face area `mean_area`; `weight` multiplies both paper weights.
    pub fn new(
        patches: Vec<QuadricPatch>,
        num_vertices: usize,
        mean_area: f64,
        weight: f64,
    ) -> Self {
        let nv = num_vertices.max(1) as f64;
        let pos_weight = (1e10 * mean_area / nv * weight).sqrt();
        let reg_weights = patches
            .iter()
            .map(|p| (1e9 * mean_area * p.vertices.len() as f64 / nv * weight).sqrt())
            .collect();
        Self {
            patches,
            first_param: 3 * num_vertices,
            pos_weight,
            reg_weights,
        }
    }

    /// Number of extra unknowns (10 per patch).
    pub fn num_params(&self) -> usize {
        PARAMS * self.patches.len()
    }

    /// Number of rows: one per patch vertex, one per patch.
    pub fn num_rows(&self) -> usize {
        self.patches.iter().map(|p| p.vertices.len() + 1).sum()
    }

    /// Number of Jacobian values of these rows.
    pub fn nnz(&self) -> usize {
        self.patches
            .iter()
            .map(|p| p.vertices.len() * (3 + PARAMS) + PARAMS)
            .sum()
    }

    /// Least-squares initial parameters of every patch at positions `x`.
    pub fn initial_params(&self, x: &[DVec3]) -> Vec<f64> {
        self.patches
            .par_iter()
            .flat_map_iter(|p| {
                let pts: Vec<DVec3> = p.vertices.iter().map(|&v| x[v as usize]).collect();
                initial_quadric(&pts)
            })
            .collect()
    }

    fn param_cols(&self, patch: usize) -> impl Iterator<Item = u32> + '_ {
        let start = self.first_param + PARAMS * patch;
        (start..start + PARAMS).map(|c| c as u32)
    }

    /// Appends the rows to `pattern`: vertex coordinates, then the patch's parameters.
    pub fn push_pattern(&self, pattern: &mut JacobianPattern) {
        for (k, p) in self.patches.iter().enumerate() {
            for &v in &p.vertices {
                pattern.push_row(
                    [3 * v, 3 * v + 1, 3 * v + 2]
                        .into_iter()
                        .chain(self.param_cols(k)),
                );
            }
            pattern.push_row(self.param_cols(k));
        }
    }

    fn params_of<'a>(&self, params: &'a [f64], patch: usize) -> &'a [f64; PARAMS] {
        params[PARAMS * patch..PARAMS * (patch + 1)]
            .try_into()
            .unwrap_or(&[0.0; PARAMS])
    }

    /// Weighted residuals at positions `x` and parameters `params` (10 per patch).
    pub fn residuals(&self, x: &[DVec3], params: &[f64], out: &mut [f64]) {
        let mut row = 0;
        for (k, p) in self.patches.iter().enumerate() {
            let q = self.params_of(params, k);
            for &v in &p.vertices {
                out[row] = self.pos_weight * position_residual(x[v as usize], q);
                row += 1;
            }
            out[row] = self.reg_weights[k] * regularization_residual(q);
            row += 1;
        }
    }

    /// Jacobian values in pattern order.
    pub fn jacobian(&self, x: &[DVec3], params: &[f64], out: &mut [f64]) {
        let mut at = 0;
        for (k, p) in self.patches.iter().enumerate() {
            let q = self.params_of(params, k);
            for &v in &p.vertices {
                let (gv, gq) = position_gradient(x[v as usize], q);
                out[at..at + 3].copy_from_slice(&(gv * self.pos_weight).to_array());
                for (o, g) in out[at + 3..at + 3 + PARAMS].iter_mut().zip(gq) {
                    *o = g * self.pos_weight;
                }
                at += 3 + PARAMS;
            }
            for (o, g) in out[at..at + PARAMS]
                .iter_mut()
                .zip(regularization_gradient(q))
            {
                *o = g * self.reg_weights[k];
            }
            at += PARAMS;
        }
    }

    /// RMS first-order distance `|Q(v)| / |grad Q(v)|` of the patch vertices to
    /// their quadrics (0 without vertices).
    pub fn distance_rms(&self, x: &[DVec3], params: &[f64]) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for (k, p) in self.patches.iter().enumerate() {
            let q = Quadric {
                q: *self.params_of(params, k),
            };
            for &v in &p.vertices {
                sum += q.sampson_distance(x[v as usize]).powi(2);
                n += 1;
            }
        }
        if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
    }

    /// Vertex ids of every regularized patch (with repetitions across patches).
    pub fn patches(&self) -> &[QuadricPatch] {
        &self.patches
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_q() -> [f64; PARAMS] {
        [0.7, -0.2, 0.1, 0.4, 0.3, -0.5, 0.2, -0.1, 0.35, -0.3]
    }

    #[test]
    fn gradients_match_finite_differences() {
        let q = sample_q();
        let v = DVec3::new(0.3, -0.7, 1.1);
        let (gv, gq) = position_gradient(v, &q);
        let h = 1e-6;
        for axis in 0..3 {
            let mut p = v;
            p[axis] += h;
            let mut m = v;
            m[axis] -= h;
            let fd = (position_residual(p, &q) - position_residual(m, &q)) / (2.0 * h);
            assert!(
                (fd - gv[axis]).abs() < 1e-8,
                "axis {axis}: {fd} vs {}",
                gv[axis]
            );
        }
        let gr = regularization_gradient(&q);
        for k in 0..PARAMS {
            let (mut p, mut m) = (q, q);
            p[k] += h;
            m[k] -= h;
            let fd = (position_residual(v, &p) - position_residual(v, &m)) / (2.0 * h);
            assert!((fd - gq[k]).abs() < 1e-8, "q{k}: {fd} vs {}", gq[k]);
            let fd = (regularization_residual(&p) - regularization_residual(&m)) / (2.0 * h);
            assert!((fd - gr[k]).abs() < 1e-8, "reg q{k}: {fd} vs {}", gr[k]);
        }
    }

    #[test]
    fn term_jacobian_matches_finite_differences_in_pattern_order() {
        let x: Vec<DVec3> = (0..7)
            .map(|i| {
                let t = i as f64;
                DVec3::new((0.7 * t).sin(), (1.3 * t).cos(), 0.2 * t - 0.5)
            })
            .collect();
        let patches = vec![
            QuadricPatch {
                id: 4,
                vertices: vec![0, 2, 3, 5],
            },
            QuadricPatch {
                id: 9,
                vertices: vec![1, 3, 6],
            },
        ];
        let term = QuadricTerm::new(patches, x.len(), 0.01, 1.0);
        let mut params: Vec<f64> = sample_q().to_vec();
        params.extend(sample_q().iter().rev());
        let mut pattern = JacobianPattern::new(3 * x.len() + term.num_params());
        term.push_pattern(&mut pattern);
        assert_eq!(pattern.num_rows(), term.num_rows());
        assert_eq!(pattern.nnz(), term.nnz());
        let mut jac = vec![0.0; term.nnz()];
        term.jacobian(&x, &params, &mut jac);
        // Unknowns as one vector: positions, then parameters.
        let unpack = |u: &[f64]| -> (Vec<DVec3>, Vec<f64>) {
            (
                u[..3 * x.len()]
                    .chunks_exact(3)
                    .map(|c| DVec3::new(c[0], c[1], c[2]))
                    .collect(),
                u[3 * x.len()..].to_vec(),
            )
        };
        let mut u: Vec<f64> = x.iter().flat_map(|p| p.to_array()).collect();
        u.extend(&params);
        let eval = |u: &[f64]| {
            let (xs, ps) = unpack(u);
            let mut r = vec![0.0; term.num_rows()];
            term.residuals(&xs, &ps, &mut r);
            r
        };
        let h = 1e-6;
        for row in 0..pattern.num_rows() {
            let span = pattern.row_ptr[row]..pattern.row_ptr[row + 1];
            for (&c, &value) in pattern.cols[span.clone()].iter().zip(&jac[span]) {
                let c = c as usize;
                let (mut p, mut m) = (u.clone(), u.clone());
                p[c] += h;
                m[c] -= h;
                let fd = (eval(&p)[row] - eval(&m)[row]) / (2.0 * h);
                assert!(
                    (fd - value).abs() < 1e-6 * (1.0 + fd.abs()),
                    "row {row} col {c}: {value} vs {fd}"
                );
            }
        }
    }

    #[test]
    fn initial_quadric_of_a_cylinder_and_a_plane_vanishes_on_them() {
        let cyl: Vec<DVec3> = (0..40)
            .map(|i| {
                let (t, h) = (i as f64 * 0.37, (i % 5) as f64 * 0.1);
                DVec3::new(0.3 * t.cos() + 0.1, 0.3 * t.sin(), h)
            })
            .collect();
        let plane: Vec<DVec3> = (0..20)
            .map(|i| DVec3::new(i as f64 * 0.1, (i % 4) as f64 * 0.2, 0.5))
            .collect();
        for pts in [cyl, plane] {
            let q = initial_quadric(&pts);
            assert!((regularization_residual(&q)).abs() < 1e-12);
            let worst = pts
                .iter()
                .map(|p| position_residual(*p, &q).abs())
                .fold(0.0, f64::max);
            assert!(worst < 1e-10, "{worst}");
        }
        // The plane is held by its linear quadric (A = 0), not a plane pair.
        let q = initial_quadric(
            &(0..20)
                .map(|i| DVec3::new(i as f64 * 0.1, (i % 4) as f64 * 0.2, 0.5))
                .collect::<Vec<_>>(),
        );
        assert!(q[..6].iter().all(|a| a.abs() < 1e-12), "{q:?}");
    }
}
