//! Quadrature rules: Gauss–Legendre on an interval, Dunavant on a triangle.

use std::sync::OnceLock;

/// A symmetric triangle rule: barycentric points and weights summing to 1.
pub struct TriangleRule {
    /// Barycentric coordinates of each point.
    pub points: &'static [[f64; 3]],
    /// Weights, summing to 1 (multiply by the triangle area).
    pub weights: &'static [f64],
}

/// Dunavant's 6-point rule, exact for polynomials of degree 4 (the paper's rule).
pub const DUNAVANT_6: TriangleRule = TriangleRule {
    points: &[
        [
            0.445_948_490_915_965,
            0.445_948_490_915_965,
            0.108_103_018_168_070,
        ],
        [
            0.445_948_490_915_965,
            0.108_103_018_168_070,
            0.445_948_490_915_965,
        ],
        [
            0.108_103_018_168_070,
            0.445_948_490_915_965,
            0.445_948_490_915_965,
        ],
        [
            0.091_576_213_509_771,
            0.091_576_213_509_771,
            0.816_847_572_980_459,
        ],
        [
            0.091_576_213_509_771,
            0.816_847_572_980_459,
            0.091_576_213_509_771,
        ],
        [
            0.816_847_572_980_459,
            0.091_576_213_509_771,
            0.091_576_213_509_771,
        ],
    ],
    weights: &[
        0.223_381_589_678_011,
        0.223_381_589_678_011,
        0.223_381_589_678_011,
        0.109_951_743_655_322,
        0.109_951_743_655_322,
        0.109_951_743_655_322,
    ],
};

/// Dunavant's 7-point rule, exact for polynomials of degree 5.
pub const DUNAVANT_7: TriangleRule = TriangleRule {
    points: &[
        [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
        [
            0.470_142_064_105_115,
            0.470_142_064_105_115,
            0.059_715_871_789_770,
        ],
        [
            0.470_142_064_105_115,
            0.059_715_871_789_770,
            0.470_142_064_105_115,
        ],
        [
            0.059_715_871_789_770,
            0.470_142_064_105_115,
            0.470_142_064_105_115,
        ],
        [
            0.101_286_507_323_456,
            0.101_286_507_323_456,
            0.797_426_985_353_087,
        ],
        [
            0.101_286_507_323_456,
            0.797_426_985_353_087,
            0.101_286_507_323_456,
        ],
        [
            0.797_426_985_353_087,
            0.101_286_507_323_456,
            0.101_286_507_323_456,
        ],
    ],
    weights: &[
        0.225,
        0.132_394_152_788_506,
        0.132_394_152_788_506,
        0.132_394_152_788_506,
        0.125_939_180_544_827,
        0.125_939_180_544_827,
        0.125_939_180_544_827,
    ],
};

/// Largest Gauss–Legendre order kept in the table.
pub const MAX_GAUSS_ORDER: usize = 16;

/// Gauss–Legendre nodes and weights on [-1, 1] for `n` points (1..=16).
///
/// Computed once by Newton's method on the Legendre recurrence, accurate to
/// machine precision; returns `None` for an order outside the table.
pub fn gauss_legendre(n: usize) -> Option<&'static [(f64, f64)]> {
    static TABLE: OnceLock<Vec<Vec<(f64, f64)>>> = OnceLock::new();
    let table = TABLE.get_or_init(|| (0..=MAX_GAUSS_ORDER).map(legendre_rule).collect());
    if n == 0 {
        return None;
    }
    table.get(n).map(|v| v.as_slice())
}

/// Nodes and weights of the `n`-point Gauss–Legendre rule.
fn legendre_rule(n: usize) -> Vec<(f64, f64)> {
    let mut rule = Vec::with_capacity(n);
    for i in 0..n {
        // Chebyshev-like initial guess, then Newton on P_n.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (p, d) = legendre_with_derivative(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let (_, d) = legendre_with_derivative(n, x);
        if d != 0.0 {
            dp = d;
        }
        rule.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    rule
}

/// `(P_n(x), P_n'(x))` by the three-term recurrence.
fn legendre_with_derivative(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    if n == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact integral of x^a y^b over the unit triangle (0,0),(1,0),(0,1), normalised by its area.
    fn monomial_mean(a: i32, b: i32) -> f64 {
        let fact = |n: i32| (1..=n).map(f64::from).product::<f64>();
        2.0 * fact(a) * fact(b) / fact(a + b + 2)
    }

    fn check_rule(rule: &TriangleRule, degree: i32) {
        assert!((rule.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for a in 0..=degree {
            for b in 0..=(degree - a) {
                let q: f64 = rule
                    .points
                    .iter()
                    .zip(rule.weights)
                    .map(|(p, w)| w * p[1].powi(a) * p[2].powi(b))
                    .sum();
                assert!((q - monomial_mean(a, b)).abs() < 1e-12, "x^{a} y^{b}");
            }
        }
    }

    #[test]
    fn dunavant_rules_are_exact_to_their_degree() {
        check_rule(&DUNAVANT_6, 4);
        check_rule(&DUNAVANT_7, 5);
    }

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in 1..=MAX_GAUSS_ORDER {
            let rule = gauss_legendre(n).unwrap();
            for k in 0..(2 * n) as i32 {
                let q: f64 = rule.iter().map(|(x, w)| w * x.powi(k)).sum();
                let exact = if k % 2 == 0 {
                    2.0 / (k as f64 + 1.0)
                } else {
                    0.0
                };
                assert!((q - exact).abs() < 1e-13, "n={n} k={k}: {q} vs {exact}");
            }
        }
        assert!(gauss_legendre(0).is_none());
        assert!(gauss_legendre(MAX_GAUSS_ORDER + 1).is_none());
    }
}
