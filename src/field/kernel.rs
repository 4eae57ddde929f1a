//! The Gaussian-smoothed Poisson kernel and its 1D building blocks (paper eq. 11).

use glam::DVec3;
use std::f64::consts::{FRAC_1_SQRT_2, PI};
use std::sync::OnceLock;

/// `1 / sqrt(2 pi)`.
const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// Below `SERIES_RADIUS * sigma` the kernel uses its Taylor series: the closed
/// form `r g(r) - Phi(r)` cancels to `O(r^3)` and loses every digit near 0.
const SERIES_RADIUS: f64 = 1e-2;

/// Kernel functions for one smoothing width `sigma` (model units).
///
/// All functions take distances in the same units as `sigma`.
#[derive(Clone, Copy)]
pub struct Kernel {
    sigma: f64,
    /// `1 / (sqrt(2) sigma)`, the argument scale of `erf`.
    erf_scale: f64,
    /// `g(0) = 1 / (sqrt(2 pi) sigma)`.
    g0: f64,
    /// `1 / (2 sigma^2)`.
    inv_2s2: f64,
    /// `TABLE_STEPS / sigma`: distance to table index.
    to_index: f64,
    /// The `1/2 - Phi` table (see [`half_erfc_table`]).
    table: &'static [[f64; 2]],
}

impl std::fmt::Debug for Kernel {
    // The shared table is an implementation detail, not state worth printing.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Kernel")
            .field("sigma", &self.sigma)
            .finish()
    }
}

/// Table nodes per sigma of the `1/2 - Phi` table.
const TABLE_STEPS: f64 = 64.0;

/// Extent of the table in sigmas; beyond it `1/2 - Phi < 7e-16`.
const TABLE_SIGMAS: usize = 8;

/// `(erfc(u / sqrt2) / 2, its derivative in index units)` at `u = i / TABLE_STEPS`,
/// for cubic Hermite interpolation: it errs by less than 1e-10 (tested), and
/// costs a few multiply-adds where the rational `erfc` costs an `exp` and a
/// division. Why: `1/2 - Phi` is evaluated at every node of the near-field
/// quadrature, tens of times per near triangle.
fn half_erfc_table() -> &'static [[f64; 2]] {
    static TABLE: OnceLock<Vec<[f64; 2]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=TABLE_SIGMAS * TABLE_STEPS as usize + 1)
            .map(|i| {
                let u = i as f64 / TABLE_STEPS;
                let density = INV_SQRT_2PI * (-0.5 * u * u).exp();
                [0.5 * libm::erfc(u * FRAC_1_SQRT_2), -density / TABLE_STEPS]
            })
            .collect()
    })
}

impl Kernel {
    /// Kernel for smoothing width `sigma > 0`.
    pub fn new(sigma: f64) -> Self {
        Self {
            sigma,
            erf_scale: FRAC_1_SQRT_2 / sigma,
            g0: INV_SQRT_2PI / sigma,
            inv_2s2: 0.5 / (sigma * sigma),
            to_index: TABLE_STEPS / sigma,
            table: half_erfc_table(),
        }
    }

    /// The smoothing width.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// 1D Gaussian `g(r) = exp(-r^2 / (2 s^2)) / (sqrt(2 pi) s)`.
    #[inline]
    pub fn g(&self, r: f64) -> f64 {
        self.g0 * (-r * r * self.inv_2s2).exp()
    }

    /// `Phi(r) = erf(r / (sqrt(2) s)) / 2`, odd in `r`.
    ///
    /// Exact `erf` here (once per triangle): the fast `erfc` errs by 1.5e-8 at 0,
    /// which would put a constant bias on every face seen edge-on.
    #[inline]
    pub fn phi(&self, r: f64) -> f64 {
        0.5 * libm::erf(r * self.erf_scale)
    }

    /// `1/2 - Phi(r) = erfc(r / (sqrt(2) s)) / 2` for `r >= 0`, computed without
    /// cancellation (absolute error below 1e-10).
    #[inline(always)]
    pub fn half_erfc(&self, r: f64) -> f64 {
        let x = r * self.to_index;
        // Also false for NaN, which then goes through `fast_erfc`.
        if (0.0..(TABLE_SIGMAS as f64) * TABLE_STEPS).contains(&x) {
            let i = x as usize;
            let t = x - i as f64;
            let ([f0, d0], [f1, d1]) = (self.table[i], self.table[i + 1]);
            let c = 3.0 * (f1 - f0) - 2.0 * d0 - d1;
            let e = 2.0 * (f0 - f1) + d0 + d1;
            f0 + t * (d0 + t * (c + t * e))
        } else {
            0.5 * fast_erfc(r * self.erf_scale)
        }
    }

    /// `exp(-r^2 / (2 s^2))` from `r^2`.
    #[inline]
    pub fn gauss_of_sq(&self, r2: f64) -> f64 {
        (-r2 * self.inv_2s2).exp()
    }

    /// 3D Gaussian `G3(y) = exp(-|y|^2/(2 s^2)) / ((2 pi)^(3/2) s^3)` from `|y|^2`.
    #[inline]
    pub fn g3_of_sq(&self, r2: f64) -> f64 {
        self.g0 * self.g0 * self.g0 * self.gauss_of_sq(r2)
    }

    /// The smoothed Poisson kernel `X(q, x) = (q - x) / (2 pi r^3) (r g(r) - Phi(r))`.
    ///
    /// `W(q) = integral over S of n . X(q, x) dx`; far from `q` it equals the plain
    /// winding-number kernel `(x - q) / (4 pi r^3)`.
    #[inline]
    pub fn x(&self, q: DVec3, x: DVec3) -> DVec3 {
        let d = q - x;
        let r2 = d.length_squared();
        let r = r2.sqrt();
        let s2 = self.sigma * self.sigma;
        // (r g - Phi) / r^3, a smooth even function of r.
        let f = if r < SERIES_RADIUS * self.sigma {
            self.g0 * (-1.0 / (3.0 * s2) + r2 / (10.0 * s2 * s2))
        } else {
            (r * self.g(r) - self.phi(r)) / (r2 * r)
        };
        d * (f / (2.0 * PI))
    }
}

/// `erfc(x)` with relative error below 1.2e-7 for every `x` (Chebyshev fit,
/// Press et al., Numerical Recipes 6.2).
///
/// Why not `libm::erfc`: the near-field quadrature calls this tens of times per
/// triangle, and one `exp` plus a polynomial is about twice as fast; 1.2e-7 is
/// three orders below the field's accuracy target.
#[inline]
pub fn fast_erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * (-z * z + poly).exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// `atan2(y, x)` to within 1e-15 absolute (measured 4.4e-16), inlined (Cephes' rational `atan`
/// after reduction to `|t| <= 0.66`).
///
/// Why: the solid angles of the faces between the near zone and the accepted
/// clusters, one `atan2` each, were a fifth of the batch time with the libm call.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    if den == 0.0 {
        // Both zero (or NaN): defer to the library for its conventions.
        return y.atan2(x);
    }
    let t = num / den;
    // atan(t) = pi/4 + atan((t - 1) / (t + 1)) moves t in (0.66, 1] to |u| < 0.21.
    let (base, u) = if t > 0.66 {
        (FRAC_PI_4, (t - 1.0) / (t + 1.0))
    } else {
        (0.0, t)
    };
    let mut r = base + atan_reduced(u);
    if swap {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    // The sign bit, not `y < 0`, so that -0 gives -pi as in `f64::atan2`.
    if y.is_sign_negative() { -r } else { r }
}

/// `atan(u)` for `|u| <= 0.66`: Cephes' rational approximation, shared by
/// [`fast_atan2`] and [`fast_atan2_lanes`].
#[inline(always)]
fn atan_reduced(u: f64) -> f64 {
    let z = u * u;
    let p = (((-8.750_608_600_031_904e-1 * z - 1.615_753_718_733_365e1) * z
        - 7.500_855_792_314_705e1)
        * z
        - 1.228_866_684_490_136e2)
        * z
        - 6.485_021_904_942_025e1;
    let q = ((((z + 2.485_846_490_142_306e1) * z + 1.650_270_098_316_988e2) * z
        + 4.328_810_604_912_903e2)
        * z
        + 4.853_903_996_359_137e2)
        * z
        + 1.945_506_571_482_614e2;
    u + u * z * p / q
}

/// [`fast_atan2`] for `L` lanes at once, with the same result in every lane
/// (bit for bit: the same operations in the same order, branches turned into
/// selects).
///
/// Why: the treecode's solid angles go four query points at a time, and a
/// branchy scalar `atan2` per lane would keep them from vectorising.
#[inline(always)]
pub fn fast_atan2_lanes<const L: usize>(y: &[f64; L], x: &[f64; L]) -> [f64; L] {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    let mut out = [0.0; L];
    let mut degenerate = false;
    for l in 0..L {
        let (ax, ay) = (x[l].abs(), y[l].abs());
        let swap = ay > ax;
        let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
        degenerate |= den == 0.0;
        let t = num / den;
        let big = t > 0.66;
        let u = if big { (t - 1.0) / (t + 1.0) } else { t };
        let base = if big { FRAC_PI_4 } else { 0.0 };
        let r = base + atan_reduced(u);
        let r = if swap { FRAC_PI_2 - r } else { r };
        let r = if x[l] < 0.0 { PI - r } else { r };
        out[l] = if y[l].is_sign_negative() { -r } else { r };
    }
    if degenerate {
        for l in 0..L {
            let (ax, ay) = (x[l].abs(), y[l].abs());
            if (if ay > ax { ay } else { ax }) == 0.0 {
                out[l] = y[l].atan2(x[l]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_matches_std() {
        let mut worst: f64 = 0.0;
        for i in 0..20_000 {
            let a = i as f64 * 0.000_314_159_3 * 1.0001;
            for r in [1e-300, 1e-3, 1.0, 7.5e5] {
                let (y, x) = (r * a.sin(), r * a.cos());
                for (yy, xx) in [(y, x), (-y, x), (y, -x), (-y, -x)] {
                    worst = worst.max((fast_atan2(yy, xx) - yy.atan2(xx)).abs());
                }
            }
        }
        assert!(worst <= 1e-15, "worst {worst:e}");
        assert_eq!(fast_atan2(0.0, 1.0), 0.0);
        assert!((fast_atan2(0.0, -1.0) - PI).abs() < 1e-15);
        assert!((fast_atan2(1.0, 0.0) - PI / 2.0).abs() < 1e-15);
    }

    #[test]
    fn lane_atan2_is_the_scalar_one_bit_for_bit() {
        let mut ys = Vec::new();
        let mut xs = Vec::new();
        for i in 0..4000 {
            let a = i as f64 * 0.001_713;
            for r in [1e-300, 1e-3, 1.0, 7.5e5] {
                ys.push(r * a.sin());
                xs.push(r * a.cos());
            }
        }
        for (y, x) in [
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (1.0, 0.0),
        ] {
            ys.push(y);
            xs.push(x);
        }
        for (y, x) in ys.chunks_exact(4).zip(xs.chunks_exact(4)) {
            let (y4, x4) = ([y[0], y[1], y[2], y[3]], [x[0], x[1], x[2], x[3]]);
            let lanes = fast_atan2_lanes(&y4, &x4);
            for l in 0..4 {
                let scalar = fast_atan2(y4[l], x4[l]);
                assert_eq!(
                    lanes[l].to_bits(),
                    scalar.to_bits(),
                    "atan2({}, {})",
                    y4[l],
                    x4[l]
                );
            }
        }
    }

    #[test]
    fn fast_erfc_matches_libm() {
        for i in -600..=600 {
            let x = i as f64 * 0.01;
            let exact = libm::erfc(x);
            assert!((fast_erfc(x) - exact).abs() <= 1.3e-7 * exact, "x = {x}");
        }
    }

    #[test]
    fn series_matches_closed_form_at_the_switch() {
        let k = Kernel::new(0.01);
        let q = DVec3::ZERO;
        let dir = DVec3::new(0.3, -0.5, 0.8).normalize();
        let r = SERIES_RADIUS * k.sigma();
        // X is (q - x) times a smooth function of r: compare that function.
        let below = k.x(q, dir * r * 0.999_999) / 0.999_999;
        let above = k.x(q, dir * r * 1.000_001) / 1.000_001;
        assert!((below - above).length() <= 1e-9 * below.length());
    }

    #[test]
    fn far_kernel_is_the_winding_number_kernel() {
        let k = Kernel::new(0.01);
        let q = DVec3::new(0.1, 0.2, 0.3);
        let x = q + DVec3::new(0.05, -0.07, 0.03);
        let d = x - q;
        let gwn = d / (4.0 * PI * d.length().powi(3));
        assert!((k.x(q, x) - gwn).length() <= 1e-12 * gwn.length());
    }

    #[test]
    fn tabulated_half_erfc_matches_libm() {
        let k = Kernel::new(0.003);
        let mut worst: f64 = 0.0;
        for i in 0..=200_000 {
            let r = 9.0 * k.sigma() * i as f64 / 200_000.0;
            let exact = 0.5 * libm::erfc(r / (2f64.sqrt() * k.sigma()));
            worst = worst.max((k.half_erfc(r) - exact).abs());
        }
        assert!(worst <= 1e-10, "worst absolute error {worst:e}");
    }

    #[test]
    fn half_erfc_complements_phi() {
        let k = Kernel::new(0.2);
        for r in [0.0, 0.1, 0.3, 1.0] {
            // phi uses the exact erf, half_erfc the fast one (relative error 1.2e-7).
            assert!((k.phi(r) + k.half_erfc(r) - 0.5).abs() < 1e-7);
        }
    }
}
