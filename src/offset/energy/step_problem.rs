//! The least-squares problem of one step for Levenberg–Marquardt: the field
//! rows of the backward (eq. 12) or forward (eq. 2) scheme, the hinge rows of
//! E_sharp and the quadric rows, with their Jacobian.

use super::backward::BackwardField;
use super::forward::ForwardField;
use super::quadric::QuadricTerm;
use super::sharp::{self, Hinge};
use crate::field::{FieldOptions, SmoothedWindingNumber};
use crate::least_squares::JacobianPattern;
use crate::least_squares::LeastSquares;
use crate::mesh::{Topology, TriMesh};
use crate::metrics::MetricsError;
use crate::offset::params::SharpResidual;
use crate::offset::untangle::AllowedPairs;
use glam::DVec3;
use rayon::prelude::*;

pub(crate) fn positions(x: &[f64]) -> Vec<DVec3> {
    x.chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect()
}

pub(crate) fn push_sharp_pattern(p: &mut JacobianPattern, hinges: &[Hinge]) {
    for h in hinges {
        p.push_row(
            [h.a, h.b, h.c, h.d]
                .into_iter()
                .flat_map(|v| [3 * v, 3 * v + 1, 3 * v + 2]),
        );
    }
}

/// The hinge rows `w_e * residual_e` (`w` one weight per hinge).
pub(crate) fn sharp_residuals(
    hinges: &[Hinge],
    x: &[DVec3],
    w: &[f64],
    kind: SharpResidual,
    out: &mut [f64],
) {
    out.par_iter_mut()
        .zip(hinges.par_iter().zip(w))
        .for_each(|(o, (h, w))| *o = w * sharp::residual(h, x, kind));
}

/// The hinge rows' Jacobian, 12 values a row (`w` one weight per hinge).
pub(crate) fn sharp_jacobian(
    hinges: &[Hinge],
    x: &[DVec3],
    w: &[f64],
    kind: SharpResidual,
    out: &mut [f64],
) {
    out.par_chunks_mut(12)
        .zip(hinges.par_iter().zip(w))
        .for_each(|(o, (h, w))| {
            for (k, g) in sharp::gradient(h, x, kind).iter().enumerate() {
                o[3 * k] = w * g.x;
                o[3 * k + 1] = w * g.y;
                o[3 * k + 2] = w * g.z;
            }
        });
}

/// The solve of a step has converged once the hinges' RMS angle error is
/// below this (degrees), besides every field row meeting its tolerance.
const HINGE_TOLERANCE_DEGREES: f64 = 0.05;

/// The backward step: field rows, then sharp rows.
pub(crate) struct BackwardProblem<'a> {
    pub(crate) field: BackwardField,
    pub(crate) mesh: TriMesh,
    /// The positions `field` was sampled on (the step-start mesh's): there
    /// the field's values are `field.start_values`.
    pub(crate) start_positions: Vec<DVec3>,
    pub(crate) topo: &'a Topology,
    pub(crate) hinges: &'a [Hinge],
    /// One weight per hinge.
    pub(crate) hinge_weights: Vec<f64>,
    pub(crate) kind: SharpResidual,
    pub(crate) sigma: f64,
    pub(crate) tolerance: f64,
    /// Quadric rows; their parameters follow the `3 |V|` coordinates in `x`.
    pub(crate) quadric: Option<QuadricTerm>,
    /// RMS distance of the quadric patches to their quadrics at the last
    /// residual evaluation (LM tests convergence right after evaluating).
    pub(crate) quadric_rms: f64,
    /// The solve has converged only once `quadric_rms` is at most this.
    pub(crate) quadric_tolerance: f64,
    /// The step-start mesh's face normals (area-weighted): a trial that
    /// turns a face against its own is no point of the solve.
    pub(crate) start_normals: Vec<DVec3>,
    /// The corners of the faces the last trial turned over or made
    /// intersect.
    pub(crate) folded: Vec<usize>,
    /// The intersections the step may keep (the step start's, an
    /// assembly's): a trial with others is no point of the solve either.
    /// `None`: intersections are not checked.
    pub(crate) allowed: Option<&'a AllowedPairs>,
}

/// The corners of the faces `mesh` turns against `start_normals` (its
/// step-start face normals, area-weighted) or, with `allowed`, puts in an
/// intersection the step may not keep; empty when `mesh` is a valid trial
/// or a valid start (ours). A face turned over within one step is a fold,
/// not an offset: taken, it set a hinge's angle near pi off its rest, where
/// the wrapped residual jumps and no later trial could undo it. Rejecting
/// new intersections keeps the mesh embedded, so what the solve leaves is
/// the best shape the field and the hinges allow there, and the guard after
/// it is a last resort. Intersections are only looked for without folds.
pub(crate) fn invalid_vertices(
    mesh: &TriMesh,
    topo: &Topology,
    start_normals: &[DVec3],
    allowed: Option<&AllowedPairs>,
) -> Result<Vec<usize>, MetricsError> {
    let folded: Vec<usize> = start_normals
        .par_iter()
        .enumerate()
        .filter(|(f, n0)| mesh.face_cross(*f).dot(**n0) <= 0.0)
        .flat_map_iter(|(f, _)| mesh.faces[f].map(|v| v as usize))
        .collect();
    if !folded.is_empty() {
        return Ok(folded);
    }
    let Some(allowed) = allowed else {
        return Ok(Vec::new());
    };
    let faces = allowed.offending_faces(mesh, topo)?;
    Ok(faces
        .iter()
        .flat_map(|&f| mesh.faces[f as usize].map(|v| v as usize))
        .collect())
}

impl BackwardProblem<'_> {
    /// `x` split into vertex coordinates and quadric parameters.
    fn split<'x>(&self, x: &'x [f64]) -> (&'x [f64], &'x [f64]) {
        x.split_at((3 * self.mesh.num_vertices()).min(x.len()))
    }

    fn quadric_rows(&self) -> usize {
        self.quadric.as_ref().map_or(0, QuadricTerm::num_rows)
    }

    fn field_of(&mut self, x: &[f64]) -> Option<SmoothedWindingNumber> {
        self.mesh.positions = positions(self.split(x).0);
        SmoothedWindingNumber::new(&self.mesh, self.sigma, FieldOptions::offsetting()).ok()
    }
}

impl LeastSquares for BackwardProblem<'_> {
    fn pattern(&self) -> JacobianPattern {
        let extra = self.quadric.as_ref().map_or(0, QuadricTerm::num_params);
        let mut p = JacobianPattern::new(3 * self.mesh.num_vertices() + extra);
        self.field.push_pattern(&mut p);
        push_sharp_pattern(&mut p, self.hinges);
        if let Some(q) = &self.quadric {
            q.push_pattern(&mut p);
        }
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let rows = self.field.num_rows();
        let sharp_end = rows + self.hinges.len();
        out.clear();
        out.resize(sharp_end + self.quadric_rows(), f64::NAN);
        self.mesh.positions = positions(self.split(x).0);
        // A trial that folds or makes a new intersection is no point of the
        // solve: its residuals stay NaN (so is one that cannot be checked).
        match invalid_vertices(&self.mesh, self.topo, &self.start_normals, self.allowed) {
            Ok(offenders) if offenders.is_empty() => self.folded.clear(),
            Ok(offenders) => {
                self.folded = offenders;
                return;
            }
            Err(_) => {
                self.folded.clear();
                return;
            }
        }
        if self.mesh.positions == self.start_positions {
            self.field.start_residuals(&mut out[..rows]);
        } else if let Some(f) = self.field_of(x) {
            self.field.residuals(&f, &mut out[..rows]);
        }
        sharp_residuals(
            self.hinges,
            &self.mesh.positions,
            &self.hinge_weights,
            self.kind,
            &mut out[rows..sharp_end],
        );
        if let Some(q) = &self.quadric {
            let params = self.split(x).1;
            q.residuals(&self.mesh.positions, params, &mut out[sharp_end..]);
            self.quadric_rms = q.distance_rms(&self.mesh.positions, params);
        }
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let nnz = self.field.nnz();
        let sharp_end = nnz + 12 * self.hinges.len();
        let quadric_nnz = self.quadric.as_ref().map_or(0, QuadricTerm::nnz);
        out.clear();
        out.resize(sharp_end + quadric_nnz, 0.0);
        self.mesh.positions = positions(self.split(x).0);
        self.field.jacobian(
            &self.mesh.positions,
            self.topo,
            &self.mesh.faces,
            self.sigma,
            super::JACOBIAN_ORDER,
            &mut out[..nnz],
        );
        sharp_jacobian(
            self.hinges,
            &self.mesh.positions,
            &self.hinge_weights,
            self.kind,
            &mut out[nnz..sharp_end],
        );
        if let Some(q) = &self.quadric {
            q.jacobian(&self.mesh.positions, self.split(x).1, &mut out[sharp_end..]);
        }
    }

    fn damping_rows(&self) -> usize {
        self.field.num_rows()
    }

    fn converged(&self, r: &[f64]) -> bool {
        // Every sample, not the RMS: the rows a step cannot satisfy at once
        // are few (an open border, a crease), and an RMS test stopped there
        // with their error left, which the next step then built on. The
        // hinges too: a start that meets the field's targets (the sharp
        // offset) still leaves the angles to settle. Without the quadric
        // test a good start would end the solve before the quadric rows had
        // any say.
        let rows = self.field.num_rows();
        let Some((field, hinges)) = r.get(..rows + self.hinges.len()).map(|r| r.split_at(rows))
        else {
            return false;
        };
        let field_met = self
            .field
            .field_errors(field)
            .all(|e| e.abs() < self.tolerance);
        let angles: f64 = hinges
            .iter()
            .zip(&self.hinge_weights)
            .map(|(r, w)| if *w > 0.0 { (r / w).powi(2) } else { 0.0 })
            .sum();
        let angle_rms = (angles / hinges.len().max(1) as f64).sqrt();
        field_met
            && angle_rms < HINGE_TOLERANCE_DEGREES.to_radians()
            && (self.quadric.is_none() || self.quadric_rms <= self.quadric_tolerance)
    }

    fn offenders(&self) -> Vec<usize> {
        self.folded.clone()
    }

    fn field_error_rms(&self, r: &[f64]) -> Option<f64> {
        let rows = self.field.num_rows();
        let sum: f64 = self.field.field_errors(r.get(..rows)?).map(|e| e * e).sum();
        Some((sum / rows.max(1) as f64).sqrt())
    }
}

/// The forward step: field rows, stability rows, then sharp rows.
pub(crate) struct ForwardProblem<'a> {
    pub(crate) field: ForwardField,
    pub(crate) old: SmoothedWindingNumber,
    pub(crate) hinges: &'a [Hinge],
    /// One weight per hinge.
    pub(crate) hinge_weights: Vec<f64>,
    pub(crate) kind: SharpResidual,
    pub(crate) num_vertices: usize,
}

impl LeastSquares for ForwardProblem<'_> {
    fn pattern(&self) -> JacobianPattern {
        let mut p = JacobianPattern::new(3 * self.num_vertices);
        self.field.push_pattern(&mut p);
        push_sharp_pattern(&mut p, self.hinges);
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let rows = self.field.num_rows();
        let x = positions(x);
        out.clear();
        out.resize(rows + self.hinges.len(), 0.0);
        self.field.residuals(&self.old, &x, &mut out[..rows]);
        sharp_residuals(
            self.hinges,
            &x,
            &self.hinge_weights,
            self.kind,
            &mut out[rows..],
        );
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        let nnz = self.field.nnz();
        let x = positions(x);
        out.clear();
        out.resize(nnz + 12 * self.hinges.len(), 0.0);
        self.field.jacobian(&self.old, &x, &mut out[..nnz]);
        sharp_jacobian(
            self.hinges,
            &x,
            &self.hinge_weights,
            self.kind,
            &mut out[nnz..],
        );
    }

    fn damping_rows(&self) -> usize {
        self.field.num_field_rows()
    }

    fn converged(&self, _r: &[f64]) -> bool {
        false
    }
}
