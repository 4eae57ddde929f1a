//! Cartesian multipole and local (Taylor) expansions of the plain winding-number
//! field, for the dual-tree evaluation in `fmm.rs`.
//!
//! Beyond the near radius the smoothed kernel is the plain one, and the field of
//! a cluster `S` of faces is the double-layer potential
//! `W_S(q) = -sum_f int_f n_f . grad F(x - q) dA`, `F(y) = 1 / (4 pi |y|)`.
//! Expanding `x = p + u` about the cluster centre `p` turns it into a Laplace
//! multipole with moments (multi-index `k`, `1 <= |k| <= 3`)
//!
//! `Q_k = sum_{a: k_a >= 1} sum_f n_{f,a} int_f u^(k - e_a) dA / (k - e_a)!`,
//!
//! so that `W_S(q) = -sum_k Q_k D^k F(p - q)`: a second-order expansion in `u`
//! (the treecode's `far_field.rs` goes to third order). For a
//! target centre `c` and `q = c + t`, the local expansion is
//! `W_S(c + t) = sum_d L_d t^d` with
//!
//! `L_d = (-1)^(|d|+1) / d! * sum_k D^(k+d) F(R) Q_k`, `R = p - c`,
//!
//! and the derivatives of `1/|R|` come from the recurrence of Lindsay and Krasny
//! (J. Comput. Phys. 172, 2001) for `a_g = D^g (1/|R|) / g!`:
//! `|g| |R|^2 a_g = -(2|g| - 1) sum_i R_i a_(g - e_i) - (|g| - 1) sum_i a_(g - 2 e_i)`.
//!
//! Why Cartesian multi-indices and not spherical harmonics: the orders are low
//! (moments to 3, locals to 3), where the Cartesian forms are short and need
//! no complex arithmetic; every operator is a precomputed table of
//! (index, index, coefficient) triples, and M2L's coefficient factors into
//! `(k + d)!` on the derivatives and a scale per local slot, which leaves it
//! an indexed dot product (4% less field time on joint than the triples).

use super::far_field::{Moments, j_slot};
use glam::DVec3;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Highest total degree of a multipole moment `Q_k` (second order in `u`, plus the
/// derivative of the double layer).
pub const MOMENT_DEGREE: usize = 3;

/// Number of moments `Q_k`, `1 <= |k| <= 3`: 3 + 6 + 10.
pub const NUM_MOMENTS: usize = 19;

/// Degree of the local expansions: the truncation errs as `(r_T / |R|)^4`.
/// Degree 2 (value, gradient, Hessian) erred by 2.5e-4 on joint at large target
/// nodes (the batch over all 41,808 barycentres); 3 by 4.4e-5, at the same speed.
pub const LOCAL_DEGREE: usize = 3;

/// Number of local coefficients `L_d`, `|d| <= LOCAL_DEGREE`.
pub const NUM_LOCAL: usize = num_up_to(LOCAL_DEGREE);

/// Highest derivative order of `1/|R|` an M2L needs.
const MAX_DEGREE: usize = MOMENT_DEGREE + LOCAL_DEGREE;

/// Number of multi-indices of degree at most `n` in three dimensions.
const fn num_up_to(n: usize) -> usize {
    (n + 1) * (n + 2) * (n + 3) / 6
}

/// Multipole summary of one source cluster.
#[derive(Clone, Copy, Debug)]
pub struct Multipole {
    /// Expansion centre `p` (area-weighted centroid).
    pub centre: DVec3,
    /// Largest distance from `p` to a point of the cluster.
    pub radius: f64,
    /// `Q_k` for `1 <= |k| <= 3`, in the order of the multi-index table.
    pub q: [f64; NUM_MOMENTS],
}

/// Local expansion coefficients `L_d` about a target centre: `W(c + t) = sum_d L_d t^d`.
pub type Local = [f64; NUM_LOCAL];

/// Precomputed multi-index bookkeeping, shared by every expansion.
struct Tables {
    /// Multi-indices of degree `<= MAX_DEGREE`, sorted by degree.
    #[cfg_attr(not(test), allow(dead_code, reason = "only the tests read it back"))]
    list: Vec<[usize; 3]>,
    /// For slot `g >= 1`: slots of `g - e_i` (or `ZERO`) and `g - 2 e_i` (or `ZERO`),
    /// and the recurrence factors `(2|g| - 1)/|g|`, `(|g| - 1)/|g|`.
    recurrence: Vec<([usize; 3], [usize; 3], f64, f64)>,
    /// M2L: for each local slot `d`, the derivative slot of `k + d` for every
    /// moment slot `k` (the coefficient factors into `g!`, applied to the
    /// derivatives once per M2L, and `m2l_scale[d]`).
    m2l: [[u8; NUM_MOMENTS]; NUM_LOCAL],
    /// M2L: `(-1)^(|d| + 1) / (d! 4 pi)` per local slot `d`.
    m2l_scale: [f64; NUM_LOCAL],
    /// `g!` per derivative slot.
    g_fact: [f64; ZERO + 1],
    /// L2L: `(target slot nu, source slot d, monomial slot d - nu, binomial coefficient)`.
    l2l: Vec<(usize, usize, usize, f64)>,
    /// For monomials `t^g`, `|g| <= LOCAL_DEGREE`, slot >= 1: (slot of `g - e_i`, `i`).
    monomial: Vec<(usize, usize)>,
    /// For each moment `Q_k`: the far-field moments `Q_{a, k - e_a}` it sums.
    far_terms: Vec<Vec<usize>>,
}

/// Index of a slot that always reads as 0 in the derivative array.
const ZERO: usize = num_up_to(MAX_DEGREE);

fn factorial(k: [usize; 3]) -> f64 {
    let f = |n: usize| (1..=n).map(|i| i as f64).product::<f64>();
    f(k[0]) * f(k[1]) * f(k[2])
}

fn degree(k: [usize; 3]) -> usize {
    k[0] + k[1] + k[2]
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut list = Vec::new();
        for n in 0..=MAX_DEGREE {
            // Lexicographic within a degree; any fixed order works.
            for i in (0..=n).rev() {
                for j in (0..=n - i).rev() {
                    list.push([i, j, n - i - j]);
                }
            }
        }
        let slot = |k: [usize; 3]| list.iter().position(|&m| m == k).unwrap_or(ZERO);
        let recurrence = list
            .iter()
            .map(|&g| {
                let n = degree(g) as f64;
                let mut one = [ZERO; 3];
                let mut two = [ZERO; 3];
                for i in 0..3 {
                    let mut h = g;
                    if h[i] >= 1 {
                        h[i] -= 1;
                        one[i] = slot(h);
                        if h[i] >= 1 {
                            h[i] -= 1;
                            two[i] = slot(h);
                        }
                    }
                }
                let (c1, c2) = if n > 0.0 {
                    ((2.0 * n - 1.0) / n, (n - 1.0) / n)
                } else {
                    (0.0, 0.0)
                };
                (one, two, c1, c2)
            })
            .collect();
        // Moments are slots 1..=NUM_MOMENTS of the list (degrees 1..=3).
        let moments: Vec<[usize; 3]> = list[1..=NUM_MOMENTS].to_vec();
        // L_d = (-1)^(|d|+1) / d! sum_k D^(k+d) F Q_k, with D^g F = g! a_g / (4 pi).
        let mut m2l = [[0u8; NUM_MOMENTS]; NUM_LOCAL];
        let mut m2l_scale = [0.0; NUM_LOCAL];
        for (d, (row, scale)) in m2l.iter_mut().zip(&mut m2l_scale).enumerate() {
            let dd = list[d];
            let sign = if degree(dd).is_multiple_of(2) {
                -1.0
            } else {
                1.0
            };
            *scale = sign / (factorial(dd) * 4.0 * PI);
            for (slot_of, &k) in row.iter_mut().zip(&moments) {
                let g = [k[0] + dd[0], k[1] + dd[1], k[2] + dd[2]];
                // At most ZERO = 84 slots: they fit a byte.
                *slot_of = slot(g) as u8;
            }
        }
        let mut g_fact = [0.0; ZERO + 1];
        for (f, g) in g_fact.iter_mut().zip(&list) {
            *f = factorial(*g);
        }
        let mut l2l = Vec::new();
        for nu in 0..NUM_LOCAL {
            for d in 0..NUM_LOCAL {
                let (a, b) = (list[nu], list[d]);
                if (0..3).all(|i| b[i] >= a[i]) {
                    let mu = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    let binom = factorial(b) / (factorial(a) * factorial(mu));
                    l2l.push((nu, d, slot(mu), binom));
                }
            }
        }
        let monomial = (0..NUM_LOCAL)
            .map(|g| {
                let k = list[g];
                match (0..3).find(|&i| k[i] > 0) {
                    Some(i) => {
                        let mut h = k;
                        h[i] -= 1;
                        (slot(h), i)
                    }
                    None => (0, 0),
                }
            })
            .collect();
        // Each moment Q_k sums n_a u^(k - e_a) over the axes with k_a > 0.
        let far_terms = list[1..=NUM_MOMENTS]
            .iter()
            .map(|&k| {
                (0..3)
                    .filter(|&ax| k[ax] > 0)
                    .map(|ax| {
                        let mut j = k;
                        j[ax] -= 1;
                        3 * j_slot(j) + ax
                    })
                    .collect()
            })
            .collect();
        Tables {
            list,
            recurrence,
            m2l,
            m2l_scale,
            g_fact,
            l2l,
            monomial,
            far_terms,
        }
    })
}

/// `a_g = D^g (1/|r|) / g!` for every `|g| <= MAX_DEGREE`, plus a trailing 0 slot.
#[inline]
fn derivatives(r: DVec3) -> [f64; ZERO + 1] {
    let t = tables();
    let mut a = [0.0; ZERO + 1];
    let inv_r2 = 1.0 / r.length_squared();
    a[0] = inv_r2.sqrt();
    let rv = [r.x, r.y, r.z];
    for (g, &(one, two, c1, c2)) in t.recurrence.iter().enumerate().skip(1) {
        let s1 = rv[0] * a[one[0]] + rv[1] * a[one[1]] + rv[2] * a[one[2]];
        let s2 = a[two[0]] + a[two[1]] + a[two[2]];
        a[g] = -inv_r2 * (c1 * s1 + c2 * s2);
    }
    a
}

/// The multipole about `centre` of a cluster whose far-field moments about the
/// same centre are `far` (see [`Moments`]): `Q_k = sum_a Q_{a, k - e_a}`, the
/// sums the tests' face-by-face reference takes, read off in O(1). `radius` bounds the
/// distance from `centre` to the cluster (the M2L acceptance uses it).
pub fn multipole_from_moments(centre: DVec3, radius: f64, far: &Moments) -> Multipole {
    let t = tables();
    let mut q = [0.0; NUM_MOMENTS];
    for (qm, terms) in q.iter_mut().zip(&t.far_terms) {
        *qm = terms.iter().map(|&i| far[i]).sum();
    }
    Multipole { centre, radius, q }
}

/// Adds the local expansion about `c` of the field of `m` to `local` (M2L).
#[inline]
pub fn add_local(m: &Multipole, c: DVec3, local: &mut Local) {
    let t = tables();
    let a = derivatives(m.centre - c);
    let d: [f64; ZERO + 1] = std::array::from_fn(|g| a[g] * t.g_fact[g]);
    for ((l, slots), scale) in local.iter_mut().zip(&t.m2l).zip(&t.m2l_scale) {
        let mut s = 0.0;
        for (&g, q) in slots.iter().zip(&m.q) {
            s += d[g as usize] * q;
        }
        *l += scale * s;
    }
}

/// Powers `t^g` for `|g| <= LOCAL_DEGREE`.
#[inline]
fn monomials(t: DVec3) -> Local {
    let tv = [t.x, t.y, t.z];
    let mut m = [1.0; NUM_LOCAL];
    for (g, &(parent, i)) in tables().monomial.iter().enumerate().skip(1) {
        m[g] = m[parent] * tv[i];
    }
    m
}

/// Re-centres a local expansion from `c` to `c + s` and adds it to `child` (L2L, exact).
#[inline]
pub fn shift_local(parent: &Local, s: DVec3, child: &mut Local) {
    let m = monomials(s);
    for &(nu, d, mu, binom) in &tables().l2l {
        child[nu] += binom * parent[d] * m[mu];
    }
}

/// Evaluates a local expansion at offset `t` from its centre (L2P).
#[inline]
pub fn evaluate_local(local: &Local, t: DVec3) -> f64 {
    local.iter().zip(monomials(t)).map(|(l, m)| l * m).sum()
}

/// The field of `m` at `q` straight from the multipole (M2P), for tests.
#[cfg(test)]
pub fn evaluate_multipole(m: &Multipole, q: DVec3) -> f64 {
    let mut local = [0.0; NUM_LOCAL];
    add_local(m, q, &mut local);
    local[0]
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::field::solid_angle;

    /// A curved patch of triangles (part of a bumpy sheet) around the origin.
    pub(in crate::field) fn patch() -> Vec<([DVec3; 3], DVec3, f64)> {
        let height = |x: f64, y: f64| 0.3 * (3.0 * x).sin() * (2.0 * y).cos();
        let p = |i: i32, j: i32| {
            let (x, y) = (i as f64 * 0.05, j as f64 * 0.05);
            DVec3::new(x, y, height(x, y))
        };
        let mut out = Vec::new();
        for i in -3..3 {
            for j in -3..3 {
                for v in [
                    [p(i, j), p(i + 1, j), p(i + 1, j + 1)],
                    [p(i, j), p(i + 1, j + 1), p(i, j + 1)],
                ] {
                    let c = (v[1] - v[0]).cross(v[2] - v[0]);
                    out.push((v, c.normalize(), 0.5 * c.length()));
                }
            }
        }
        out
    }

    /// The multipole of triangles `(corners, unit normal, area)` about their
    /// area-weighted centroid, face by face with the exact triangle moments
    /// `int u^b / b! dA`, `|b| <= 2`: the reference for [`multipole_from_moments`].
    fn multipole<'a>(
        faces: impl Iterator<Item = (&'a [DVec3; 3], DVec3, f64)> + Clone,
    ) -> Multipole {
        let t = tables();
        let area: f64 = faces.clone().map(|(_, _, a)| a).sum();
        let centre = faces
            .clone()
            .map(|(v, _, a)| a * (v[0] + v[1] + v[2]) / 3.0)
            .sum::<DVec3>()
            / area;
        let mut q = [0.0; NUM_MOMENTS];
        let mut radius: f64 = 0.0;
        for (v, n, a) in faces {
            let d = v.map(|p| p - centre);
            radius = d.iter().fold(radius, |r, x| r.max(x.length()));
            let s = d[0] + d[1] + d[2];
            // int_f u_i u_j dA = A/12 (sum_k d_ki d_kj + s_i s_j); u^b / b! halves i = j.
            let moment = |b: [usize; 3]| -> f64 {
                let axes: Vec<usize> = (0..3).flat_map(|i| std::iter::repeat_n(i, b[i])).collect();
                match axes.as_slice() {
                    [] => a,
                    [i] => a * s[*i] / 3.0,
                    [i, j] => {
                        let fact = if i == j { 0.5 } else { 1.0 };
                        let dd: f64 = d.iter().map(|x| x[*i] * x[*j]).sum();
                        fact * a / 12.0 * (dd + s[*i] * s[*j])
                    }
                    _ => unreachable!("moments are of degree <= 3"),
                }
            };
            for (qm, k) in q.iter_mut().zip(&t.list[1..=NUM_MOMENTS]) {
                for ax in (0..3).filter(|&ax| k[ax] > 0) {
                    let mut b = *k;
                    b[ax] -= 1;
                    *qm += n[ax] * moment(b);
                }
            }
        }
        Multipole { centre, radius, q }
    }

    pub(in crate::field) fn direct(faces: &[([DVec3; 3], DVec3, f64)], q: DVec3) -> f64 {
        faces.iter().map(|(v, _, _)| solid_angle(v, q)).sum::<f64>() / (4.0 * PI)
    }

    /// The size of a cluster's field at distance `d`, `area / (4 pi d^2)`: errors are
    /// measured against it, since the field itself may cancel to nearly 0.
    fn scale(faces: &[([DVec3; 3], DVec3, f64)], d: f64) -> f64 {
        faces.iter().map(|f| f.2).sum::<f64>() / (4.0 * PI * d * d)
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let r = DVec3::new(0.7, -0.4, 0.5);
        let a = derivatives(r);
        let t = tables();
        let h = 1e-4;
        // a_(g + e_i) (g_i + 1) = d/dr_i a_g.
        for (g, k) in t.list.iter().enumerate().take(num_up_to(MAX_DEGREE - 1)) {
            for i in 0..3 {
                let mut e = DVec3::ZERO;
                e[i] = h;
                let fd = (derivatives(r + e)[g] - derivatives(r - e)[g]) / (2.0 * h);
                let mut up = *k;
                up[i] += 1;
                let slot = t.list.iter().position(|&m| m == up).unwrap();
                let exact = a[slot] * up[i] as f64;
                assert!(
                    (fd - exact).abs() <= 1e-6 * exact.abs().max(1.0),
                    "g = {k:?}, i = {i}: {fd} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn multipole_from_far_field_moments_matches_the_face_sums() {
        let faces = patch();
        let m = multipole(faces.iter().map(|(v, n, a)| (v, *n, *a)));
        let far = super::super::far_field::face_moments(
            faces.iter().map(|(v, n, a)| (v, *n, *a)),
            m.centre,
        );
        let from = multipole_from_moments(m.centre, m.radius, &far);
        let size = m.q.iter().fold(0.0f64, |s, q| s.max(q.abs()));
        for (k, (a, b)) in m.q.iter().zip(&from.q).enumerate() {
            assert!((a - b).abs() <= 1e-13 * size, "Q_{k}: {a} vs {b}");
        }
    }

    #[test]
    fn multipole_matches_direct_summation() {
        let faces = patch();
        let m = multipole(faces.iter().map(|(v, n, a)| (v, *n, *a)));
        // Second order in u: relative to the field's size the error falls at
        // least as (radius / distance)^3; measured 9.6e-3, 5.9e-4, 3.6e-5, 2.3e-6
        // at 2, 4, 8, 16 radii.
        for (dist, tol) in [(4.0, 2e-3), (8.0, 1.5e-4), (16.0, 1e-5)] {
            for dir in [DVec3::X, DVec3::new(0.3, -0.5, 0.8).normalize(), DVec3::Z] {
                let q = m.centre + dir * (dist * m.radius);
                let (fast, exact) = (evaluate_multipole(&m, q), direct(&faces, q));
                let err = (fast - exact).abs() / scale(&faces, dist * m.radius);
                assert!(err <= tol, "d = {dist} r: {fast} vs {exact}");
            }
        }
    }

    #[test]
    fn local_expansion_and_shift_match_direct_summation() {
        let faces = patch();
        let m = multipole(faces.iter().map(|(v, n, a)| (v, *n, *a)));
        // Target ball of radius r_t at distance 5 (r_s + r_t) from the cluster.
        let r_t = 0.5 * m.radius;
        let dist = 5.0 * (m.radius + r_t);
        let c = m.centre + DVec3::new(0.2, 0.9, 0.4).normalize() * dist;
        let mut local = [0.0; NUM_LOCAL];
        add_local(&m, c, &mut local);
        let s = DVec3::new(0.3, -0.2, 0.1) * r_t;
        let mut shifted = [0.0; NUM_LOCAL];
        shift_local(&local, s, &mut shifted);
        for t in [
            DVec3::ZERO,
            DVec3::X * r_t,
            DVec3::new(-0.5, 0.5, 0.6) * r_t,
        ] {
            let exact = direct(&faces, c + t);
            let via_local = evaluate_local(&local, t);
            // Polynomial re-centring is exact.
            let via_shift = evaluate_local(&shifted, t - s);
            assert!((via_local - via_shift).abs() <= 1e-12 * exact.abs().max(1e-6));
            // Multipole (order 3 in r_s/R) and local (order 4 in r_t/R)
            // truncation: below (1.5 / 7.5)^3 = 8e-3 of the field's size.
            let err = (via_local - exact).abs() / scale(&faces, dist);
            assert!(err <= 8e-3, "t = {t}: {via_local} vs {exact} ({err:.1e})");
        }
    }
}
