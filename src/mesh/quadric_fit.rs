//! Least-squares fits of analytic surfaces to the vertices of a patch: plane,
//! sphere, cylinder, cone and the general quadric of paper eq. 13, each with
//! the RMS of its geometric (point-to-surface) residual.
//!
//! Planes, spheres, cylinders and cones are fitted geometrically: an algebraic
//! or normal-based initial guess, then damped Gauss–Newton on the true
//! distances. The general quadric is the algebraic fit of the paper (smallest
//! generalized eigenvector under `|A|_F^2 + 2|B|^2 = 1`), its residual measured
//! with the first-order (Sampson) distance `|Q(v)| / |grad Q(v)|`.

use glam::{DMat3, DVec3};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::Serialize;

/// A quadric `v^T A v + 2 v^T B + C = 0` with the paper's 10 parameters (eq. 14):
/// `[a11, a12, a13, a22, a23, a33, b1, b2, b3, c]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quadric {
    /// The parameters, in the order of eq. 14.
    pub q: [f64; 10],
}

impl Quadric {
    /// The symmetric matrix `A`.
    pub fn a(&self) -> DMat3 {
        let q = &self.q;
        DMat3::from_cols(
            DVec3::new(q[0], q[1], q[2]),
            DVec3::new(q[1], q[3], q[4]),
            DVec3::new(q[2], q[4], q[5]),
        )
    }

    /// The vector `B`.
    pub fn b(&self) -> DVec3 {
        DVec3::new(self.q[6], self.q[7], self.q[8])
    }

    /// The constant `C`.
    pub fn c(&self) -> f64 {
        self.q[9]
    }

    /// `v^T A v + 2 v^T B + C`.
    pub fn value(&self, v: DVec3) -> f64 {
        Self::features(v)
            .iter()
            .zip(&self.q)
            .map(|(f, q)| f * q)
            .sum()
    }

    /// Spatial gradient `2 (A v + B)`.
    pub fn gradient(&self, v: DVec3) -> DVec3 {
        2.0 * (self.a() * v + self.b())
    }

    /// Derivatives of [`Quadric::value`] with respect to the 10 parameters.
    pub fn features(v: DVec3) -> [f64; 10] {
        let (x, y, z) = (v.x, v.y, v.z);
        [
            x * x,
            2.0 * x * y,
            2.0 * x * z,
            y * y,
            2.0 * y * z,
            z * z,
            2.0 * x,
            2.0 * y,
            2.0 * z,
            1.0,
        ]
    }

    /// `sqrt(|A|_F^2 + 2 |B|^2)`, the normalisation of paper eq. 16.
    pub fn norm(&self) -> f64 {
        NORM_WEIGHTS
            .iter()
            .zip(&self.q)
            .map(|(w, q)| w * q * q)
            .sum::<f64>()
            .sqrt()
    }

    /// The same surface scaled to [`Quadric::norm`] 1 (unchanged when the norm is 0).
    pub fn normalized(self) -> Self {
        let n = self.norm();
        if n > 0.0 && n.is_finite() {
            Quadric {
                q: self.q.map(|x| x / n),
            }
        } else {
            self
        }
    }

    /// The plane `n . v = d` as a quadric of norm 1 (`A = 0`).
    pub fn from_plane(normal: DVec3, d: f64) -> Self {
        let n = normal.normalize_or_zero();
        let k = std::f64::consts::FRAC_1_SQRT_2;
        Quadric {
            q: [
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                k * n.x,
                k * n.y,
                k * n.z,
                -2.0 * k * d,
            ],
        }
    }

    /// First-order distance `|Q(v)| / |grad Q(v)|` (exact for planes).
    pub fn sampson_distance(&self, v: DVec3) -> f64 {
        let g = self.gradient(v).length();
        if g > 0.0 {
            self.value(v).abs() / g
        } else {
            self.value(v).abs()
        }
    }

    /// The quadric in coordinates `v = center + scale * u`, given in `u`.
    fn from_local(local: &Quadric, center: DVec3, scale: f64) -> Quadric {
        // u = (v - c) / s: A' = A / s^2, B' = B / s - A c / s^2,
        // C' = c^T A c / s^2 - 2 c^T B / s + C.
        let (a, b, c) = (local.a(), local.b(), local.c());
        let a2 = a * (1.0 / (scale * scale));
        let b2 = b / scale - a2 * center;
        let c2 = center.dot(a2 * center) - 2.0 * center.dot(b) / scale + c;
        Quadric {
            q: [
                a2.x_axis.x,
                a2.y_axis.x,
                a2.z_axis.x,
                a2.y_axis.y,
                a2.z_axis.y,
                a2.z_axis.z,
                b2.x,
                b2.y,
                b2.z,
                c2,
            ],
        }
        .normalized()
    }
}

/// Weights of the squared parameters in `|A|_F^2 + 2 |B|^2` (off-diagonal entries of A count twice).
const NORM_WEIGHTS: [f64; 10] = [1.0, 2.0, 2.0, 1.0, 2.0, 1.0, 2.0, 2.0, 2.0, 0.0];

/// The kinds of surface a patch is classified as, simplest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum SurfaceKind {
    /// A plane.
    Plane,
    /// A sphere.
    Sphere,
    /// A circular cylinder.
    Cylinder,
    /// A circular cone.
    Cone,
    /// A general quadric (eq. 13).
    Quadric,
}

impl SurfaceKind {
    /// Every kind, simplest (fewest parameters) first.
    pub const ALL: [SurfaceKind; 5] = [
        SurfaceKind::Plane,
        SurfaceKind::Sphere,
        SurfaceKind::Cylinder,
        SurfaceKind::Cone,
        SurfaceKind::Quadric,
    ];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            SurfaceKind::Plane => "plane",
            SurfaceKind::Sphere => "sphere",
            SurfaceKind::Cylinder => "cylinder",
            SurfaceKind::Cone => "cone",
            SurfaceKind::Quadric => "quadric",
        }
    }
}

/// A fitted surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Points `v` with `normal . v = offset` (`normal` unit).
    Plane {
        /// Unit normal.
        normal: DVec3,
        /// Signed distance of the plane from the origin along `normal`.
        offset: f64,
    },
    /// Points at `radius` from `center`.
    Sphere {
        /// Centre.
        center: DVec3,
        /// Radius.
        radius: f64,
    },
    /// Points at `radius` from the line through `point` along unit `axis`.
    Cylinder {
        /// A point of the axis.
        point: DVec3,
        /// Unit axis direction.
        axis: DVec3,
        /// Radius.
        radius: f64,
    },
    /// Points whose direction from `apex` makes `half_angle` with unit `axis`.
    Cone {
        /// Apex.
        apex: DVec3,
        /// Unit axis, pointing from the apex into the patch.
        axis: DVec3,
        /// Half opening angle, radians, in (0, pi/2).
        half_angle: f64,
    },
    /// A general quadric.
    Quadric(Quadric),
}

impl Shape {
    /// The kind of this shape.
    pub fn kind(&self) -> SurfaceKind {
        match self {
            Shape::Plane { .. } => SurfaceKind::Plane,
            Shape::Sphere { .. } => SurfaceKind::Sphere,
            Shape::Cylinder { .. } => SurfaceKind::Cylinder,
            Shape::Cone { .. } => SurfaceKind::Cone,
            Shape::Quadric(_) => SurfaceKind::Quadric,
        }
    }

    /// Geometric distance of `p` to the surface (first-order for the general quadric).
    pub fn distance(&self, p: DVec3) -> f64 {
        match *self {
            Shape::Plane { normal, offset } => (normal.dot(p) - offset).abs(),
            Shape::Sphere { center, radius } => ((p - center).length() - radius).abs(),
            Shape::Cylinder {
                point,
                axis,
                radius,
            } => (axial(p - point, axis).1 - radius).abs(),
            Shape::Cone {
                apex,
                axis,
                half_angle,
            } => {
                let (h, rho) = axial(p - apex, axis);
                // Distance to the generator line in the (h, rho) half-plane; behind the
                // apex the nearest point is the apex itself.
                let (s, c) = half_angle.sin_cos();
                let along = h * c + rho * s;
                if along < 0.0 {
                    (p - apex).length()
                } else {
                    (rho * c - h * s).abs()
                }
            }
            Shape::Quadric(q) => q.sampson_distance(p),
        }
    }

    /// The point of the surface nearest to `p`, for the plane, sphere,
    /// cylinder and cone; `None` for the general quadric (no closed form) and
    /// where the nearest point is not unique (the centre, the axis), since a
    /// caller cannot pick one of many.
    pub fn closest_point(&self, p: DVec3) -> Option<DVec3> {
        match *self {
            Shape::Plane { normal, offset } => Some(p - normal * (normal.dot(p) - offset)),
            Shape::Sphere { center, radius } => {
                let u = (p - center).try_normalize()?;
                Some(center + u * radius)
            }
            Shape::Cylinder {
                point,
                axis,
                radius,
            } => {
                let (_, h, _, w) = radial(p, point, axis)?;
                Some(point + axis * h + w * radius)
            }
            Shape::Cone {
                apex,
                axis,
                half_angle,
            } => {
                // Behind the apex the apex is nearest (as in `distance`).
                let (s, c) = half_angle.sin_cos();
                let (h, rho) = axial(p - apex, axis);
                if h * c + rho * s <= 0.0 {
                    return Some(apex);
                }
                let (_, h, rho, w) = radial(p, apex, axis)?;
                // Foot of the perpendicular onto the generator in the (h, rho) half-plane.
                let along = h * c + rho * s;
                Some(apex + (axis * c + w * s) * along)
            }
            Shape::Quadric(_) => None,
        }
    }

    /// Signed distance of `p` to the plane, sphere, cylinder or cone and its
    /// gradient (unit): positive along the plane's normal, outside the sphere,
    /// away from the cylinder's or the cone's axis. The gradient is the
    /// normal line through `p`, the normal of every parallel (offset) surface
    /// through it, so it holds for points already moved off the surface.
    /// `None` for the general quadric (whose offsets are no quadrics), on the
    /// centre or the axis, and behind the cone's apex.
    pub fn signed_distance(&self, p: DVec3) -> Option<(f64, DVec3)> {
        match *self {
            Shape::Plane { normal, offset } => Some((normal.dot(p) - offset, normal)),
            Shape::Sphere { center, radius } => {
                let u = p - center;
                let n = u.try_normalize()?;
                Some((u.length() - radius, n))
            }
            Shape::Cylinder {
                point,
                axis,
                radius,
            } => radial(p, point, axis).map(|(_, _, rho, w)| (rho - radius, w)),
            Shape::Cone {
                apex,
                axis,
                half_angle,
            } => {
                let (s, c) = half_angle.sin_cos();
                let (_, h, rho, w) = radial(p, apex, axis)?;
                // In the (h, rho) half-plane the generator runs along (c, s);
                // its normal is (-s, c).
                (h * c + rho * s > 0.0).then_some((rho * c - h * s, w * c - axis * s))
            }
            Shape::Quadric(_) => None,
        }
    }

    /// The same surface as a quadric of norm 1 (the sphere, cylinder and cone exactly).
    pub fn to_quadric(&self) -> Quadric {
        let outer = |a: DVec3| DMat3::from_cols(a * a.x, a * a.y, a * a.z);
        let from_abc = |a: DMat3, b: DVec3, c: f64| {
            Quadric {
                q: [
                    a.x_axis.x, a.y_axis.x, a.z_axis.x, a.y_axis.y, a.z_axis.y, a.z_axis.z, b.x,
                    b.y, b.z, c,
                ],
            }
            .normalized()
        };
        match *self {
            Shape::Plane { normal, offset } => Quadric::from_plane(normal, offset),
            Shape::Sphere { center, radius } => from_abc(
                DMat3::IDENTITY,
                -center,
                center.length_squared() - radius * radius,
            ),
            Shape::Cylinder {
                point,
                axis,
                radius,
            } => {
                // |P (v - p)|^2 - r^2 with P = I - a a^T.
                let p = DMat3::IDENTITY - outer(axis);
                from_abc(p, -(p * point), point.dot(p * point) - radius * radius)
            }
            Shape::Cone {
                apex,
                axis,
                half_angle,
            } => {
                // cos^2 |P u|^2 - sin^2 (u . a)^2 with u = v - apex.
                let (s, c) = half_angle.sin_cos();
                let m = (DMat3::IDENTITY - outer(axis)) * (c * c) - outer(axis) * (s * s);
                from_abc(m, -(m * apex), apex.dot(m * apex))
            }
            Shape::Quadric(q) => q,
        }
    }
}

/// A fitted surface and its residual.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceFit {
    /// The surface.
    pub shape: Shape,
    /// RMS geometric distance of the points to it (model units).
    pub rms: f64,
}

/// `(axial coordinate, distance from the axis)` of `u` for unit `axis`.
#[inline]
fn axial(u: DVec3, axis: DVec3) -> (f64, f64) {
    let h = u.dot(axis);
    (h, (u - axis * h).length())
}

/// For `p` about the axis through `c` along unit `a`: `(u = p - c, axial
/// coordinate h, distance from the axis rho, unit radial direction w)`; `None`
/// on the axis, where the radial direction (and the fits' Jacobians) are undefined.
#[inline]
fn radial(p: DVec3, c: DVec3, a: DVec3) -> Option<(DVec3, f64, f64, DVec3)> {
    let u = p - c;
    let (h, rho) = axial(u, a);
    if rho == 0.0 {
        return None;
    }
    Some((u, h, rho, (u - a * h) / rho))
}

fn rms_of(shape: &Shape, points: &[DVec3]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    (points
        .iter()
        .map(|p| shape.distance(*p).powi(2))
        .sum::<f64>()
        / points.len() as f64)
        .sqrt()
}

fn finish(shape: Shape, points: &[DVec3]) -> Option<SurfaceFit> {
    let rms = rms_of(&shape, points);
    rms.is_finite().then_some(SurfaceFit { shape, rms })
}

fn centroid(points: &[DVec3]) -> DVec3 {
    points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64
}

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 3x3 matrix.
pub(crate) fn eigen3(m: DMat3) -> ([f64; 3], [DVec3; 3]) {
    let mat = nalgebra::Matrix3::from_fn(|r, c| m.col(c)[r]);
    let e = SymmetricEigen::new(mat);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let vec = |i: usize| {
        let c = e.eigenvectors.column(i);
        DVec3::new(c[0], c[1], c[2]).normalize_or_zero()
    };
    (idx.map(|i| e.eigenvalues[i]), idx.map(vec))
}

/// The outer product `a b^T`.
pub(crate) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Two unit vectors completing unit `a` to an orthonormal frame.
fn frame(a: DVec3) -> (DVec3, DVec3) {
    let e1 = a.any_orthonormal_vector();
    (e1, a.cross(e1))
}

/// Least-squares plane (smallest principal direction of the points).
pub fn fit_plane(points: &[DVec3]) -> Option<SurfaceFit> {
    if points.len() < 3 {
        return None;
    }
    let c = centroid(points);
    let cov = points
        .iter()
        .fold(DMat3::ZERO, |m, p| m + outer(*p - c, *p - c));
    let (_, vecs) = eigen3(cov);
    let n = vecs[0];
    if n == DVec3::ZERO {
        return None;
    }
    finish(
        Shape::Plane {
            normal: n,
            offset: n.dot(c),
        },
        points,
    )
}

/// Damped Gauss–Newton on `residuals(params) -> (r, J rows)` starting from zero
/// increments; `apply` turns an accumulated increment into new parameters.
/// Returns the best parameters found.
fn refine<P: Clone>(
    start: P,
    n: usize,
    residuals: impl Fn(&P) -> Option<(Vec<f64>, Vec<f64>)>,
    apply: impl Fn(&P, &[f64]) -> P,
) -> P {
    let mut best = start;
    let Some((mut r, mut j)) = residuals(&best) else {
        return best;
    };
    let energy = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    let mut e = energy(&r);
    let mut lambda = 1e-6;
    for _ in 0..50 {
        let m = r.len();
        let jm = DMatrix::from_row_slice(m, n, &j);
        let mut jtj = jm.transpose() * &jm;
        let scale = (0..n).map(|i| jtj[(i, i)]).fold(0.0, f64::max).max(1e-300);
        for i in 0..n {
            jtj[(i, i)] += lambda * scale;
        }
        let rhs = -(jm.transpose() * DVector::from_column_slice(&r));
        let Some(dx) = jtj.cholesky().map(|c| c.solve(&rhs)) else {
            lambda *= 10.0;
            continue;
        };
        let trial = apply(&best, dx.as_slice());
        match residuals(&trial) {
            Some((r2, j2)) if energy(&r2) < e => {
                let e2 = energy(&r2);
                let small = e - e2 <= 1e-14 * e;
                best = trial;
                r = r2;
                j = j2;
                e = e2;
                lambda = (lambda * 0.3).max(1e-12);
                if small || e == 0.0 {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e6 {
                    break;
                }
            }
        }
    }
    best
}

/// Least-squares sphere: algebraic (Kåsa) start, geometric refinement.
pub fn fit_sphere(points: &[DVec3]) -> Option<SurfaceFit> {
    if points.len() < 4 {
        return None;
    }
    // Work about the centroid for conditioning: |u|^2 = 2 c.u + k.
    let o = centroid(points);
    let mut m = DMatrix::<f64>::zeros(points.len(), 4);
    let mut rhs = DVector::<f64>::zeros(points.len());
    for (i, p) in points.iter().enumerate() {
        let u = *p - o;
        m[(i, 0)] = 2.0 * u.x;
        m[(i, 1)] = 2.0 * u.y;
        m[(i, 2)] = 2.0 * u.z;
        m[(i, 3)] = 1.0;
        rhs[i] = u.length_squared();
    }
    let sol = (m.transpose() * &m)
        .cholesky()?
        .solve(&(m.transpose() * rhs));
    let c = DVec3::new(sol[0], sol[1], sol[2]);
    let r2 = sol[3] + c.length_squared();
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    let start = (o + c, r2.sqrt());
    let (center, radius) = refine(
        start,
        4,
        |&(c, r)| {
            let mut res = Vec::with_capacity(points.len());
            let mut jac = Vec::with_capacity(4 * points.len());
            for p in points {
                let d = *p - c;
                let l = d.length();
                if l == 0.0 {
                    return None;
                }
                res.push(l - r);
                let g = -d / l;
                jac.extend([g.x, g.y, g.z, -1.0]);
            }
            Some((res, jac))
        },
        |&(c, r), d| (c + DVec3::new(d[0], d[1], d[2]), r + d[3]),
    );
    finish(Shape::Sphere { center, radius }, points)
}

/// Least-squares cylinder. The axis starts as the direction most orthogonal
/// to the area-weighted face `normals` (a cylinder's normals are all
/// perpendicular to it), the cross-section as a circle fit; then all five
/// parameters are refined on the geometric distance.
pub fn fit_cylinder(points: &[DVec3], normals: &[DVec3]) -> Option<SurfaceFit> {
    if points.len() < 5 {
        return None;
    }
    let nn = normals.iter().fold(DMat3::ZERO, |m, n| m + outer(*n, *n));
    let (_, vecs) = eigen3(nn);
    let axis0 = vecs[0];
    if axis0 == DVec3::ZERO {
        return None;
    }
    let (e1, e2) = frame(axis0);
    let o = centroid(points);
    // Circle in the plane across the axis: |w|^2 = 2 c.w + k, w in (e1, e2).
    let mut m = DMatrix::<f64>::zeros(points.len(), 3);
    let mut rhs = DVector::<f64>::zeros(points.len());
    for (i, p) in points.iter().enumerate() {
        let u = *p - o;
        let (x, y) = (u.dot(e1), u.dot(e2));
        m[(i, 0)] = 2.0 * x;
        m[(i, 1)] = 2.0 * y;
        m[(i, 2)] = 1.0;
        rhs[i] = x * x + y * y;
    }
    let sol = (m.transpose() * &m)
        .cholesky()?
        .solve(&(m.transpose() * rhs));
    let r2 = sol[2] + sol[0] * sol[0] + sol[1] * sol[1];
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    let start = (o + e1 * sol[0] + e2 * sol[1], axis0, r2.sqrt());
    let (point, axis, radius) = refine(
        start,
        5,
        |&(c, a, r)| {
            let (e1, e2) = frame(a);
            let mut res = Vec::with_capacity(points.len());
            let mut jac = Vec::with_capacity(5 * points.len());
            for p in points {
                let (_, h, rho, w) = radial(*p, c, a)?;
                res.push(rho - r);
                // d rho / d c = -w; d rho / d a (along e) = -h (w . e).
                jac.extend([-w.dot(e1), -w.dot(e2), -h * w.dot(e1), -h * w.dot(e2), -1.0]);
            }
            Some((res, jac))
        },
        |&(c, a, r), d| {
            let (e1, e2) = frame(a);
            (
                c + e1 * d[0] + e2 * d[1],
                (a + e1 * d[2] + e2 * d[3]).normalize(),
                r + d[4],
            )
        },
    );
    finish(
        Shape::Cylinder {
            point,
            axis,
            radius: radius.abs(),
        },
        points,
    )
}

/// Least-squares cone. The axis starts as the direction along which the unit
/// face normals vary least (they make a constant angle with it), the apex as
/// the point nearest to every face plane; then the six parameters are refined
/// on the geometric distance.
pub fn fit_cone(points: &[DVec3], normals: &[DVec3], centroids: &[DVec3]) -> Option<SurfaceFit> {
    if points.len() < 6 || normals.len() != centroids.len() || normals.len() < 3 {
        return None;
    }
    let units: Vec<(DVec3, f64)> = normals
        .iter()
        .map(|n| (n.normalize_or_zero(), n.length()))
        .collect();
    let total: f64 = units.iter().map(|u| u.1).sum();
    if total <= 0.0 {
        return None;
    }
    let mean = units.iter().map(|(n, w)| *n * *w).sum::<DVec3>() / total;
    let cov = units.iter().fold(DMat3::ZERO, |m, (n, w)| {
        m + outer(*n - mean, *n - mean) * *w
    });
    let (_, vecs) = eigen3(cov);
    let mut axis = vecs[0];
    // The apex lies on every face plane: minimise sum w (n . (x - c_f))^2.
    let mut m = DMat3::ZERO;
    let mut rhs = DVec3::ZERO;
    for ((n, w), c) in units.iter().zip(centroids) {
        m += outer(*n, *n) * *w;
        rhs += *n * (n.dot(*c) * *w);
    }
    // A cylinder's face planes share a direction, not a point: no apex.
    let (vals, _) = eigen3(m);
    if vals[0].is_nan() || vals[0] <= 1e-9 * vals[2] {
        return None;
    }
    let apex = m.inverse() * rhs;
    if !apex.is_finite() || axis == DVec3::ZERO {
        return None;
    }
    let o = centroid(points);
    if (o - apex).dot(axis) < 0.0 {
        axis = -axis;
    }
    let angle = points
        .iter()
        .map(|p| {
            let (h, rho) = axial(*p - apex, axis);
            rho.atan2(h)
        })
        .sum::<f64>()
        / points.len() as f64;
    let (apex, axis, angle) = refine(
        (apex, axis, angle),
        6,
        |&(c, a, t)| {
            let (e1, e2) = frame(a);
            let (s, co) = t.sin_cos();
            let mut res = Vec::with_capacity(points.len());
            let mut jac = Vec::with_capacity(6 * points.len());
            for p in points {
                let (u, h, rho, w) = radial(*p, c, a)?;
                res.push(rho * co - h * s);
                // r = rho cos t - h sin t; d rho/dc = -w, dh/dc = -a;
                // d rho/da_e = -h (w.e), dh/da_e = u.e.
                let gc = -w * co + a * s;
                jac.extend([
                    gc.x,
                    gc.y,
                    gc.z,
                    -h * w.dot(e1) * co - u.dot(e1) * s,
                    -h * w.dot(e2) * co - u.dot(e2) * s,
                    -rho * s - h * co,
                ]);
            }
            Some((res, jac))
        },
        |&(c, a, t), d| {
            let (e1, e2) = frame(a);
            (
                c + DVec3::new(d[0], d[1], d[2]),
                (a + e1 * d[3] + e2 * d[4]).normalize(),
                t + d[5],
            )
        },
    );
    if !(angle > 0.0 && angle < std::f64::consts::FRAC_PI_2) {
        return None;
    }
    finish(
        Shape::Cone {
            apex,
            axis,
            half_angle: angle,
        },
        points,
    )
}

/// The algebraic least-squares quadric of paper eq. 13: minimises
/// `sum Q(v)^2` subject to `|A|_F^2 + 2|B|^2 = 1`. `C` is eliminated in
/// closed form and the rest is the smallest eigenvector of the reduced,
/// rescaled scatter matrix. Points are centred and scaled first so the
/// problem stays well conditioned at any model scale.
pub fn fit_quadric(points: &[DVec3]) -> Option<Quadric> {
    if points.len() < 9 {
        return None;
    }
    let o = centroid(points);
    let s = (points
        .iter()
        .map(|p| (*p - o).length_squared())
        .sum::<f64>()
        / points.len() as f64)
        .sqrt();
    if !(s > 0.0 && s.is_finite()) {
        return None;
    }
    let mut m = nalgebra::SMatrix::<f64, 10, 10>::zeros();
    for p in points {
        let f = nalgebra::SVector::<f64, 10>::from(Quadric::features((*p - o) / s));
        m += f * f.transpose();
    }
    // min over C: C = -(m_c . q) / m_cc; reduced 9x9 scatter M' = M11 - m1c m1c^T / m_cc.
    let mcc = m[(9, 9)];
    let mut reduced = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    for i in 0..9 {
        for j in 0..9 {
            // y = D q with D = sqrt(NORM_WEIGHTS): the constraint becomes |y| = 1.
            let d = (NORM_WEIGHTS[i] * NORM_WEIGHTS[j]).sqrt();
            reduced[(i, j)] = (m[(i, j)] - m[(i, 9)] * m[(j, 9)] / mcc) / d;
        }
    }
    let e = SymmetricEigen::new(reduced);
    let k = (0..9).min_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]))?;
    let y = e.eigenvectors.column(k);
    let mut q = [0.0; 10];
    for i in 0..9 {
        q[i] = y[i] / NORM_WEIGHTS[i].sqrt();
    }
    q[9] = -(0..9).map(|i| m[(i, 9)] * q[i]).sum::<f64>() / mcc;
    let local = Quadric { q };
    let global = Quadric::from_local(&local, o, s);
    global.q.iter().all(|x| x.is_finite()).then_some(global)
}

/// The general quadric fit with its first-order residual.
pub fn fit_general(points: &[DVec3]) -> Option<SurfaceFit> {
    finish(Shape::Quadric(fit_quadric(points)?), points)
}

/// The samples a patch is classified from.
#[derive(Clone, Debug, Default)]
pub struct PatchSamples {
    /// Vertex positions of the patch.
    pub points: Vec<DVec3>,
    /// Area-weighted normal (cross product / 2) of each face of the patch.
    pub normals: Vec<DVec3>,
    /// Barycentre of each face of the patch.
    pub centroids: Vec<DVec3>,
}

/// Every kind's fit (where it exists) and the chosen classification.
#[derive(Clone, Debug)]
pub struct Classification {
    /// The simplest kind whose residual is within the tolerance, else the best fit.
    pub best: SurfaceFit,
    /// Each kind that could be fitted, simplest first.
    pub fits: Vec<SurfaceFit>,
}

/// Fits every kind to `samples` and picks the simplest whose RMS residual is at
/// most `tolerance` (model units), else the one with the smallest residual.
pub fn classify(samples: &PatchSamples, tolerance: f64) -> Option<Classification> {
    let p = &samples.points;
    let fits: Vec<SurfaceFit> = [
        fit_plane(p),
        fit_sphere(p),
        fit_cylinder(p, &samples.normals),
        fit_cone(p, &samples.normals, &samples.centroids),
        fit_general(p),
    ]
    .into_iter()
    .flatten()
    .collect();
    let best = fits
        .iter()
        .find(|f| f.rms <= tolerance)
        .or_else(|| fits.iter().min_by(|a, b| a.rms.total_cmp(&b.rms)))
        .copied()?;
    Some(Classification { best, fits })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_to_global_quadric_is_the_same_surface() {
        let local = Quadric {
            q: [1.0, 0.2, -0.1, 0.5, 0.3, -0.7, 0.1, 0.4, -0.2, 0.05],
        };
        let (o, s) = (DVec3::new(3.0, -1.0, 2.0), 2.5);
        let global = Quadric::from_local(&local, o, s);
        for u in [DVec3::new(0.1, 0.2, 0.3), DVec3::new(-1.0, 0.5, 2.0)] {
            let v = o + u * s;
            // Same zero set: values proportional with one common factor.
            let ratio = global.value(v) / local.value(u);
            let ratio0 = global.value(o) / local.value(DVec3::ZERO);
            assert!(
                (ratio - ratio0).abs() < 1e-12 * ratio0.abs(),
                "{ratio} {ratio0}"
            );
        }
        assert!((global.norm() - 1.0).abs() < 1e-14);
    }
}
