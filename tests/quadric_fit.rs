//! Surface fits of a patch's points (plane, sphere, cylinder, cone, general
//! quadric) against exact, tilted and noisy samples of each.

use glam::DVec3;
use wnoffset::mesh::quadric_fit::*;

/// Two unit vectors completing unit `a` to an orthonormal frame.
fn frame(a: DVec3) -> (DVec3, DVec3) {
    let e1 = a.any_orthonormal_vector();
    (e1, a.cross(e1))
}

/// `(axial coordinate, distance from the axis)` of `u` for unit `axis`.
fn axial(u: DVec3, axis: DVec3) -> (f64, f64) {
    let h = u.dot(axis);
    (h, (u - axis * h).length())
}
/// Points and face data of a grid over `(s, t) in [0,1]^2` mapped by `f`.
fn sampled(f: impl Fn(f64, f64) -> DVec3, n: usize) -> PatchSamples {
    let mut out = PatchSamples::default();
    let at = |i: usize, j: usize| f(i as f64 / n as f64, j as f64 / n as f64);
    for i in 0..=n {
        for j in 0..=n {
            out.points.push(at(i, j));
        }
    }
    for i in 0..n {
        for j in 0..n {
            for [a, b, c] in [
                [at(i, j), at(i + 1, j), at(i + 1, j + 1)],
                [at(i, j), at(i + 1, j + 1), at(i, j + 1)],
            ] {
                out.normals.push(0.5 * (b - a).cross(c - a));
                out.centroids.push((a + b + c) / 3.0);
            }
        }
    }
    out
}

fn tilted_frame() -> (DVec3, DVec3, DVec3) {
    let a = DVec3::new(0.3, -0.5, 0.8).normalize();
    let (e1, e2) = frame(a);
    (a, e1, e2)
}

#[test]
fn classifies_exact_surfaces() {
    let (a, e1, e2) = tilted_frame();
    let c = DVec3::new(1.5, -2.0, 0.7);
    let tau = std::f64::consts::TAU;
    let cases: Vec<(SurfaceKind, PatchSamples)> = vec![
        (
            SurfaceKind::Plane,
            sampled(|s, t| c + e1 * s + e2 * (2.0 * t), 8),
        ),
        (
            SurfaceKind::Sphere,
            sampled(
                |s, t| {
                    let (th, ph) = (0.3 + 1.5 * s, 0.8 * tau * t);
                    c + 0.7 * (a * th.cos() + th.sin() * (e1 * ph.cos() + e2 * ph.sin()))
                },
                10,
            ),
        ),
        (
            SurfaceKind::Cylinder,
            sampled(
                |s, t| {
                    let ph = 0.6 * tau * t;
                    c + a * (1.3 * s) + 0.4 * (e1 * ph.cos() + e2 * ph.sin())
                },
                10,
            ),
        ),
        (
            SurfaceKind::Cone,
            sampled(
                |s, t| {
                    let (h, ph) = (0.5 + s, 0.7 * tau * t);
                    let r = h * 0.4f64.tan();
                    c + a * h + r * (e1 * ph.cos() + e2 * ph.sin())
                },
                10,
            ),
        ),
        (
            // A hyperboloid of one sheet: none of the simpler kinds.
            SurfaceKind::Quadric,
            sampled(
                |s, t| {
                    let (u, ph) = (s - 0.5, 0.8 * tau * t);
                    let r = (0.09 + 0.5 * u * u).sqrt();
                    c + a * u + r * (e1 * ph.cos() + e2 * ph.sin())
                },
                10,
            ),
        ),
    ];
    for (kind, samples) in cases {
        let cls = classify(&samples, 1e-7).unwrap();
        assert_eq!(cls.best.shape.kind(), kind, "{cls:?}");
        assert!(cls.best.rms < 1e-7, "{kind:?}: {cls:?}");
        // The general quadric fits every one of them exactly too.
        let q = fit_quadric(&samples.points).unwrap();
        let worst = samples
            .points
            .iter()
            .map(|p| q.sampson_distance(*p))
            .fold(0.0, f64::max);
        assert!(worst < 1e-7, "{kind:?}: quadric residual {worst}");
        // And each analytic shape's quadric vanishes on the points.
        let sq = cls.best.shape.to_quadric();
        let worst = samples
            .points
            .iter()
            .map(|p| sq.sampson_distance(*p))
            .fold(0.0, f64::max);
        assert!(worst < 1e-6, "{kind:?}: shape quadric residual {worst}");
        assert!((sq.norm() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn recovers_cylinder_parameters_from_noisy_points() {
    let (a, e1, e2) = tilted_frame();
    let c = DVec3::new(0.2, 0.1, -0.3);
    let mut k = 0u64;
    let mut noise = move || {
        // Deterministic, small, zero-mean.
        k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((k >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2e-4
    };
    let mut samples = sampled(
        |s, t| {
            let ph = 0.5 * std::f64::consts::TAU * t;
            c + a * (2.0 * s) + 0.5 * (e1 * ph.cos() + e2 * ph.sin())
        },
        12,
    );
    for p in &mut samples.points {
        *p += DVec3::new(noise(), noise(), noise());
    }
    let fit = fit_cylinder(&samples.points, &samples.normals).unwrap();
    let Shape::Cylinder {
        point,
        axis,
        radius,
    } = fit.shape
    else {
        panic!("not a cylinder: {fit:?}")
    };
    assert!((radius - 0.5).abs() < 1e-4, "{radius}");
    assert!(axis.cross(a).length() < 1e-3, "{axis}");
    assert!(axial(point - c, a).1 < 1e-3);
    assert!(fit.rms < 1.5e-4 && fit.rms > 1e-5, "{}", fit.rms);
}

/// The closest point lies on the surface, at the distance `distance`
/// reports, and is its own closest point.
#[test]
fn closest_points_are_on_the_surface_at_the_reported_distance() {
    let (a, _, _) = tilted_frame();
    let shapes = [
        Shape::Plane {
            normal: a,
            offset: 0.3,
        },
        Shape::Sphere {
            center: DVec3::new(0.1, -0.2, 0.3),
            radius: 0.7,
        },
        Shape::Cylinder {
            point: DVec3::new(0.2, 0.1, -0.1),
            axis: a,
            radius: 0.4,
        },
        Shape::Cone {
            apex: DVec3::new(-0.3, 0.2, 0.1),
            axis: a,
            half_angle: 0.5,
        },
    ];
    for shape in shapes {
        for i in 0..50 {
            let t = i as f64;
            let p = DVec3::new(
                (1.3 * t).sin(),
                (0.7 * t + 1.0).cos(),
                (2.1 * t).sin() * 0.8,
            ) + a * (0.5 + 0.02 * t);
            let q = shape.closest_point(p).unwrap();
            assert!(shape.distance(q) < 1e-12, "{shape:?} {p} -> {q}");
            let d = shape.distance(p);
            assert!(
                (p.distance(q) - d).abs() < 1e-12,
                "{shape:?} {p}: {} vs {d}",
                p.distance(q)
            );
            assert!(shape.closest_point(q).unwrap().distance(q) < 1e-12);
        }
    }
    assert_eq!(
        Shape::Cylinder {
            point: DVec3::ZERO,
            axis: DVec3::Z,
            radius: 1.0
        }
        .closest_point(DVec3::Z),
        None
    );
}
