//! Exact-up-to-1D-quadrature integrals of the smoothed kernel over one triangle.
//!
//! Why not the paper's 6-point rule: the backward scheme queries the field at
//! face barycentres, i.e. closer to the neighbouring triangles than their size,
//! where a fixed rule misses the Gaussian (errors of 1e-3 and more). Instead
//! (ours) the triangle is split into three signed sub-triangles with apex at
//! the projection `p` of the query onto the triangle's plane. In polar
//! coordinates around `p` the radial integrals have closed forms:
//!
//! - value: `W_f = h/(2 pi) sum_e s_e int [Phi(R)/R - Phi(|h|)/|h|] dphi`, with
//!   `R = sqrt(h^2 + rho(phi)^2)` and `h` the signed height of `q` over the plane,
//!   because `d/du (Phi(u)/u) = (u g(u) - Phi(u)) / u^2`;
//! - `int G3 dA` and `int G3 (x - p) dA`, which give the vertex gradients (A1).
//!
//! What remains is an integral over the angle `phi` along each edge. With
//! `Phi = 1/2 - E` its plain-winding-number part sums, over the three edges,
//! to the triangle's solid angle plus `sign(h)/2 - Phi(h)` where the foot is
//! inside (the edges' angles then sum to `2 pi`); so one solid angle replaces
//! six `asin`s and six `atan2`s per triangle, and only the smooth,
//! Gaussian-decaying remainder `int (h/R) E(R) dphi` inside the disc `R < near`
//! is integrated numerically, with Gauss–Legendre in `phi` close to the foot
//! of the edge and in `log |t|` (distance along the edge) further out, where
//! `dphi/dt` is peaked.

use super::kernel::{Kernel, fast_atan2};
use super::quadrature::gauss_legendre;
use glam::DVec3;
use std::f64::consts::{FRAC_PI_3, PI};

/// `sqrt(pi / 2)`.
const SQRT_PI_2: f64 = 1.253_314_137_315_500_3;

/// The integrals of one triangle for one query point.
#[derive(Clone, Copy, Debug, Default)]
pub struct TriangleIntegrals {
    /// Contribution of the triangle to `W(q)`.
    pub value: f64,
    /// `int_f G3(q - x) dx` (zero unless gradients were asked for).
    pub gauss: f64,
    /// `int_f G3(q - x) (x - p) dx`, an in-plane vector (zero unless gradients were asked for).
    pub gauss_moment: DVec3,
    /// Projection of the query onto the triangle's plane.
    pub foot: DVec3,
}

/// A triangle with the edge data its integrals need, computed once per face.
///
/// Why: a near triangle's set-up (edge lengths, directions and the foot's
/// distance to each edge line) cost more than its quadrature nodes, and the
/// field integrates each face for tens of query points.
#[derive(Clone, Copy, Debug)]
pub struct TriangleFrame {
    /// Corners, counter-clockwise about `n`.
    pub v: [DVec3; 3],
    /// Unit normal.
    pub n: DVec3,
    /// Unit direction of edge `i` (from `v[i]` to `v[i + 1]`); zero if the edge has no length.
    dir: [DVec3; 3],
    /// Length of edge `i`.
    len: [f64; 3],
    /// `dir[i] x n`: the in-plane unit normal of edge `i`, pointing out of the triangle.
    side: [DVec3; 3],
}

impl TriangleFrame {
    /// The frame of the triangle with corners `v` (its normal by the
    /// right-hand rule) and its area; `None` for a triangle without a finite,
    /// non-zero area, which contributes nothing to the field.
    pub fn from_corners(v: [DVec3; 3]) -> Option<(Self, f64)> {
        let cross = (v[1] - v[0]).cross(v[2] - v[0]);
        let area = 0.5 * cross.length();
        (area > 0.0 && area.is_finite()).then(|| (Self::new(v, cross / (2.0 * area)), area))
    }

    /// The frame of triangle `v` with unit normal `n`.
    pub fn new(v: [DVec3; 3], n: DVec3) -> Self {
        let mut dir = [DVec3::ZERO; 3];
        let mut len = [0.0; 3];
        let mut side = [DVec3::ZERO; 3];
        for i in 0..3 {
            let e = v[(i + 1) % 3] - v[i];
            len[i] = e.length();
            if len[i] > 0.0 {
                dir[i] = e / len[i];
                side[i] = dir[i].cross(n);
            }
        }
        Self {
            v,
            n,
            dir,
            len,
            side,
        }
    }
}

/// Parameters of the angular quadrature.
#[derive(Clone, Copy, Debug)]
pub struct AngularRule {
    /// Radius beyond which the smoothed kernel equals the plain one (model units).
    pub near: f64,
    /// Gauss–Legendre nodes on [-1, 1] used for each piece of an edge.
    pub nodes: &'static [(f64, f64)],
    /// Nodes for pieces whose every point is farther than `coarse_beyond` from the
    /// query, where the integrands are below `E(3 sigma) = 1.3e-3` and smooth.
    pub coarse: &'static [(f64, f64)],
    /// Distance beyond which `coarse` is used (model units).
    pub coarse_beyond: f64,
}

/// Order of the coarse rule relative to the full one: the pieces that use it
/// contribute at most 1.3e-3 each, and half the nodes keep their error below 1e-7
/// (measured on the gallery in `tests/field_accuracy.rs`).
const COARSE_FROM_SIGMAS: f64 = 3.0;

impl AngularRule {
    /// The rule for smoothing width `sigma`, near radius `near_sigmas * sigma` and
    /// `order` Gauss–Legendre nodes per piece (`None` unless `1 <= order <= 16`).
    pub fn new(sigma: f64, near_sigmas: f64, order: usize) -> Option<Self> {
        Some(Self {
            near: near_sigmas * sigma,
            nodes: gauss_legendre(order)?,
            coarse: gauss_legendre(order.div_ceil(2).max(2).min(order))?,
            coarse_beyond: COARSE_FROM_SIGMAS * sigma,
        })
    }
}

/// Accumulated 1D integrals over the part of one edge inside the disc.
#[derive(Default)]
struct DiscSums {
    /// `int (h / R) E(R) dphi`, with `E = 1/2 - Phi`.
    value: f64,
    /// `int exp(-rho^2 / 2 s^2) dphi`.
    gauss: f64,
    /// `int m(rho) cos(phi) dphi`, `m = s sqrt(pi/2) erfc(rho / sqrt2 s) + rho exp(-rho^2/2s^2)`.
    moment_w: f64,
    /// `int m(rho) sin(phi) dphi`.
    moment_e: f64,
}

impl DiscSums {
    #[inline(always)]
    fn add(&mut self, k: &Kernel, h: f64, d: f64, t: f64, weight: f64, want: Want) {
        let rho2 = d * d + t * t;
        let rho = rho2.sqrt();
        if want.value {
            let r = (h * h + rho2).sqrt();
            self.value += weight * (h / r) * k.half_erfc(r);
        }
        if want.gradient {
            let gauss = k.gauss_of_sq(rho2);
            self.gauss += weight * gauss;
            let m = k.sigma() * SQRT_PI_2 * 2.0 * k.half_erfc(rho) + rho * gauss;
            self.moment_w += weight * m * d / rho;
            self.moment_e += weight * m * t / rho;
        }
    }
}

/// Which parts of [`TriangleIntegrals`] to compute.
#[derive(Clone, Copy, Debug)]
struct Want {
    value: bool,
    gradient: bool,
}

/// Integrals of the triangle `frame` for query `q`.
///
/// `grad` asks for `gauss` and `gauss_moment` as well; they cost two more
/// special-function evaluations per quadrature node. `solid_angle` is the
/// triangle's solid angle at `q` where the caller has it (bit for bit what
/// [`super::solid_angle()`] gives), `None` to compute it here.
pub fn triangle_integrals(
    k: &Kernel,
    rule: &AngularRule,
    frame: &TriangleFrame,
    q: DVec3,
    grad: bool,
    solid_angle: Option<f64>,
) -> TriangleIntegrals {
    triangle_integrals_sharing(k, rule, frame, q, grad, solid_angle, 0)
}

/// [`triangle_integrals`] less the disc remainders of the edges in `cancelled`
/// (bit `i` for edge `i`, from `v[i]` to `v[i + 1]`).
///
/// Why: the remainders of an edge shared by two coplanar triangles of one
/// consistently oriented mesh are equal and opposite (the same foot, height
/// and edge, run the other way round), so a caller that adds up both
/// triangles' integrals may leave them out. It must then integrate both
/// triangles, or neither, wherever the edge meets the near disc: the field
/// does, since a triangle it does not integrate lies wholly beyond the near
/// radius, where the remainder is zero.
#[inline(always)]
pub(super) fn triangle_integrals_sharing(
    k: &Kernel,
    rule: &AngularRule,
    frame: &TriangleFrame,
    q: DVec3,
    grad: bool,
    solid_angle: Option<f64>,
    cancelled: u8,
) -> TriangleIntegrals {
    integrals(
        k,
        rule,
        frame,
        q,
        Want {
            value: true,
            gradient: grad,
        },
        solid_angle,
        cancelled,
    )
}

/// [`triangle_integrals`] without the value: `gauss` and `gauss_moment`
/// only (`value` is 0), for the vertex gradients of the offset engine's
/// Jacobian. Why: the value needs a solid angle per triangle and a third
/// special function per quadrature node, which the gradients do not use;
/// beyond the near radius it returns at once.
pub fn triangle_gradient_integrals(
    k: &Kernel,
    rule: &AngularRule,
    frame: &TriangleFrame,
    q: DVec3,
) -> TriangleIntegrals {
    integrals(
        k,
        rule,
        frame,
        q,
        Want {
            value: false,
            gradient: true,
        },
        None,
        0,
    )
}

#[inline(always)]
fn integrals(
    k: &Kernel,
    rule: &AngularRule,
    frame: &TriangleFrame,
    q: DVec3,
    want: Want,
    solid_angle: Option<f64>,
    cancelled: u8,
) -> TriangleIntegrals {
    let (tri, n) = (&frame.v, frame.n);
    let h = n.dot(q - tri[0]);
    // A query in the triangle's plane up to rounding is in it: there the
    // solid angle of a point on an edge or corner is 0 / 0, and the rounded
    // sign of `h` would pick a quarter or a half of W at random (a closest
    // point on a mesh edge got W = 0 instead of 1/4). Why this size: rounding
    // leaves `h` near 1e-16 of the coordinates, and W moves by at most
    // `|h| / (2.5 sigma)` when it is dropped.
    let h = if h.abs()
        <= PLANE_TOLERANCE * (q.abs().max_element() + (q - tri[0]).abs().max_element())
    {
        0.0
    } else {
        h
    };
    let foot = q - h * n;
    let near2 = rule.near * rule.near;
    // Beyond this in-plane radius R > near, where E(R) and G3 vanish to ~1e-12.
    let disc2 = near2 - h * h;
    // The gradients vanish beyond the disc.
    let want = Want {
        value: want.value,
        gradient: want.gradient && disc2 > 0.0,
    };
    // In the triangle's plane the value is 0 (the plain part is the principal
    // value and every remainder carries the factor h): without gradients
    // nothing is left to integrate. Why: on a CAD part's flat faces most near
    // triangles are coplanar with the query, and their edges' set-up (a
    // bound with a table read each) was a sixth of the near field's time.
    if (!want.value || h == 0.0) && !want.gradient {
        return TriangleIntegrals {
            foot,
            ..TriangleIntegrals::default()
        };
    }
    // Signed angle that each edge subtends at the foot, summed: 2 pi times the
    // winding number of the boundary about the foot (1 inside, 0 outside).
    // Only a foot on an edge's line needs the angles themselves.
    let mut all_inside = true;
    let mut on_edge_line = false;
    // (tu, tv, d, sign) of each edge, for those angles.
    let mut edges = [(0.0, 0.0, 0.0, 0.0); 3];
    let mut remainder = 0.0;
    let mut gauss_remainder = 0.0;
    let mut moment = DVec3::ZERO;
    for i in 0..3 {
        let len = frame.len[i];
        if len == 0.0 {
            continue;
        }
        let eh = frame.dir[i];
        let ru = tri[i] - foot;
        let tu = ru.dot(eh);
        let tv = tu + len;
        let signed_d = ru.dot(frame.side[i]);
        let d = signed_d.abs();
        // The foot lies on this edge's line: its sub-triangle has no area.
        if d <= 1e-14 * len {
            on_edge_line = true;
            continue;
        }
        let s = signed_d.signum();
        all_inside &= s > 0.0;
        edges[i] = (tu, tv, d, s);
        if cancelled & (1 << i) != 0 {
            continue;
        }
        let mut sums = DiscSums::default();
        if disc2 > d * d {
            let tc = (disc2 - d * d).sqrt();
            let lo = tu.max(-tc);
            let hi = tv.min(tc);
            if hi > lo && (want.gradient || value_bound(k, h, d, lo, hi) >= NEGLIGIBLE_REMAINDER) {
                integrate_disc_part(k, rule, h, d, lo, hi, want, &mut sums);
            }
        }
        remainder += s * sums.value;
        if want.gradient {
            gauss_remainder += s * sums.gauss;
            // Plain square roots, not `hypot`: lengths here are far from overflow.
            let rho_u = (d * d + tu * tu).sqrt();
            let rho_v = (d * d + tv * tv).sqrt();
            let (sin_u, sin_v) = (tu / rho_u, tv / rho_v);
            let (cos_u, cos_v) = (d / rho_u, d / rho_v);
            // The unit vector from the foot towards the edge's line.
            let wh = s * frame.side[i];
            let m_inf = k.sigma() * SQRT_PI_2;
            let closed = m_inf * ((sin_v - sin_u) * wh - (cos_v - cos_u) * eh);
            moment += s * (closed - (sums.moment_w * wh + sums.moment_e * eh));
        }
    }
    let winding = if on_edge_line {
        let angle = |&(tu, tv, d, s): &(f64, f64, f64, f64)| {
            if s == 0.0 {
                0.0
            } else {
                s * (fast_atan2(tv, d) - fast_atan2(tu, d))
            }
        };
        edges.iter().map(angle).sum::<f64>() / (2.0 * PI)
    } else if all_inside {
        1.0
    } else {
        0.0
    };
    // The plain kernel's part is the solid angle; the smoothed one differs
    // from it by `E(|h|)` over the foot (where the foot is inside) and by the
    // remainders near the edges. Over the triangle the solid angle is minus
    // h's sign times `2 pi winding` less a deficit that vanishes with h, which
    // keeps its sign right where its determinant rounds to either sign. A
    // query in the plane (h = 0) gets exactly 0, the principal value: the
    // part is odd in h, and the solid angle is 0 there (0 / 0 on the boundary).
    let plain = if h == 0.0 || !want.value {
        0.0
    } else {
        let omega = solid_angle.unwrap_or_else(|| super::solid_angle::solid_angle(tri, q));
        if winding == 0.0 {
            omega / (4.0 * PI)
        } else {
            h.signum() * (0.5 * winding - omega.abs() / (4.0 * PI)) - winding * k.phi(h)
        }
    };
    let value = plain - remainder / (2.0 * PI);
    let scale = if want.gradient {
        k.g(h) / (2.0 * PI)
    } else {
        0.0
    };
    TriangleIntegrals {
        value,
        gauss: (2.0 * PI * winding - gauss_remainder) * scale,
        gauss_moment: moment * scale,
        foot,
    }
}

/// Heights `h` below this share of the query's coordinates (plus its largest
/// coordinate difference to a corner) count as 0: the query is in the
/// triangle's plane.
const PLANE_TOLERANCE: f64 = 1e-13;

/// Largest value remainder of an edge piece that is left out, in units of W.
const NEGLIGIBLE_REMAINDER: f64 = 1e-13;

/// An upper bound on the value remainder `int (h/R) E(R) dphi / (2 pi)`
/// over `t in [lo, hi]`: `|h| E(R_min) / R_min` bounds the integrand and the
/// piece spans less than `pi`. Why: an edge of a triangle coplanar with the
/// query (h = 0, most of a CAD part's flat faces) then needs no quadrature at
/// all. (Tried: the coarse rule on every edge bounded by 1e-3, 3% faster on
/// joint, but on an edge 2 sigma from the foot that rule errs by 2% of the
/// bound, too much of the field's 1e-4 over a query's 20 such edges.)
#[inline]
fn value_bound(k: &Kernel, h: f64, d: f64, lo: f64, hi: f64) -> f64 {
    let t_min = if lo > 0.0 { lo } else { (-hi).max(0.0) };
    let r_min = (h * h + d * d + t_min * t_min).sqrt();
    0.5 * h.abs() * k.half_erfc(r_min) / r_min
}

/// Longest piece of an edge, in `ln |t|`, that one Gauss–Legendre rule
/// covers. Why: where the foot lies a hair from the edge's line (`d` much
/// below sigma), `t` runs from `sqrt(3) d` to the near radius over many
/// decades, and one piece erred by up to 3e-4 of W (face barycentres next to
/// the sharp edges of fandisk and the nut: 1.2e-4 and 2.0e-4 at the default
/// options). Pieces of at most 3 (a factor 20 in `t`) bring the single
/// triangle of `a_foot_next_to_an_edge_line_matches_the_reference` to
/// 1.4e-7, the same as pieces of 1; most edges still take one piece.
const MAX_LOG_SPAN: f64 = 3.0;

/// Integrates the Gaussian-decaying remainder over `t in [lo, hi]` of one edge
/// (`t`: coordinate along the edge from its foot at distance `d`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn integrate_disc_part(
    k: &Kernel,
    rule: &AngularRule,
    h: f64,
    d: f64,
    lo: f64,
    hi: f64,
    want: Want,
    sums: &mut DiscSums,
) {
    // |t| <= a: rho <= 2d, integrate in phi (smooth, sec(phi) <= 2).
    let a = 3f64.sqrt() * d;
    let (p_lo, p_hi) = (lo.max(-a), hi.min(a));
    // Squared distance from the query to the edge's line.
    let base2 = h * h + d * d;
    let coarse2 = rule.coarse_beyond * rule.coarse_beyond;
    let nodes_from = |t_min: f64| {
        if base2 + t_min * t_min >= coarse2 {
            rule.coarse
        } else {
            rule.nodes
        }
    };
    if p_hi > p_lo {
        // An end cut at +-a is at +-pi/3, which saves its arctangent.
        let angle = |t: f64| {
            if t == a {
                FRAC_PI_3
            } else if t == -a {
                -FRAC_PI_3
            } else {
                fast_atan2(t, d)
            }
        };
        let (f0, f1) = (angle(p_lo), angle(p_hi));
        let (mid, half) = (0.5 * (f0 + f1), 0.5 * (f1 - f0));
        let t_min = if p_lo > 0.0 { p_lo } else { (-p_hi).max(0.0) };
        for &(x, wt) in nodes_from(t_min) {
            let phi = mid + half * x;
            sums.add(k, h, d, d * fast_tan(phi), wt * half, want);
        }
    }
    // |t| > a: integrate in u = ln|t|, where dphi = d |t| / (d^2 + t^2) du is smooth.
    for sign in [1.0, -1.0] {
        let (s_lo, s_hi) = if sign > 0.0 {
            (lo.max(a), hi)
        } else {
            ((-hi).max(a), -lo)
        };
        if s_hi <= s_lo {
            continue;
        }
        let span = (s_hi / s_lo).ln();
        let pieces = (span / MAX_LOG_SPAN).ceil().max(1.0);
        let half = 0.5 * span / pieces;
        // Piece p starts at s_lo step^p; its node x is at start e^(half (1 + x)).
        let step = if pieces > 1.0 {
            (2.0 * half).exp()
        } else {
            1.0
        };
        let mut start = s_lo;
        for _ in 0..pieces as usize {
            for &(x, wt) in nodes_from(start) {
                let t = start * (half * (1.0 + x)).exp();
                let jac = d * t / (d * d + t * t);
                sums.add(k, h, d, sign * t, wt * half * jac, want);
            }
            start *= step;
        }
    }
}

/// `tan(x)` for `|x| <= pi/3` to within a few ulp (Cephes' rational `tan`
/// `y + y z P(z) / Q(z)`, `z = y^2`, on `|y| <= pi/4`, and
/// `tan(pi/4 + y) = (1 + tan y) / (1 - tan y)` beyond; tested against `tan`).
///
/// Why: one `tan` per angular node was a twentieth of the near-field time with
/// the libm call; the nodes never leave `|phi| <= pi/3`. Both branches are
/// one fraction `num / den`, so each node costs one division and no branch
/// (the nodes fall on both sides of pi/4 in no order a predictor learns).
#[inline(always)]
fn fast_tan(x: f64) -> f64 {
    use std::f64::consts::FRAC_PI_4;
    let a = x.abs();
    let big = a > FRAC_PI_4;
    let y = if big { a - FRAC_PI_4 } else { a };
    let z = y * y;
    let p = (-1.309_369_391_813_837_8e4 * z + 1.153_516_648_385_874_2e6) * z
        - 1.795_652_519_764_848_8e7;
    let q = (((z + 1.368_129_634_706_929_5e4) * z - 1.320_892_344_402_109_7e6) * z
        + 2.500_838_018_233_579e7)
        * z
        - 5.386_957_559_294_546_3e7;
    // tan y = n / q.
    let n = y * q + y * z * p;
    let (num, den) = if big { (q + n, q - n) } else { (n, q) };
    (num / den).copysign(x)
}

/// `dW/dv` of the three corners of triangle `tri` (unit normal `n`, area `area`)
/// from its integrals `t` (paper A1): `n (lambda_i(p) I0 + grad lambda_i . I1)`.
#[inline]
pub fn corner_gradients(
    tri: &[DVec3; 3],
    n: DVec3,
    area: f64,
    t: &TriangleIntegrals,
) -> [DVec3; 3] {
    let inv2a = 0.5 / area;
    let mut out = [DVec3::ZERO; 3];
    for (i, g) in out.iter_mut().enumerate() {
        let vj = tri[(i + 1) % 3];
        let vk = tri[(i + 2) % 3];
        let lambda = n.dot((vj - t.foot).cross(vk - t.foot)) * inv2a;
        let grad_lambda = n.cross(vk - vj) * inv2a;
        *g = n * (lambda * t.gauss + grad_lambda.dot(t.gauss_moment));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_integrals_are_those_of_the_full_integrals_bit_for_bit() {
        let sigma = 0.01;
        let k = Kernel::new(sigma);
        let rule = AngularRule::new(sigma, 6.0, 4).unwrap_or_else(|| unreachable!());
        let tri = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.03, 0.005, 0.002),
            DVec3::new(0.01, 0.025, -0.004),
        ];
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
        let frame = TriangleFrame::new(tri, n);
        let mut compared = 0;
        for i in 0..40 {
            for j in 0..40 {
                for h in [-0.03, -0.004, 0.0, 0.001, 0.02, 0.07] {
                    let q =
                        DVec3::new(-0.03 + 0.002 * i as f64, -0.03 + 0.002 * j as f64, 0.0) + h * n;
                    let full = triangle_integrals(&k, &rule, &frame, q, true, None);
                    let only = triangle_gradient_integrals(&k, &rule, &frame, q);
                    assert_eq!(only.value, 0.0);
                    assert_eq!(only.gauss.to_bits(), full.gauss.to_bits(), "q = {q}");
                    assert_eq!(only.gauss_moment, full.gauss_moment, "q = {q}");
                    assert_eq!(only.foot, full.foot);
                    compared += usize::from(full.gauss != 0.0);
                }
            }
        }
        // Most queries are near enough for the gradients not to vanish.
        assert!(compared > 4000, "{compared}");
    }

    /// A query whose foot lies a hair from an edge's line sees that edge's
    /// remainder over many decades of `t`: one Gauss–Legendre piece in
    /// `ln |t|` then erred by up to 1e-4 of W (fandisk's and the nut's face
    /// barycentres next to their sharp edges).
    #[test]
    fn a_foot_next_to_an_edge_line_matches_the_reference() {
        use crate::field::{ReferenceOptions, reference_value};
        use crate::mesh::TriMesh;
        let sigma = 0.01;
        let k = Kernel::new(sigma);
        let rule = AngularRule::new(sigma, 5.0, 6).unwrap_or_else(|| unreachable!());
        let tri = [
            DVec3::new(-0.05, 0.0, 0.0),
            DVec3::new(0.05, 0.0, 0.0),
            DVec3::new(0.0, 0.08, 0.0),
        ];
        let mesh = TriMesh::new(tri.to_vec(), vec![[0, 1, 2]]);
        let frame = TriangleFrame::new(tri, DVec3::Z);
        let fine = ReferenceOptions {
            refine: 0.0625,
            max_depth: 16,
        };
        let mut worst: f64 = 0.0;
        for d in [1e-7, 1e-5, -1e-5, 1e-3] {
            for h in [0.002, 0.01, -0.02] {
                for x in [0.0, 0.03] {
                    let q = DVec3::new(x, d, h);
                    let fast = triangle_integrals(&k, &rule, &frame, q, false, None).value;
                    let exact = reference_value(&mesh, sigma, q, fine);
                    worst = worst.max((fast - exact).abs());
                }
            }
        }
        assert!(worst < 2e-6, "max error {worst:.2e}");
    }

    /// `value_bound`, below which an edge's remainder is left out, bounds it.
    #[test]
    fn the_value_bound_bounds_the_remainder() {
        let sigma = 0.01;
        let k = Kernel::new(sigma);
        let rule = AngularRule::new(sigma, 4.25, 16).unwrap_or_else(|| unreachable!());
        let want = Want {
            value: true,
            gradient: false,
        };
        let mut tightest: f64 = 0.0;
        for h in [1e-6, 1e-4, 1e-3, 5e-3, -2e-2] {
            for d in [1e-6, 1e-3, 5e-3, 2e-2] {
                for (lo, hi) in [(-0.04, 0.04), (0.0, 0.01), (-0.03, -0.001), (0.005, 0.04)] {
                    let mut sums = DiscSums::default();
                    integrate_disc_part(&k, &rule, h, d, lo, hi, want, &mut sums);
                    let exact = sums.value / (2.0 * PI);
                    let bound = value_bound(&k, h, d, lo, hi);
                    assert!(
                        exact.abs() <= bound,
                        "h {h} d {d} [{lo}, {hi}]: {exact:e} > {bound:e}"
                    );
                    tightest = tightest.max(exact.abs() / bound);
                }
            }
        }
        // A bound that holds only by being loose would not leave edges out.
        assert!(
            tightest > 0.5,
            "the bound is never within a factor 2: {tightest}"
        );
    }

    #[test]
    fn fast_tan_matches_std() {
        let limit = std::f64::consts::FRAC_PI_3 + 1e-9;
        let mut worst: f64 = 0.0;
        for i in -20_000..=20_000 {
            let x = limit * i as f64 / 20_000.0;
            let exact = x.tan();
            worst = worst.max((fast_tan(x) - exact).abs() / exact.abs().max(1e-300));
        }
        assert!(worst <= 1e-15, "worst relative error {worst:e}");
        assert_eq!(fast_tan(0.0), 0.0);
    }
}
