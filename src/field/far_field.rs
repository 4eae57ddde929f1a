//! The plain winding number of a cluster of faces far from the query, as one
//! polynomial per Taylor order (the treecode's multipole-to-point step).
//!
//! With `R = p - q` (cluster centre `p`, query `q`) and `u = x - p` for the
//! points `x` of the cluster, the winding number is
//! `W(q) = -1/(4 pi) sum_a int n_a d_a(1/|y|)(R + u) dA`, and its Taylor
//! expansion in `u` is
//!
//! `W(q) = -1/(4 pi) sum_{a, j} Q_{a j} D^(j + e_a)(1/|R|)`,
//! `Q_{a j} = sum_f n_{f,a} int_f u^j / j! dA`,  `|j| <= FAR_ORDER`.
//!
//! Every derivative of `1/|R|` is a homogeneous polynomial over a power of
//! `|R|`: `D^k (1/|R|) = P_k(R) / |R|^(2|k| + 1)`, with `P_0 = 1` and
//! `P_(k + e_i) = |R|^2 d_i P_k - (2|k| + 1) R_i P_k`. Summing the moments into
//! those polynomials once per cluster (`C_n = -1/(4 pi) sum Q_{a j} P_(j + e_a)`,
//! `n = |j| + 1`) leaves, per query, the monomials of `R` and one dot product:
//! `W(q) = sum_n C_n(R) / |R|^(2n + 1)`.
//!
//! Why (ours): written as symmetric 3x3 matrices (the paper's A.12 form, and
//! this module's predecessor, to second order), the second-order term alone
//! costs three matrix-vector products per cluster and query; as a polynomial
//! every order costs one multiply-add per monomial. Two more orders then let
//! clusters be accepted closer (see `FieldOptions::beta`), which removes more
//! work than the extra orders add.

use glam::DVec3;
use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Highest power of `u` in the expansion: the truncation errs as
/// `(r_S / |R|)^(FAR_ORDER + 1)` relative to the cluster's contribution. The
/// third order at `beta` 4 erred by 1.6e-4 at the centre of a cut sphere
/// (every cluster's error with the same sign; joint's barycentres in 1.92 s on
/// one core), the fourth at 3.5 errs below 1e-5 there (2.26 s).
pub const FAR_ORDER: usize = 4;

/// Number of multi-indices `j` with `|j| <= FAR_ORDER`.
pub const NUM_FAR_J: usize = num_up_to(FAR_ORDER);

/// The margin `k` of [`FarField::new`]'s order cut.
const ORDER_CUT_MARGIN: f64 = 1.15;

/// Monomials of `R` of degree `1..=FAR_ORDER + 1`.
const NUM_MONO: usize = num_up_to(FAR_ORDER + 1) - 1;

/// Number of multi-indices of degree at most `n` in three dimensions.
const fn num_up_to(n: usize) -> usize {
    (n + 1) * (n + 2) * (n + 3) / 6
}

/// Moments `Q_{a j}` of one cluster about its centre, slot `3 j + a`.
pub type Moments = [f64; 3 * NUM_FAR_J];

/// The far field of one cluster: `W(q) = sum_n C_n(p - q) / |p - q|^(2n + 1)`.
#[derive(Clone, Copy, Debug)]
pub struct FarField {
    /// Expansion centre `p`.
    pub centre: DVec3,
    /// Coefficients of `C_n` on the monomials of degree `n`, all `n` in order.
    coef: [f64; NUM_MONO],
    /// `enough2[p]`: squared distance beyond which order `p` errs no more than
    /// the full order does at the acceptance distance.
    enough2: [f64; FAR_ORDER],
}

struct Tables {
    /// `1 / j!` per slot.
    j_inv_fact: Vec<f64>,
    /// Shift `(u' + s)^j / j! = sum_i u'^i / i! * s^(j - i) / (j - i)!`:
    /// `(j, i, j - i)` slot triples.
    shift: Vec<(usize, usize, usize)>,
    /// For moment slot `3 j + a`: `P_(j + e_a)` as `(monomial slot, coefficient / (-4 pi))`.
    poly: Vec<Vec<(usize, f64)>>,
}

pub(super) fn multi_indices(n: usize) -> impl Iterator<Item = [usize; 3]> {
    (0..=n)
        .rev()
        .flat_map(move |i| (0..=n - i).rev().map(move |j| [i, j, n - i - j]))
}

fn factorial(n: usize) -> f64 {
    (1..=n).map(|i| i as f64).product()
}

type Poly = HashMap<[usize; 3], f64>;

/// `P_(k + e_i)` from `P_k` (degree `n = |k|`).
fn next_derivative(p: &Poly, n: usize, i: usize) -> Poly {
    let mut out = Poly::new();
    for (&e, &c) in p {
        // |R|^2 d_i P.
        if e[i] > 0 {
            let mut d = e;
            d[i] -= 1;
            for ax in 0..3 {
                let mut m = d;
                m[ax] += 2;
                *out.entry(m).or_insert(0.0) += c * e[i] as f64;
            }
        }
        // -(2n + 1) R_i P.
        let mut m = e;
        m[i] += 1;
        *out.entry(m).or_insert(0.0) -= c * (2 * n + 1) as f64;
    }
    out
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let j_list: Vec<[usize; 3]> = (0..=FAR_ORDER).flat_map(multi_indices).collect();
        let j_slot: HashMap<[usize; 3], usize> =
            j_list.iter().enumerate().map(|(s, &j)| (j, s)).collect();
        let j_inv_fact = j_list
            .iter()
            .map(|j| 1.0 / (factorial(j[0]) * factorial(j[1]) * factorial(j[2])))
            .collect();
        let mut shift = Vec::new();
        for (js, j) in j_list.iter().enumerate() {
            for (is, i) in j_list.iter().enumerate() {
                if (0..3).all(|d| i[d] <= j[d]) {
                    let rest = [j[0] - i[0], j[1] - i[1], j[2] - i[2]];
                    shift.push((js, is, j_slot[&rest]));
                }
            }
        }
        let mono: Vec<[usize; 3]> = (1..=FAR_ORDER + 1).flat_map(multi_indices).collect();
        let mono_slot: HashMap<[usize; 3], usize> =
            mono.iter().enumerate().map(|(s, &m)| (m, s)).collect();
        // P_k for every |k| <= FAR_ORDER + 1, by the recurrence.
        let mut derivative: HashMap<[usize; 3], Poly> = HashMap::new();
        derivative.insert([0, 0, 0], Poly::from([([0, 0, 0], 1.0)]));
        for n in 0..=FAR_ORDER {
            for k in multi_indices(n) {
                for i in 0..3 {
                    let mut next = k;
                    next[i] += 1;
                    if !derivative.contains_key(&next) {
                        let p = next_derivative(&derivative[&k], n, i);
                        derivative.insert(next, p);
                    }
                }
            }
        }
        let scale = -1.0 / (4.0 * PI);
        let mut poly = Vec::with_capacity(3 * j_list.len());
        for j in &j_list {
            for a in 0..3 {
                let mut k = *j;
                k[a] += 1;
                let mut terms: Vec<(usize, f64)> = derivative[&k]
                    .iter()
                    .filter(|(_, c)| **c != 0.0)
                    .map(|(m, c)| (mono_slot[m], c * scale))
                    .collect();
                terms.sort_by_key(|t| t.0);
                poly.push(terms);
            }
        }
        Tables {
            j_inv_fact,
            shift,
            poly,
        }
    })
}

/// Moments of triangles `(corners, unit normal, area)` about `centre`.
///
/// The face integrals of `u^j`, `|j| <= 4`, come from a rule exact for degree 4 (Dunavant).
pub fn face_moments<'a>(
    faces: impl Iterator<Item = (&'a [DVec3; 3], DVec3, f64)>,
    centre: DVec3,
) -> Moments {
    let t = tables();
    let rule = super::quadrature::DUNAVANT_6;
    let mut q = [0.0; 3 * NUM_FAR_J];
    let mut powers = [1.0; NUM_FAR_J];
    for (v, n, area) in faces {
        for (b, w) in rule.points.iter().zip(rule.weights) {
            let u = b[0] * v[0] + b[1] * v[1] + b[2] * v[2] - centre;
            monomials_of(u, &mut powers);
            let wa = w * area;
            for (s, (p, inv)) in powers.iter().zip(&t.j_inv_fact).enumerate() {
                let c = wa * p * inv;
                q[3 * s] += c * n.x;
                q[3 * s + 1] += c * n.y;
                q[3 * s + 2] += c * n.z;
            }
        }
    }
    q
}

/// `u^j` for every `|j| <= FAR_ORDER`, in the order of `Tables::j_list`.
fn monomials_of(u: DVec3, out: &mut [f64; NUM_FAR_J]) {
    const _: () = assert!(
        FAR_ORDER == 4,
        "monomials_of() is written out for FAR_ORDER = 4"
    );
    let m1 = [u.x, u.y, u.z];
    let times = |a: &f64, b: &f64| a * b;
    let m2: [f64; 6] = raise(&m1, &m1, times);
    let m3: [f64; 10] = raise(&m2, &m1, times);
    let m4: [f64; 15] = raise(&m3, &m1, times);
    out[0] = 1.0;
    out[1..4].copy_from_slice(&m1);
    out[4..10].copy_from_slice(&m2);
    out[10..20].copy_from_slice(&m3);
    out[20..35].copy_from_slice(&m4);
}

/// Adds the moments `child` (about `from`) to `parent` (about `to`) (M2M).
pub fn shift_moments(child: &Moments, from: DVec3, to: DVec3, parent: &mut Moments) {
    let t = tables();
    let mut s = [1.0; NUM_FAR_J];
    monomials_of(from - to, &mut s);
    for &(j, i, rest) in &t.shift {
        let c = s[rest] * t.j_inv_fact[rest];
        for a in 0..3 {
            parent[3 * j + a] += child[3 * i + a] * c;
        }
    }
}

/// The monomials of degree `n + 1` (in `multi_indices` order) from those of
/// degree `n`: `x` times all of them, `y` times those without `x` (the last
/// `n + 1`), `z` times the last. `T` is one number or one lane per point, and
/// `mul` multiplies two of them.
#[inline(always)]
pub(super) fn raise<T: Copy, const A: usize, const B: usize>(
    prev: &[T; A],
    r: &[T; 3],
    mul: impl Fn(&T, &T) -> T,
) -> [T; B] {
    let mut out = [prev[0]; B];
    let tail = B - A - 1;
    for k in 0..A {
        out[k] = mul(&prev[k], &r[0]);
    }
    for k in 0..tail {
        out[A + k] = mul(&prev[A - tail + k], &r[1]);
    }
    out[B - 1] = mul(&prev[A - 1], &r[2]);
    out
}

impl FarField {
    /// The far field of a cluster with moments `q` about `centre`, whose faces
    /// lie within `radius` of it, for queries farther than `beta * radius`.
    ///
    /// Why the orders are cut by distance: the order-`p` truncation errs as
    /// `(radius / |R|)^(p + 1)`, so beyond `radius * (k beta)^((FAR_ORDER + 1) / (p + 1))`
    /// order `p` is about as accurate as the full order at `beta * radius`, and
    /// many accepted clusters are beyond it for most of a group's points. The
    /// margin `k` = 1.15 covers the orders' different constants (without it a
    /// cut erred by 8 times the budget in the test below); measured on joint
    /// the cut saves 5% at the same error (3.0e-5, with `k` = 1.3), and 1.15
    /// instead of 1.3 another 1.5% (max error over 1,000 barycentres and the
    /// 4,000 points off them 5.7e-5 instead of 4.6e-5; 00007974_5's 5.3e-5
    /// instead of 4.9e-5).
    pub fn new(centre: DVec3, q: &Moments, radius: f64, beta: f64) -> Self {
        let mut enough2 = [0.0; FAR_ORDER];
        for (p, e) in enough2.iter_mut().enumerate() {
            let reach =
                radius * (ORDER_CUT_MARGIN * beta).powf((FAR_ORDER + 1) as f64 / (p + 1) as f64);
            *e = reach * reach;
        }
        let t = tables();
        let mut coef = [0.0; NUM_MONO];
        for (slot, terms) in t.poly.iter().enumerate() {
            for &(m, c) in terms {
                coef[m] += q[slot] * c;
            }
        }
        Self {
            centre,
            coef,
            enough2,
        }
    }
}

/// Points evaluated together by [`Expansion::add_values`] and by the
/// treecode's leaf stage: one SIMD-friendly lane per point.
pub(super) const LANES: usize = 4;

/// A cluster's expansion, evaluated [`LANES`] points at a time.
pub(super) trait Expansion {
    /// `W` of the cluster at each of `L` points.
    fn values_at<const L: usize>(&self, q: &[DVec3; L]) -> [f64; L];

    /// `W` of the cluster at `q`.
    #[cfg(test)]
    fn value(&self, q: DVec3) -> f64 {
        self.values_at(&[q])[0]
    }

    /// Adds `W` of the cluster at each of `points` through `add(index, w)`,
    /// [`LANES`] points at a time, the rest one by one.
    ///
    /// Why: the treecode accepts a cluster for a whole group of points at
    /// once, and point by point neither shares the coefficient loads nor
    /// vectorises.
    #[inline(always)]
    fn add_values(&self, points: &[DVec3], mut add: impl FnMut(usize, f64)) {
        let (blocks, rest) = points.as_chunks::<LANES>();
        for (b, block) in blocks.iter().enumerate() {
            for (l, v) in self.values_at(block).into_iter().enumerate() {
                add(b * LANES + l, v);
            }
        }
        let done = points.len() - rest.len();
        for (i, q) in rest.iter().enumerate() {
            add(done + i, self.values_at(&[*q])[0]);
        }
    }
}

/// `centre - q` of each of `L` points, by axis.
#[inline(always)]
pub(super) fn offsets<const L: usize>(centre: DVec3, q: &[DVec3; L]) -> [[f64; L]; 3] {
    [
        std::array::from_fn(|l| centre.x - q[l].x),
        std::array::from_fn(|l| centre.y - q[l].y),
        std::array::from_fn(|l| centre.z - q[l].z),
    ]
}

impl Expansion for FarField {
    #[inline(always)]
    fn values_at<const L: usize>(&self, q: &[DVec3; L]) -> [f64; L] {
        FarField::values_at(self, q)
    }
}

/// Lane-wise product.
#[inline(always)]
pub(super) fn mul<const L: usize>(a: &[f64; L], b: &[f64; L]) -> [f64; L] {
    std::array::from_fn(|l| a[l] * b[l])
}

/// `sum_k c_k m_k` for each of `L` points.
#[inline(always)]
pub(super) fn dot<const L: usize, const N: usize>(c: &[f64], m: &[[f64; L]; N]) -> [f64; L] {
    let mut s = [0.0; L];
    for k in 0..N {
        for l in 0..L {
            s[l] += c[k] * m[k][l];
        }
    }
    s
}

impl FarField {
    /// `W` of the cluster at each of `L` points, all cut at the order the
    /// nearest of them needs: `sum_n C_n(R) / |R|^(2n + 1)`, as far in `n` as
    /// the distance needs.
    #[inline(always)]
    pub(super) fn values_at<const L: usize>(&self, q: &[DVec3; L]) -> [f64; L] {
        const _: () = assert!(
            FAR_ORDER == 4,
            "values_at() is written out for FAR_ORDER = 4"
        );
        let r = offsets(self.centre, q);
        let r2: [f64; L] =
            std::array::from_fn(|l| r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l]);
        let near2 = r2.iter().copied().fold(f64::INFINITY, f64::min);
        let inv_r2: [f64; L] = std::array::from_fn(|l| 1.0 / r2[l]);
        let scale: [f64; L] = std::array::from_fn(|l| inv_r2[l] * inv_r2[l].sqrt());
        let c = &self.coef;
        let finish = |poly: [f64; L]| -> [f64; L] { std::array::from_fn(|l| poly[l] * scale[l]) };
        let add = |poly: &mut [f64; L], power: &[f64; L], term: [f64; L]| {
            for l in 0..L {
                poly[l] += power[l] * term[l];
            }
        };
        let mut poly = dot(&c[..3], &r);
        if near2 > self.enough2[0] {
            return finish(poly);
        }
        let m2: [[f64; L]; 6] = raise(&r, &r, mul);
        let mut power = inv_r2;
        add(&mut poly, &power, dot(&c[3..9], &m2));
        if near2 > self.enough2[1] {
            return finish(poly);
        }
        let m3: [[f64; L]; 10] = raise(&m2, &r, mul);
        power = mul(&power, &inv_r2);
        add(&mut poly, &power, dot(&c[9..19], &m3));
        if near2 > self.enough2[2] {
            return finish(poly);
        }
        let m4: [[f64; L]; 15] = raise(&m3, &r, mul);
        power = mul(&power, &inv_r2);
        add(&mut poly, &power, dot(&c[19..34], &m4));
        if near2 > self.enough2[3] {
            return finish(poly);
        }
        let m5: [[f64; L]; 21] = raise(&m4, &r, mul);
        power = mul(&power, &inv_r2);
        add(&mut poly, &power, dot(&c[34..55], &m5));
        finish(poly)
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    use crate::field::solid_angle;

    /// A curved patch of triangles (part of a bumpy sheet) around the origin.
    fn patch() -> Vec<([DVec3; 3], DVec3, f64)> {
        grid_patch(6, 0.05, |x, y| 0.3 * (3.0 * x).sin() * (2.0 * y).cos())
    }

    /// `n x n` squares of side `h` (two triangles each) around the origin,
    /// lifted to `height(x, y)`: corners, unit normal, area.
    pub(in crate::field) fn grid_patch(
        n: i32,
        h: f64,
        height: impl Fn(f64, f64) -> f64,
    ) -> Vec<([DVec3; 3], DVec3, f64)> {
        let p = |i: i32, j: i32| {
            let (x, y) = (i as f64 * h, j as f64 * h);
            DVec3::new(x, y, height(x, y))
        };
        let mut out = Vec::new();
        for i in -n / 2..n / 2 {
            for j in -n / 2..n / 2 {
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

    /// The plain winding number of `faces` at `q`, face by face.
    fn direct(faces: &[([DVec3; 3], DVec3, f64)], q: DVec3) -> f64 {
        faces.iter().map(|(v, _, _)| solid_angle(v, q)).sum::<f64>() / (4.0 * PI)
    }

    fn cluster(faces: &[([DVec3; 3], DVec3, f64)], centre: DVec3) -> FarField {
        // An unbounded radius: every order at every distance.
        FarField::new(
            centre,
            &face_moments(faces.iter().map(|(v, n, a)| (v, *n, *a)), centre),
            f64::INFINITY,
            1.0,
        )
    }

    #[test]
    fn error_falls_with_the_order_of_the_expansion() {
        let faces = patch();
        let centre = DVec3::new(0.01, -0.02, 0.0);
        let far = cluster(&faces, centre);
        let dir = DVec3::new(0.3, -0.4, 0.86).normalize();
        let err = |dist: f64| {
            let q = centre - dir * dist;
            (far.value(q) - direct(&faces, q)).abs()
        };
        // Truncation after order 4: the error falls as |R|^-(2 + 5) (the value
        // itself falls as |R|^-2).
        let (e1, e2) = (err(2.0), err(4.0));
        assert!(e1 < 1e-6, "error {e1:e} at distance 2");
        assert!(
            e2 < e1 / 80.0,
            "error {e1:e} -> {e2:e} when the distance doubles"
        );
    }

    /// The test patch's far field cut at `beta` 3.5, the uncut one, and the
    /// error budget: the full order's error at the acceptance distance along `dir`.
    struct Cut {
        faces: Vec<([DVec3; 3], DVec3, f64)>,
        centre: DVec3,
        radius: f64,
        beta: f64,
        cut: FarField,
        full: FarField,
        dir: DVec3,
        budget: f64,
    }

    fn cut_patch() -> Cut {
        let faces = patch();
        let centre = DVec3::new(0.01, -0.02, 0.0);
        let moments = face_moments(faces.iter().map(|(v, n, a)| (v, *n, *a)), centre);
        let radius = faces
            .iter()
            .flat_map(|(v, _, _)| *v)
            .map(|v| (v - centre).length())
            .fold(0.0, f64::max);
        let beta = 3.5;
        let full = cluster(&faces, centre);
        let dir = DVec3::new(0.3, -0.4, 0.86).normalize();
        let q = centre - dir * beta * radius;
        let budget = (full.value(q) - direct(&faces, q)).abs();
        Cut {
            cut: FarField::new(centre, &moments, radius, beta),
            faces,
            centre,
            radius,
            beta,
            full,
            dir,
            budget,
        }
    }

    #[test]
    fn orders_are_cut_only_where_they_err_no_more() {
        let Cut {
            faces,
            centre,
            radius,
            beta,
            cut,
            full,
            dir,
            budget,
        } = cut_patch();
        let at = |dist: f64| centre - dir * dist;
        let mut cuts = 0;
        for k in 0..200 {
            let dist = beta * radius * 1.05f64.powi(k);
            let q = at(dist);
            let err = (cut.value(q) - direct(&faces, q)).abs();
            assert!(
                err <= 2.0 * budget,
                "error {err:e} at {dist}, budget {budget:e}"
            );
            cuts += usize::from(cut.value(q) != full.value(q));
        }
        assert!(
            cuts > 100,
            "orders were cut at only {cuts} of 200 distances"
        );
    }

    #[test]
    fn values_of_a_group_match_the_direct_sum_like_single_values() {
        let Cut {
            faces,
            centre,
            radius,
            beta,
            cut: far,
            budget,
            ..
        } = cut_patch();
        // 11 points: two blocks of four lanes and a remainder of three, at
        // distances that make the lanes of one block need different orders.
        let points: Vec<DVec3> = (0..11)
            .map(|k| {
                let d = DVec3::new(0.3 + 0.1 * k as f64, -0.4, 0.86 - 0.05 * k as f64).normalize();
                centre - d * beta * radius * 1.4f64.powi(k)
            })
            .collect();
        let mut got = vec![0.0; points.len()];
        far.add_values(&points, |i, w| got[i] += w);
        for (q, g) in points.iter().zip(&got) {
            let exact = direct(&faces, *q);
            assert!(
                (g - exact).abs() <= 2.0 * budget,
                "group value {g} vs direct {exact} at {q}, budget {budget:e}"
            );
            assert!(
                (g - far.value(*q)).abs() <= 2.0 * budget,
                "group value {g} vs single value {} at {q}",
                far.value(*q)
            );
        }
    }

    #[test]
    fn shifted_moments_equal_moments_taken_about_the_new_centre() {
        let faces = patch();
        let (a, b) = faces.split_at(faces.len() / 2);
        let (ca, cb, to) = (
            DVec3::new(-0.1, 0.0, 0.01),
            DVec3::new(0.1, 0.05, 0.0),
            DVec3::new(0.02, 0.01, -0.03),
        );
        let moments = |f: &[([DVec3; 3], DVec3, f64)], c: DVec3| {
            face_moments(f.iter().map(|(v, n, s)| (v, *n, *s)), c)
        };
        let mut shifted = [0.0; 3 * NUM_FAR_J];
        shift_moments(&moments(a, ca), ca, to, &mut shifted);
        shift_moments(&moments(b, cb), cb, to, &mut shifted);
        let direct = moments(&faces, to);
        for (s, d) in shifted.iter().zip(&direct) {
            assert!((s - d).abs() <= 1e-15 + 1e-12 * d.abs(), "{s} vs {d}");
        }
    }

    #[test]
    fn far_value_matches_the_solid_angle_sum() {
        let faces = patch();
        let centre = DVec3::new(0.0, 0.0, 0.01);
        let far = cluster(&faces, centre);
        for q in [
            DVec3::new(1.2, 0.3, 0.4),
            DVec3::new(-0.4, -1.1, -0.8),
            DVec3::new(0.1, 0.2, 1.5),
        ] {
            let (f, d) = (far.value(q), direct(&faces, q));
            assert!((f - d).abs() <= 1e-3 * d.abs() + 1e-9, "{f} vs {d} at {q}");
        }
    }
}
