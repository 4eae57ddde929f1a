//! The smoothed winding number of a cluster of faces near the query, as one
//! polynomial per radial derivative (ours): the multipole-to-point step of
//! `far_field.rs` with the Gaussian-smoothed potential in place of `1/|R|`.
//!
//! The smoothed field is the plain one blurred by the Gaussian, so its
//! potential is `psi(r) = erf(r / (sqrt2 sigma)) / r` instead of `1 / r`, and
//! a cluster's field is `W(q) = -1/(4 pi) sum_{a, j} Q_{a j} D^(j + e_a) psi(R)`
//! with the moments `Q` of `far_field.rs` (`R = p - q`, `p` the centre).
//! Every derivative of a radial function is a sum over the radial
//! derivatives `f_m = ((1/r) d/dr)^m psi` with polynomial weights,
//! `D^k psi = sum_m f_m(|R|) H_{k m}(R)`, by `d_i [f_m H] = f_(m+1) R_i H + f_m d_i H`.
//! Summing the moments into those weights once per cluster leaves, per
//! query, the monomials of `R` up to degree 5, five polynomials `S_m` and
//! five radial derivatives: `W(q) = sum_m f_m(|R|) S_m(R)`.
//!
//! Why: `psi` is smooth at the scale of sigma, with no singularity at
//! `R = 0`, so the expansion holds wherever the cluster is small against
//! sigma or far against its own size, inside the near radius too, where
//! every face used to be integrated one by one. A finely tessellated fillet
//! (edges of a tenth of sigma) put a thousand faces inside a query's near
//! radius; the expansion takes them in tens of clusters. For `1 / r` the
//! `f_m` are `(-1)^m (2m - 1)!! / r^(2m + 1)` and this is `far_field.rs`'s
//! expansion, which a test checks.
//!
//! The spatial gradient is `dW/dq = -int G3(q - x) n dA` (paper A5), whose
//! expansion in the same moments is
//! `-G3(y) sum_{a, j} e_a Q_{a j} prod_b He_(j_b)(y_b / sigma) / sigma^(j_b)`,
//! `y = q - p`, with the Hermite polynomials `He` of the Gaussian's
//! derivatives. It is only good for clusters small against sigma: a
//! Gaussian is not a polynomial over a cluster a sigma wide.

use super::far_field::{Expansion, FAR_ORDER, Moments, dot, mul, multi_indices, offsets, raise};
use glam::DVec3;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Radial derivatives `f_1..f_5` the expansion of order [`FAR_ORDER`] uses.
const NUM_M: usize = FAR_ORDER + 1;

/// `(first monomial, number of monomials)` of `S_m`, `m = 1..=5`, among the
/// monomials of `R` ordered by degree (1, then x y z, then xx xy ...): `S_m`
/// has the degrees `2m - |k|` for `m <= |k| <= min(2m, 5)`.
const S_RANGES: [(usize, usize); NUM_M] = [(0, 4), (0, 10), (1, 19), (10, 25), (35, 21)];

/// Offsets of each `S_m` in [`SmoothedFarField::coef`].
const S_OFFSETS: [usize; NUM_M] = [0, 4, 14, 33, 58];

/// Number of coefficients of one cluster.
const NUM_COEF: usize = 79;

/// Monomials of `R` of degree 0 to 5.
const NUM_MONO: usize = 56;

/// Extent of the radial table in `s = r^2 / sigma^2`: beyond 8 sigma `psi`
/// differs from `1 / r` by `erfc(8 / sqrt2) = 1.2e-15` of it.
const S_MAX: f64 = 64.0;

/// Table intervals over `0..S_MAX`. Cubic Hermite on steps of 1/16 in `s`
/// errs below 1e-9 (tested), three orders under the expansion's truncation.
const STEPS: usize = 1024;

/// `f_1..f_6` at `s = i S_MAX / STEPS` (sigma 1): `f_m` with its derivative
/// `d f_m / ds = f_(m + 1) / 2` for cubic Hermite interpolation.
fn radial_table() -> &'static [[f64; NUM_M + 1]] {
    static TABLE: OnceLock<Vec<[f64; NUM_M + 1]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=STEPS + 1)
            .map(|i| {
                let f = radial_derivatives(i as f64 * S_MAX / STEPS as f64);
                std::array::from_fn(|m| f[m + 1])
            })
            .collect()
    })
}

/// `f_m(r)`, `m = 0..=6`, for sigma 1 at `s = r^2`, to about 1e-14: the
/// power series in `s` below `s = 8`, where its terms stay below 11 times
/// the result, and Ewald's recurrence for the `erfc` part above, where the
/// two parts no longer cancel.
pub(super) fn radial_derivatives(s: f64) -> [f64; NUM_M + 2] {
    let root_2_pi = (2.0 / PI).sqrt();
    let mut f = [0.0; NUM_M + 2];
    if s <= 8.0 {
        // psi = sqrt(2/pi) sum_n (-1)^n (s/2)^n / (n! (2n + 1)), and
        // (1/r) d/dr = 2 d/ds.
        for (m, fm) in f.iter_mut().enumerate() {
            let mut p = 0.5f64.powi(m as i32);
            let mut sum = 0.0;
            for n in m..m + 80 {
                let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
                sum += sign * p / (2 * n + 1) as f64;
                p *= 0.5 * s / (n + 1 - m) as f64;
            }
            *fm = 2f64.powi(m as i32) * root_2_pi * sum;
        }
    } else {
        // f_m = (-1)^m ((2m - 1)!! / r^(2m + 1) - B_m), B_0 = erfc(r / sqrt2) / r,
        // B_m = ((2m - 1) B_(m-1) + sqrt(2/pi) e^(-s/2)) / s.
        let r = s.sqrt();
        let gauss = root_2_pi * (-0.5 * s).exp();
        let mut b = libm::erfc(r / 2f64.sqrt()) / r;
        let mut plain = 1.0 / r;
        for (m, fm) in f.iter_mut().enumerate() {
            if m > 0 {
                let odd = (2 * m - 1) as f64;
                b = (odd * b + gauss) / s;
                plain *= odd / s;
            }
            let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
            *fm = sign * (plain - b);
        }
    }
    f
}

/// `f_1..f_5` at `s = r^2 / sigma^2` (sigma 1): the table below `S_MAX`,
/// the plain potential's `(-1)^m (2m - 1)!! / r^(2m + 1)` beyond.
#[inline(always)]
fn radial_at(table: &[[f64; NUM_M + 1]], s: f64) -> [f64; NUM_M] {
    let x = s * (STEPS as f64 / S_MAX);
    if x < STEPS as f64 {
        let i = x as usize;
        let t = x - i as f64;
        let h = 0.5 * S_MAX / STEPS as f64;
        let (a, b) = (&table[i], &table[i + 1]);
        std::array::from_fn(|m| {
            let (f0, f1, d0, d1) = (a[m], b[m], h * a[m + 1], h * b[m + 1]);
            let c = 3.0 * (f1 - f0) - 2.0 * d0 - d1;
            let e = 2.0 * (f0 - f1) + d0 + d1;
            f0 + t * (d0 + t * (c + t * e))
        })
    } else {
        let inv = 1.0 / s;
        let mut p = inv.sqrt();
        std::array::from_fn(|m| {
            let odd = (2 * m + 1) as f64;
            p *= odd * inv;
            if m % 2 == 0 { -p } else { p }
        })
    }
}

/// For each moment slot `3 j + a`: the terms of `-1/(4 pi) H_{j + e_a, m}`
/// as `(m - 1, coefficient index, coefficient)`.
fn slot_terms() -> &'static [Vec<(usize, usize, f64)>] {
    static TERMS: OnceLock<Vec<Vec<(usize, usize, f64)>>> = OnceLock::new();
    TERMS.get_or_init(|| {
        type Terms = HashMap<(usize, [usize; 3]), f64>;
        let mono: Vec<[usize; 3]> = (0..=FAR_ORDER + 1).flat_map(multi_indices).collect();
        let mono_slot: HashMap<[usize; 3], usize> =
            mono.iter().enumerate().map(|(s, &e)| (e, s)).collect();
        // D^k psi for every |k| <= FAR_ORDER + 1, as terms f_m R^e.
        let mut derivative: HashMap<[usize; 3], Terms> = HashMap::new();
        derivative.insert([0, 0, 0], Terms::from([((0, [0, 0, 0]), 1.0)]));
        for n in 0..=FAR_ORDER {
            for k in multi_indices(n) {
                for i in 0..3 {
                    let mut next = k;
                    next[i] += 1;
                    if derivative.contains_key(&next) {
                        continue;
                    }
                    let mut out = Terms::new();
                    for (&(m, e), &c) in &derivative[&k] {
                        let mut up = e;
                        up[i] += 1;
                        *out.entry((m + 1, up)).or_insert(0.0) += c;
                        if e[i] > 0 {
                            let mut down = e;
                            down[i] -= 1;
                            *out.entry((m, down)).or_insert(0.0) += c * e[i] as f64;
                        }
                    }
                    derivative.insert(next, out);
                }
            }
        }
        let scale = -1.0 / (4.0 * PI);
        let j_list: Vec<[usize; 3]> = (0..=FAR_ORDER).flat_map(multi_indices).collect();
        let mut slots = Vec::with_capacity(3 * j_list.len());
        for j in &j_list {
            for a in 0..3 {
                let mut k = *j;
                k[a] += 1;
                let mut terms: Vec<(usize, usize, f64)> = derivative[&k]
                    .iter()
                    .filter(|(_, c)| **c != 0.0)
                    .map(|(&(m, e), &c)| {
                        let (first, len) = S_RANGES[m - 1];
                        let at = mono_slot[&e] - first;
                        debug_assert!(at < len, "monomial {e:?} outside S_{m}");
                        (m - 1, S_OFFSETS[m - 1] + at, c * scale)
                    })
                    .collect();
                terms.sort_by_key(|t| t.1);
                slots.push(terms);
            }
        }
        slots
    })
}

/// The smoothed field of one cluster: `W(q) = sum_m f_m(|p - q|) S_m(p - q)`.
#[derive(Clone, Copy, Debug)]
pub struct SmoothedFarField {
    /// Expansion centre `p`.
    pub centre: DVec3,
    /// `1 / sigma^2`, to read the radial table.
    inv_sigma2: f64,
    /// Coefficients of `S_1..S_5` on their monomials, each scaled by
    /// `sigma^-(2m + 1)` so the table's sigma-1 values apply.
    coef: [f64; NUM_COEF],
    /// `1 / sigma`.
    inv_sigma: f64,
    /// The moments `Q_{a j}` over `sigma^|j|`, for the gradient.
    moments: Moments,
}

/// The multi-indices `j` of the moment slots, in their order.
fn j_list() -> &'static [[usize; 3]] {
    static LIST: OnceLock<Vec<[usize; 3]>> = OnceLock::new();
    LIST.get_or_init(|| (0..=FAR_ORDER).flat_map(multi_indices).collect())
}

/// `(2 pi)^(-3/2)`.
const INV_2PI_3_2: f64 = 0.063_493_635_934_240_97;

impl SmoothedFarField {
    /// The expansion of a cluster with moments `q` about `centre` for
    /// smoothing width `sigma`.
    pub fn new(centre: DVec3, q: &Moments, sigma: f64) -> Self {
        let scale: [f64; NUM_M] = std::array::from_fn(|m| sigma.powi(-(2 * m as i32 + 3)));
        let mut coef = [0.0; NUM_COEF];
        for (slot, terms) in slot_terms().iter().enumerate() {
            for &(m, at, c) in terms {
                coef[at] += q[slot] * c * scale[m];
            }
        }
        let mut moments = *q;
        for (s, j) in j_list().iter().enumerate() {
            let scale = sigma.powi(-((j[0] + j[1] + j[2]) as i32));
            for a in 0..3 {
                moments[3 * s + a] *= scale;
            }
        }
        Self {
            centre,
            inv_sigma2: 1.0 / (sigma * sigma),
            coef,
            inv_sigma: 1.0 / sigma,
            moments,
        }
    }

    /// `dW/dq` of the cluster at each of `L` points, for a cluster small
    /// against sigma (see the module doc).
    #[inline(always)]
    pub(super) fn gradients_at<const L: usize>(&self, q: &[DVec3; L]) -> [DVec3; L] {
        let j = j_list();
        std::array::from_fn(|l| {
            let y = (q[l] - self.centre) * self.inv_sigma;
            let he = |x: f64| {
                let x2 = x * x;
                [1.0, x, x2 - 1.0, x * (x2 - 3.0), x2 * (x2 - 6.0) + 3.0]
            };
            let (hx, hy, hz) = (he(y.x), he(y.y), he(y.z));
            let mut sum = DVec3::ZERO;
            for (s, j) in j.iter().enumerate() {
                let h = hx[j[0]] * hy[j[1]] * hz[j[2]];
                let m = &self.moments[3 * s..3 * s + 3];
                sum += DVec3::new(m[0], m[1], m[2]) * h;
            }
            let g3 = INV_2PI_3_2 * self.inv_sigma.powi(3) * (-0.5 * y.length_squared()).exp();
            -g3 * sum
        })
    }

    /// `W` of the cluster at each of `L` points.
    #[inline(always)]
    pub(super) fn values_at<const L: usize>(&self, q: &[DVec3; L]) -> [f64; L] {
        const _: () = assert!(
            FAR_ORDER == 4,
            "values_at() is written out for FAR_ORDER = 4"
        );
        let table = radial_table();
        let r = offsets(self.centre, q);
        let f: [[f64; NUM_M]; L] = std::array::from_fn(|l| {
            let r2 = r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l];
            radial_at(table, r2 * self.inv_sigma2)
        });
        let m2: [[f64; L]; 6] = raise(&r, &r, mul);
        let m3: [[f64; L]; 10] = raise(&m2, &r, mul);
        let m4: [[f64; L]; 15] = raise(&m3, &r, mul);
        let m5: [[f64; L]; 21] = raise(&m4, &r, mul);
        let mut mono = [[1.0; L]; NUM_MONO];
        mono[1..4].copy_from_slice(&r);
        mono[4..10].copy_from_slice(&m2);
        mono[10..20].copy_from_slice(&m3);
        mono[20..35].copy_from_slice(&m4);
        mono[35..56].copy_from_slice(&m5);
        let c = &self.coef;
        let s: [[f64; L]; NUM_M] = [
            dot::<L, 4>(&c[0..4], first(&mono[0..4])),
            dot::<L, 10>(&c[4..14], first(&mono[0..10])),
            dot::<L, 19>(&c[14..33], first(&mono[1..20])),
            dot::<L, 25>(&c[33..58], first(&mono[10..35])),
            dot::<L, 21>(&c[58..79], first(&mono[35..56])),
        ];
        std::array::from_fn(|l| (0..NUM_M).map(|m| f[l][m] * s[m][l]).sum())
    }
}

impl Expansion for SmoothedFarField {
    #[inline(always)]
    fn values_at<const L: usize>(&self, q: &[DVec3; L]) -> [f64; L] {
        SmoothedFarField::values_at(self, q)
    }
}

/// `m` as an array of its length (the callers' ranges have that length).
#[inline(always)]
fn first<T, const N: usize>(m: &[T]) -> &[T; N] {
    m.try_into()
        .unwrap_or_else(|_| unreachable!("a range of the monomials has its S_m's length"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::far_field::tests::grid_patch;
    use crate::field::far_field::{FarField, face_moments};
    use crate::field::{AngularRule, Kernel, TriangleFrame, triangle_integrals};

    /// The radial derivatives: each is twice the `s`-derivative of the one
    /// before it (central differences), the series and the recurrence
    /// agree where they meet, and the table matches the exact values
    /// between its nodes.
    #[test]
    fn radial_derivatives_are_consistent_and_tabulated() {
        for s in [0.3f64, 1.7, 5.0, 7.9, 8.1, 12.0, 30.0, 60.0] {
            let h = 1e-4f64;
            let (lo, hi) = (
                radial_derivatives((s - h).max(0.0)),
                radial_derivatives(s + h),
            );
            let f = radial_derivatives(s);
            for m in 0..6 {
                let slope = 2.0 * (hi[m] - lo[m]) / ((s + h) - (s - h).max(0.0));
                assert!(
                    (slope - f[m + 1]).abs() <= 1e-6 * (1.0 + f[m + 1].abs()),
                    "s {s}, m {m}: 2 df/ds {slope} against f_(m+1) {}",
                    f[m + 1]
                );
            }
        }
        // At 0: f_m(0) = sqrt(2/pi) (-1)^m / (2m + 1), from the series' first term.
        let at_zero = radial_derivatives(0.0);
        for (m, f) in at_zero.iter().enumerate() {
            let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
            let exact = (2.0 / PI).sqrt() * sign / (2 * m + 1) as f64;
            assert!((f - exact).abs() < 1e-15, "m {m}: {f} against {exact}");
        }
        let (below, above) = (radial_derivatives(8.0), radial_derivatives(8.0 + 1e-12));
        for m in 0..7 {
            assert!(
                (below[m] - above[m]).abs() <= 1e-12 * below[m].abs().max(1e-3),
                "m {m}: series {} against recurrence {}",
                below[m],
                above[m]
            );
        }
        let table = radial_table();
        for i in 0..4000 {
            let s = i as f64 * 0.01713;
            let exact = radial_derivatives(s);
            let got = radial_at(table, s);
            for m in 0..NUM_M {
                assert!(
                    (got[m] - exact[m + 1]).abs() <= 1e-9,
                    "s {s}, m {}: {} against {}",
                    m + 1,
                    got[m],
                    exact[m + 1]
                );
            }
        }
    }

    /// A bumpy patch of `n x n` squares of side `h` around the origin.
    fn patch(n: i32, h: f64) -> Vec<([DVec3; 3], DVec3, f64)> {
        let size = h * n as f64;
        grid_patch(n, h, |x, y| 0.2 * size * (x / size * 3.0).sin() * y / size)
    }

    /// Far from the cluster the smoothed expansion is the plain one of
    /// `far_field.rs` (the potentials differ by `erfc(8 / sqrt2)` there).
    #[test]
    fn far_away_it_is_the_plain_expansion() {
        let faces = patch(6, 0.05);
        let centre = DVec3::new(0.01, -0.02, 0.0);
        let q = face_moments(faces.iter().map(|(v, n, a)| (v, *n, *a)), centre);
        let sigma = 0.02;
        let smooth = SmoothedFarField::new(centre, &q, sigma);
        let plain = FarField::new(centre, &q, f64::INFINITY, 1.0);
        for (dist, dir) in [
            (0.2, DVec3::new(0.3, -0.4, 0.86)),
            (1.5, DVec3::new(-1.0, 0.2, 0.1)),
        ] {
            let p = centre - dir.normalize() * dist;
            let (a, b) = (smooth.value(p), plain.value(p));
            assert!(
                (a - b).abs() <= 1e-12 + 1e-9 * b.abs(),
                "at {dist}: {a} against {b}"
            );
        }
    }

    /// A cluster small against sigma, queried on it, beside it and up to
    /// 4 sigma away: its expansion against the face-by-face smoothed
    /// integrals. The truncation falls as `(radius / sigma)^5` close by.
    #[test]
    fn a_small_cluster_matches_its_faces_anywhere() {
        let sigma = 1.0;
        let kernel = Kernel::new(sigma);
        let rule = AngularRule::new(sigma, 6.0, 8).unwrap_or_else(|| unreachable!());
        let mut worst = [0.0f64; 2];
        let (mut largest, mut errors) = ([0.0f64; 2], [0.0f64; 2]);
        for (k, side) in [0.1, 0.05].into_iter().enumerate() {
            // 4 x 4 squares: a cluster of radius about 2 sqrt2 side.
            let faces = patch(4, side);
            let centre = DVec3::ZERO;
            let q = face_moments(faces.iter().map(|(v, n, a)| (v, *n, *a)), centre);
            let smooth = SmoothedFarField::new(centre, &q, sigma);
            for (i, dir) in [
                DVec3::new(0.0, 0.0, 1.0),
                DVec3::new(1.0, 0.3, 0.2),
                DVec3::new(-0.2, 1.0, -0.5),
            ]
            .into_iter()
            .enumerate()
            {
                for dist in [0.0, 0.3, 1.0, 2.0, 4.0] {
                    let p = DVec3::new(0.003 * i as f64, -0.002, 0.001)
                        + dir.normalize() * dist * sigma;
                    let (mut exact, mut gradient) = (0.0, DVec3::ZERO);
                    for (v, n, _) in &faces {
                        let t = triangle_integrals(
                            &kernel,
                            &rule,
                            &TriangleFrame::new(*v, *n),
                            p,
                            true,
                            None,
                        );
                        exact += t.value;
                        gradient -= *n * t.gauss;
                    }
                    let err: f64 = (smooth.value(p) - exact).abs();
                    worst[k] = worst[k].max(err);
                    let g = smooth.gradients_at(&[p])[0];
                    largest[k] = largest[k].max(gradient.length());
                    errors[k] = errors[k].max((g - gradient).length());
                }
            }
        }
        let worst_gradient = [errors[0] / largest[0], errors[1] / largest[1]];
        // Radius 0.28 sigma, then 0.14 sigma; the reference quadrature errs
        // by about 5e-9. The gradients against the faces' `-n int G3`,
        // relative to the largest: the Gaussian is less polynomial than psi.
        assert!(
            worst_gradient[0] < 1e-3,
            "gradient errors {worst_gradient:?}"
        );
        assert!(
            worst_gradient[1] < worst_gradient[0] / 8.0,
            "gradient errors {worst_gradient:?}"
        );
        assert!(worst[0] < 1e-5, "errors {worst:?}");
        assert!(worst[1] < (worst[0] / 16.0).max(2e-8), "errors {worst:?}");
    }
}
