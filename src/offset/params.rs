//! Parameters of an offset run, with their defaults (docs/DESIGN.md).

use super::mitered_start::{Start, StartOptions};
use super::relax::RelaxOptions;
use super::sliver_repair::RepairOptions;
use super::untangle::GuardOptions;
use crate::least_squares::LinearSolver;
use crate::least_squares::PcgOptions;
use serde::Serialize;

/// Which discretisation of the offset flow is solved each step (paper III).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Scheme {
    /// The new mesh's field must put the old mesh on its offset contour (eq. 12): stable.
    Backward,
    /// The new mesh must lie on the offset contour of the old field (eq. 2), with a
    /// stability term; offered for comparison (paper Fig. 6).
    Forward,
}

/// How the sharp-feature energy measures the change of a dihedral angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum SharpResidual {
    /// Signed dihedral angle difference `theta - theta_input` (ours): its gradient
    /// does not vanish for coplanar faces, so Gauss–Newton sees it everywhere.
    Angle,
    /// The paper's cosine difference (eq. 7): zero gradient where faces are coplanar.
    Cosine,
}

/// Which patches the quadric regularizer (paper VI-D1) holds on a quadric.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub enum QuadricPatches {
    /// No quadric regularization.
    #[default]
    None,
    /// Every curved patch that is a quadric already: at least
    /// [`AUTO_QUADRIC_MIN_VERTICES`] vertices, not planar (the sharp term keeps
    /// planes), and whose best fit (sphere, cylinder, cone or general quadric)
    /// has an RMS residual of at most [`AUTO_QUADRIC_TOLERANCE`] of the major axis.
    Auto,
    /// These patch ids.
    Ids(Vec<u32>),
}

/// `--quadric auto` takes patches whose fit residual is at most this fraction of the major axis.
pub const AUTO_QUADRIC_TOLERANCE: f64 = 1e-4;
/// `--quadric auto` skips patches with fewer vertices (too few to pin 10 parameters).
pub const AUTO_QUADRIC_MIN_VERTICES: usize = 20;

/// A signed offset distance: absolute (model units) or relative to the major axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Distance {
    /// Model units; positive outward.
    Absolute(f64),
    /// Fraction of the bounding box's major axis (`0.02` for "2%"); positive outward.
    Relative(f64),
}

impl Distance {
    /// Parses `"0.3"` (absolute) or `"2%"` (relative).
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let (number, relative) = match t.strip_suffix('%') {
            Some(n) => (n.trim(), true),
            None => (t, false),
        };
        let v: f64 = number.parse().map_err(|_| {
            format!(
                "`{text}` is not a distance: use a number (model units) or a percentage like `2%`"
            )
        })?;
        if !v.is_finite() {
            return Err(format!("`{text}` is not a finite distance"));
        }
        Ok(if relative {
            Distance::Relative(v / 100.0)
        } else {
            Distance::Absolute(v)
        })
    }

    /// The distance in model units for a mesh whose major axis is `major_axis`.
    pub fn absolute(self, major_axis: f64) -> f64 {
        match self {
            Distance::Absolute(d) => d,
            Distance::Relative(f) => f * major_axis,
        }
    }
}

/// Everything an offset run needs besides the mesh, by stage. Lengths are
/// relative to the bounding box's major axis unless stated otherwise (the
/// mesh is normalised).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OffsetParams {
    /// Signed target distance (> 0 outward). Default 2% of the major axis.
    pub distance: Distance,
    /// Gaussian width of the field, relative to the major axis. Default 0.005.
    pub sigma: f64,
    /// Expected offset per step in field units (paper A.4), in (0, 0.45]. Default 0.2,
    /// which moves a plane by `sqrt(2) sigma erfinv(0.4) = 0.524 sigma` per step.
    pub o_hat: f64,
    /// Dihedral angle (degrees) above which an edge is a feature edge, used when
    /// the mesh has no patch ids. Default 30.
    pub feature_angle: f64,
    /// Measure the achieved distance and add a compensating step (ours). Default true.
    pub compensate: bool,
    /// Where each step's solve starts ([`StartOptions`]).
    pub start: StartOptions,
    /// The step's least-squares problem and its solver ([`SolveOptions`]).
    pub solve: SolveOptions,
    /// Tangential relaxation after each solve ([`RelaxOptions`]).
    pub relax: RelaxOptions,
    /// The untangle guard after it ([`GuardOptions`]).
    pub guard: GuardOptions,
    /// The repairs after the guard ([`RepairOptions`]).
    pub repair: RepairOptions,
}

/// The step's least-squares problem (`energy/`) and how LM solves it
/// ([`crate::least_squares`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolveOptions {
    /// Discretisation. Default [`Scheme::Backward`].
    pub scheme: Scheme,
    /// Preserve dihedral angles of the input (E_sharp). Default true.
    pub sharp: bool,
    /// Multiplier of the hinge rows' weight (1 = the paper's `1e5 x mean
    /// face area`, in length units). Default 1.
    pub sharp_weight: f64,
    /// Residual form of E_sharp. Default [`SharpResidual::Angle`] (docs/DESIGN.md section 4).
    pub sharp_residual: SharpResidual,
    /// Levenberg–Marquardt iteration cap per step. Default 30.
    pub max_lm_iterations: usize,
    /// Jacobian entries per field residual: this many nearest vertices within
    /// `10 sigma` of the sample (paper A.2). Default 8.
    pub jacobian_vertices: usize,
    /// Take the field rows' targets from the field of the step's sharp
    /// offset where it lies in each sample's range
    /// (`BackwardField::set_sharp_targets`) instead of eq. 12's `W_k + o`
    /// (ours). Default true.
    pub crease_targets: bool,
    /// Weight of the forward scheme's stability term `|V - V_k|^2`, relative to the
    /// field rows' scale. Default 0.05.
    pub forward_stability: f64,
    /// Solver of each LM iteration's damped normal equations. Default `None`:
    /// chosen by [`OffsetParams::solver`].
    pub linear_solver: Option<LinearSolver>,
    /// Patches held on a quadric (E_qpos + E_qreg, backward scheme only). Default none.
    pub quadric: QuadricPatches,
    /// Multiplier of both quadric weights (1 = the paper's). Default 1.
    pub quadric_weight: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            scheme: Scheme::Backward,
            sharp: true,
            sharp_weight: 1.0,
            sharp_residual: SharpResidual::Angle,
            max_lm_iterations: 30,
            jacobian_vertices: 8,
            crease_targets: true,
            forward_stability: 0.05,
            linear_solver: None,
            quadric: QuadricPatches::None,
            quadric_weight: 1.0,
        }
    }
}

impl OffsetParams {
    /// The linear solver LM uses: `linear_solver` when given; otherwise
    /// Cholesky, and block-Jacobi PCG from the miter start.
    ///
    /// Why: from the previous mesh LM makes the whole move, and PCG's
    /// inexact steps stall there (the touching boxes of
    /// `tests/offset_engine.rs` stayed 0.013 apart instead of separating).
    /// From the miter start LM only corrects, and PCG was 1.2-2.9 times
    /// faster on the gallery rows tried (`wnoffset offset MODEL
    /// --distance=D --start miter --linear-solver pcg|cholesky`: fandisk
    /// +2% 46 s against 97 s, the nut -2% 38 s against 110 s).
    pub fn solver(&self) -> LinearSolver {
        match self.solve.linear_solver {
            Some(solver) => solver,
            None if self.start.kind == Start::Miter => LinearSolver::Pcg(PcgOptions::default()),
            None => LinearSolver::Cholesky,
        }
    }
}

/// Rings around the vertices the untangle guard has held over which
/// [`RepairOptions::held_relax_passes`] relax (ours; measured on the prepared
/// featuretype export at +2%, seven passes: dihedral mean 1.68 with 2
/// rings, 1.36 with 4, 1.37 with 8, 1.60 with 32, where the rims of its
/// holes are relaxed too).
pub const HELD_RELAX_RINGS: usize = 8;

/// Rings around the vertices the untangle guard has held that the shape
/// solve ([`RepairOptions::held_shape_iterations`]) moves too (ours; one
/// thread, dihedral mean with none / one: featuretype at +2% 0.920 /
/// 0.913, the nut at -2% 1.214 / 0.790).
pub const HELD_SHAPE_RINGS: usize = 1;

impl Default for OffsetParams {
    fn default() -> Self {
        Self {
            distance: Distance::Relative(0.02),
            sigma: 0.005,
            o_hat: 0.2,
            feature_angle: 30.0,
            compensate: true,
            start: StartOptions::default(),
            solve: SolveOptions::default(),
            relax: RelaxOptions::default(),
            guard: GuardOptions::default(),
            repair: RepairOptions::default(),
        }
    }
}

impl OffsetParams {
    /// Checks ranges; the message says which parameter and what is accepted.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be a positive number"))
            }
        };
        positive("sigma", self.sigma)?;
        if !(self.o_hat.is_finite() && self.o_hat > 0.0 && self.o_hat <= 0.45) {
            return Err(format!("o_hat = {} must be in (0, 0.45]", self.o_hat));
        }
        if !(self.solve.sharp_weight.is_finite() && self.solve.sharp_weight >= 0.0) {
            return Err(format!(
                "sharp weight = {} must be >= 0",
                self.solve.sharp_weight
            ));
        }
        if !(self.feature_angle.is_finite() && (0.0..=180.0).contains(&self.feature_angle)) {
            return Err(format!(
                "feature angle = {} must be in [0, 180] degrees",
                self.feature_angle
            ));
        }
        // A triangle's smallest angle is at most 60 degrees: a threshold of
        // 60 or more would relax every face again after every step.
        if !(self.repair.sliver_angle.is_finite()
            && (0.0..60.0).contains(&self.repair.sliver_angle))
        {
            return Err(format!(
                "sliver angle = {} must be in [0, 60) degrees (0 turns the sliver pass off)",
                self.repair.sliver_angle
            ));
        }
        if !(self.solve.forward_stability.is_finite() && self.solve.forward_stability >= 0.0) {
            return Err(format!(
                "forward stability = {} must be >= 0",
                self.solve.forward_stability
            ));
        }
        if !(self.solve.quadric_weight.is_finite() && self.solve.quadric_weight > 0.0) {
            return Err(format!(
                "quadric weight = {} must be > 0",
                self.solve.quadric_weight
            ));
        }
        if self.solve.quadric != QuadricPatches::None && self.solve.scheme != Scheme::Backward {
            return Err("quadric regularization needs the backward scheme".into());
        }
        if self.solve.max_lm_iterations == 0 {
            return Err("at least one Levenberg–Marquardt iteration is needed".into());
        }
        if let LinearSolver::Pcg(o) = self.solver() {
            if !(o.tolerance.is_finite() && o.tolerance >= 0.0) {
                return Err(format!("CG tolerance = {} must be >= 0", o.tolerance));
            }
            if o.max_iterations == 0 {
                return Err("CG needs at least one iteration per solve".into());
            }
        }
        if self.solve.jacobian_vertices == 0 {
            return Err("jacobian_vertices must be at least 1".into());
        }
        match self.distance {
            Distance::Absolute(d) | Distance::Relative(d) if !d.is_finite() => {
                Err(format!("distance {d} is not finite"))
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sliver_angle_no_triangle_can_pass_is_refused() {
        let with = |sliver_angle: f64| OffsetParams {
            repair: RepairOptions {
                sliver_angle,
                ..RepairOptions::default()
            },
            ..OffsetParams::default()
        };
        for ok in [0.0, 10.0, 59.9] {
            assert_eq!(with(ok).validate(), Ok(()), "{ok}");
        }
        for bad in [60.0, 200.0, -1.0, f64::NAN] {
            let err = with(bad).validate().unwrap_err();
            assert!(err.contains("sliver angle"), "{bad}: {err}");
        }
    }

    #[test]
    fn the_solver_is_pcg_from_a_miter_cholesky_without_and_a_given_one_wins() {
        let miter = OffsetParams {
            start: StartOptions {
                kind: Start::Miter,
                ..StartOptions::default()
            },
            ..OffsetParams::default()
        };
        assert!(matches!(miter.solver(), LinearSolver::Pcg(_)));
        assert_eq!(OffsetParams::default().solver(), LinearSolver::Cholesky);
        let given = OffsetParams {
            solve: SolveOptions {
                linear_solver: Some(LinearSolver::Cholesky),
                ..SolveOptions::default()
            },
            ..OffsetParams::default()
        };
        assert_eq!(given.solver(), LinearSolver::Cholesky);
    }

    #[test]
    fn parses_distances() {
        assert_eq!(Distance::parse("2%"), Ok(Distance::Relative(0.02)));
        assert_eq!(Distance::parse("-0.5"), Ok(Distance::Absolute(-0.5)));
        assert_eq!(Distance::parse(" -1.5 % "), Ok(Distance::Relative(-0.015)));
        assert!(Distance::parse("abc").is_err());
        assert!(Distance::parse("inf").is_err());
        assert_eq!(Distance::Relative(0.02).absolute(50.0), 1.0);
    }
}
