//! Distance control (ours): how many steps, of which size, reach a target
//! distance; and the compensating step from a measured distance.
//!
//! One backward step with expected offset `o` asks the field of the new mesh to
//! be `W + o` on the old surface; for a plane (`W = (1 + erf(d / (sqrt2 s)))/2`)
//! that moves the surface by `sqrt(2) s erfinv(2 o)`.

/// Inverse error function on (-1, 1), by Newton's method on `libm::erf`
/// (quadratic convergence from a rational initial guess; exact to ~1e-15).
pub fn erfinv(y: f64) -> f64 {
    if !(y > -1.0 && y < 1.0) {
        return if y == 1.0 {
            f64::INFINITY
        } else if y == -1.0 {
            f64::NEG_INFINITY
        } else {
            f64::NAN
        };
    }
    // Winitzki's approximation as the start (relative error < 2e-3).
    let a = 0.147;
    let ln = (1.0 - y * y).ln();
    let t = 2.0 / (std::f64::consts::PI * a) + ln / 2.0;
    let mut x = y.signum() * ((t * t - ln / a).sqrt() - t).sqrt();
    for _ in 0..6 {
        let err = libm::erf(x) - y;
        let deriv = 2.0 / std::f64::consts::PI.sqrt() * (-x * x).exp();
        x -= err / deriv;
    }
    x
}

/// Distance a plane moves in one step with expected offset `o_hat` (signed).
pub fn plane_step(sigma: f64, o_hat: f64) -> f64 {
    2f64.sqrt() * sigma * erfinv(2.0 * o_hat)
}

/// The expected offset that moves a plane by `distance` (signed) in one step.
pub fn o_hat_for(sigma: f64, distance: f64) -> f64 {
    0.5 * libm::erf(distance / (2f64.sqrt() * sigma))
}

/// The planned sequence of per-step expected offsets (signed: > 0 outward).
///
/// Full steps of `o_hat` (its sign taken from `distance`), then one partial step
/// for the remainder unless it is below 1% of a full step.
pub fn plan_steps(distance: f64, sigma: f64, o_hat: f64) -> Vec<f64> {
    let full = plane_step(sigma, o_hat.abs());
    if distance == 0.0 || full <= 0.0 || !distance.is_finite() {
        return Vec::new();
    }
    let sign = distance.signum();
    let count = (distance.abs() / full).floor() as usize;
    let mut steps = vec![sign * o_hat.abs(); count];
    let rest = distance.abs() - count as f64 * full;
    if rest > 0.01 * full {
        steps.push(sign * o_hat_for(sigma, rest));
    }
    steps
}

/// The compensating step's expected offset for a measured shortfall
/// `target - achieved` (signed), clamped to the step size `o_hat_max`.
pub fn compensation(target: f64, achieved: f64, sigma: f64, o_hat_max: f64) -> f64 {
    o_hat_for(sigma, target - achieved).clamp(-o_hat_max, o_hat_max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfinv_inverts_erf() {
        for i in -99..=99 {
            let y = i as f64 / 100.0;
            assert!((libm::erf(erfinv(y)) - y).abs() < 1e-14, "y = {y}");
        }
        assert_eq!(erfinv(0.0), 0.0);
        assert!(erfinv(1.0).is_infinite() && erfinv(2.0).is_nan());
    }

    #[test]
    fn default_step_moves_a_plane_half_a_sigma() {
        let d = plane_step(1.0, 0.2);
        assert!((d - 0.524_400_5).abs() < 1e-6, "{d}");
        assert!((o_hat_for(0.01, plane_step(0.01, 0.13)) - 0.13).abs() < 1e-14);
    }

    #[test]
    fn steps_add_up_to_the_distance() {
        let (s, o) = (0.005, 0.2);
        for d in [0.02, -0.02, 0.001, 0.0131] {
            let steps = plan_steps(d, s, o);
            let total: f64 = steps.iter().map(|&x| plane_step(s, x)).sum();
            assert!((total - d).abs() < 0.011 * plane_step(s, o), "{d}: {total}");
            assert!(
                steps
                    .iter()
                    .all(|x| x.signum() == d.signum() && x.abs() <= o)
            );
        }
        assert!(plan_steps(0.0, s, o).is_empty());
    }
}
