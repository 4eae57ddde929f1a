//! The field against closed forms (ball, box, plane, plain winding number) and
//! its gradients against finite differences.

use glam::DVec3;
use std::f64::consts::PI;
use wnoffset::field::{
    FieldError, FieldOptions, FieldWorkspace, SmoothedWindingNumber, solid_angle,
};
use wnoffset::mesh::{TriMesh, box_mesh, icosphere};

fn erf(x: f64) -> f64 {
    libm::erf(x)
}

/// docs/DESIGN.md section 3.3: smoothed winding number of a ball of radius `r` at distance `rho` from its centre.
fn ball(r: f64, rho: f64, s: f64) -> f64 {
    let k = 2f64.sqrt() * s;
    if rho < 1e-9 {
        // Limit rho -> 0 of the closed form.
        return erf(r / k) - r * (2.0 / PI).sqrt() / s * (-r * r / (2.0 * s * s)).exp();
    }
    0.5 * (erf((r - rho) / k) + erf((r + rho) / k))
        - s / (rho * (2.0 * PI).sqrt())
            * ((-(r - rho).powi(2) / (2.0 * s * s)).exp()
                - (-(r + rho).powi(2) / (2.0 * s * s)).exp())
}

/// Smoothed indicator of an axis-aligned box: a product of 1D smoothed intervals.
fn boxed(lo: DVec3, hi: DVec3, q: DVec3, s: f64) -> f64 {
    let phi = |x: f64| 0.5 * erf(x / (2f64.sqrt() * s));
    (0..3)
        .map(|i| phi(hi[i] - q[i]) + phi(q[i] - lo[i]))
        .product()
}

fn exact_options() -> FieldOptions {
    // No multipoles at all: isolates the near-field integration, and keeps the
    // field smooth for finite differences (a cluster switching between its
    // expansion and its faces is a jump of the size of the expansion error).
    // The near radius 6 sigma: the kernel's tail beyond it is 1e-8, below
    // the 1e-7 these tests ask of the near-field integration (at the default
    // 5 sigma it is 3e-7).
    FieldOptions {
        beta: 1e9,
        angular_order: 12,
        near_sigmas: 6.0,
        near_expansion_sigmas: 0.0,
        ..Default::default()
    }
}

#[test]
fn icosphere_lies_between_its_inscribed_and_circumscribed_balls() {
    // The Gaussian is positive, so ball(r_in) <= polyhedron <= ball(R) pointwise.
    let (radius, s) = (0.4, 0.02);
    let mesh = icosphere(5, radius);
    let r_in = (0..mesh.num_faces())
        .map(|f| mesh.face_normal(f).dot(mesh.triangle(f)[0]))
        .fold(f64::INFINITY, f64::min);
    for (options, slack) in [(exact_options(), 2e-6), (FieldOptions::default(), 1e-4)] {
        let field = SmoothedWindingNumber::new(&mesh, s, options).unwrap();
        let dirs = [
            DVec3::X,
            DVec3::new(0.3, -0.7, 0.2).normalize(),
            DVec3::new(-0.5, 0.5, 0.7).normalize(),
        ];
        let mut ws = FieldWorkspace::new();
        for dir in dirs {
            for k in -40..=40 {
                let rho = radius + k as f64 * 0.1 * s;
                let w = field.value(dir * rho, &mut ws);
                let (lo, hi) = (ball(r_in, rho, s), ball(radius, rho, s));
                assert!(
                    lo - slack <= w && w <= hi + slack,
                    "rho {rho}: {lo} <= {w} <= {hi}"
                );
            }
        }
        // The sandwich is tight enough to mean something.
        let gap = ball(radius, radius, s) - ball(r_in, radius, s);
        assert!(
            gap < 3e-3,
            "sandwich gap {gap:.2e} (R - r_in = {:.2e})",
            radius - r_in
        );
        // Deep inside and far outside.
        assert!((field.value(DVec3::ZERO, &mut ws) - ball(radius, 0.0, s)).abs() < slack);
        assert!(field.value(DVec3::splat(2.0), &mut ws).abs() < slack);
    }
}

#[test]
fn subdivided_box_matches_the_product_formula_at_faces_edges_and_corners() {
    let (lo, hi) = (DVec3::new(-0.5, -0.3, -0.2), DVec3::new(0.5, 0.3, 0.2));
    let mesh = box_mesh(lo, hi, 12);
    let s = 0.03;
    let mut points = Vec::new();
    for i in 0..400 {
        // Deterministic points spread around the surface, corners included.
        let t = i as f64;
        let u = DVec3::new(
            (t * 0.618).fract(),
            (t * 0.414).fract(),
            (t * 0.732).fract(),
        );
        let p = lo - DVec3::splat(0.1) + u * (hi - lo + DVec3::splat(0.2));
        points.push(p);
    }
    points.extend([
        hi,
        lo,
        DVec3::new(hi.x, lo.y, 0.0),
        DVec3::new(0.0, hi.y, 0.01),
    ]);
    for (options, tolerance) in [(exact_options(), 1e-7), (FieldOptions::default(), 1e-4)] {
        let field = SmoothedWindingNumber::new(&mesh, s, options).unwrap();
        let values = field.values(&points);
        for (q, w) in points.iter().zip(values) {
            let e = boxed(lo, hi, *q, s);
            assert!((w - e).abs() < tolerance, "at {q}: {w} vs {e}");
        }
    }
}

#[test]
fn a_rotated_box_matches_the_product_formula_exactly_on_its_edges_and_corners() {
    // Rotated, so that points on an edge are in the faces' planes only up to
    // rounding: the solid angle is 0 / 0 there, and the sign of a rounded
    // height of 1e-17 used to add or drop a quarter (a closest point on a
    // mesh edge got W = 0 instead of 1/4).
    let (lo, hi) = (DVec3::new(-0.5, -0.3, -0.2), DVec3::new(0.5, 0.3, 0.2));
    let rotation = glam::DQuat::from_axis_angle(DVec3::new(0.3, -0.5, 0.8).normalize(), 0.7);
    let mut mesh = box_mesh(lo, hi, 6);
    for p in &mut mesh.positions {
        *p = rotation * *p;
    }
    let s = 0.03;
    let mut local = Vec::new();
    for i in 0..=12 {
        let t = i as f64 / 12.0;
        let x = lo.x + t * (hi.x - lo.x);
        // Along edges (through mesh vertices and between them), and the corners.
        local.extend([
            DVec3::new(x, lo.y, lo.z),
            DVec3::new(x, hi.y, lo.z),
            DVec3::new(x, hi.y, hi.z),
            DVec3::new(hi.x, lo.y + t * (hi.y - lo.y), hi.z),
            DVec3::new(lo.x, lo.y, lo.z + t * (hi.z - lo.z)),
        ]);
    }
    local.extend([lo, hi, DVec3::new(lo.x, hi.y, lo.z)]);
    let points: Vec<DVec3> = local.iter().map(|p| rotation * *p).collect();
    for (options, tolerance) in [(exact_options(), 1e-7), (FieldOptions::default(), 1e-4)] {
        let field = SmoothedWindingNumber::new(&mesh, s, options).unwrap();
        let mut ws = FieldWorkspace::new();
        for (q, p) in points.iter().zip(&local) {
            let e = boxed(lo, hi, *p, s);
            let w = field.value(*q, &mut ws);
            assert!((w - e).abs() < tolerance, "at {p}: {w} vs {e}");
        }
        // The plain winding number's principal values: 1/4 on an edge, 1/8 at a corner.
        let plain = SmoothedWindingNumber::new(&mesh, 1e-9, options).unwrap();
        let edge = rotation * DVec3::new(0.1, lo.y, lo.z);
        assert!((plain.value(edge, &mut ws) - 0.25).abs() < tolerance);
        assert!((plain.value(rotation * hi, &mut ws) - 0.125).abs() < tolerance);
    }
}

#[test]
fn plane_closed_form_at_the_centre_of_a_large_face() {
    // Far from edges (> 8 sigma) the box is a plane: W = (1 + erf(d / (sqrt2 s))) / 2.
    let mesh = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 10);
    let s = 0.005;
    for (options, tolerance) in [(exact_options(), 1e-7), (FieldOptions::default(), 1e-4)] {
        let field = SmoothedWindingNumber::new(&mesh, s, options).unwrap();
        let mut ws = FieldWorkspace::new();
        for k in -30..=30 {
            let depth = k as f64 * 0.2 * s;
            let q = DVec3::new(0.03, -0.02, 0.5 - depth);
            let plane = 0.5 * (1.0 + erf(depth / (2f64.sqrt() * s)));
            let w = field.value(q, &mut ws);
            assert!(
                (w - plane).abs() < tolerance,
                "depth {depth}: {w} vs {plane}"
            );
        }
    }
}

#[test]
fn far_from_the_surface_the_field_is_the_plain_winding_number() {
    // An open hemisphere-like cap: the winding number is fractional and smooth.
    let mut mesh = icosphere(3, 0.5);
    let keep: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().all(|&i| mesh.positions[i as usize].z > -0.1))
        .collect();
    mesh.faces = keep;
    let s = 0.005;
    let field = SmoothedWindingNumber::new(&mesh, s, FieldOptions::default()).unwrap();
    let mut ws = FieldWorkspace::new();
    for q in [
        DVec3::ZERO,
        DVec3::new(0.1, 0.2, -0.4),
        DVec3::new(0.0, 0.0, -0.3),
        DVec3::new(1.0, 0.5, 0.2),
    ] {
        let gwn: f64 = (0..mesh.num_faces())
            .map(|f| solid_angle(&mesh.triangle(f), q))
            .sum::<f64>()
            / (4.0 * PI);
        let w = field.value(q, &mut ws);
        // The cap's centre is the expansions' worst case (every cluster errs
        // with the same sign): 1.2e-5 there with the default beta 3.25 and
        // box-centred expansions (2.4e-5 about the area-weighted centroids,
        // 8.8e-6 at beta 3.75), within half the field's 1e-4 budget.
        assert!((w - gwn).abs() < 5e-5, "at {q}: {w} vs GWN {gwn}");
    }
}

fn fd_mesh() -> (TriMesh, f64) {
    (icosphere(3, 0.4), 0.02)
}

#[test]
fn vertex_gradients_match_finite_differences() {
    let (mesh, s) = fd_mesh();
    let field = SmoothedWindingNumber::new(&mesh, s, exact_options()).unwrap();
    let mut ws = FieldWorkspace::new();
    let probes = [
        mesh.face_centroid(7),
        mesh.face_centroid(300) * 1.03,
        mesh.positions[11] * 0.98,
    ];
    let eps = 1e-5;
    for q in probes {
        let grads = field.vertex_gradients(q, &mut ws).to_vec();
        let scale = grads.iter().map(|(_, g)| g.length()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        let mut biggest = grads.clone();
        biggest.sort_by(|a, b| b.1.length().total_cmp(&a.1.length()));
        for &(v, g) in biggest.iter().take(6) {
            for axis in 0..3 {
                let w_at = |delta: f64| {
                    let mut m = mesh.clone();
                    m.positions[v as usize][axis] += delta;
                    SmoothedWindingNumber::new(&m, s, exact_options())
                        .unwrap()
                        .value(q, &mut FieldWorkspace::new())
                };
                let fd = (w_at(eps) - w_at(-eps)) / (2.0 * eps);
                let err = (fd - g[axis]).abs() / scale;
                assert!(
                    err <= 1e-4,
                    "vertex {v} axis {axis}: analytic {} fd {fd} (rel {err:.2e})",
                    g[axis]
                );
            }
        }
    }
}

#[test]
fn spatial_gradient_is_minus_the_sum_of_vertex_gradients_and_matches_finite_differences() {
    let (mesh, s) = fd_mesh();
    let field = SmoothedWindingNumber::new(&mesh, s, exact_options()).unwrap();
    let mut ws = FieldWorkspace::new();
    for q in [
        mesh.face_centroid(3),
        mesh.face_centroid(500) * 1.02,
        mesh.face_centroid(900) * 0.97,
    ] {
        let sample = field.sample(q, &mut ws);
        let sum: DVec3 = field
            .vertex_gradients(q, &mut ws)
            .iter()
            .map(|(_, g)| *g)
            .sum();
        assert!(
            (sample.gradient + sum).length() <= 1e-10 * sum.length(),
            "{} vs {}",
            sample.gradient,
            -sum
        );
        let h = 1e-5;
        let fd = DVec3::new(
            field.value(q + DVec3::X * h, &mut ws) - field.value(q - DVec3::X * h, &mut ws),
            field.value(q + DVec3::Y * h, &mut ws) - field.value(q - DVec3::Y * h, &mut ws),
            field.value(q + DVec3::Z * h, &mut ws) - field.value(q - DVec3::Z * h, &mut ws),
        ) / (2.0 * h);
        let rel = (fd - sample.gradient).length() / fd.length();
        assert!(
            rel <= 1e-4,
            "gradient {} vs fd {fd} (rel {rel:.2e})",
            sample.gradient
        );
    }
    // Batch and single evaluation agree.
    let pts = [mesh.face_centroid(1), mesh.face_centroid(2)];
    let batch = field.samples(&pts);
    for (p, b) in pts.iter().zip(batch) {
        let one = field.sample(*p, &mut ws);
        assert!((one.value - b.value).abs() < 1e-12 && (one.gradient - b.gradient).length() < 1e-9);
    }
}

#[test]
fn bad_parameters_are_typed_errors() {
    let mesh = icosphere(1, 1.0);
    assert_eq!(
        SmoothedWindingNumber::new(&mesh, 0.0, FieldOptions::default()).err(),
        Some(FieldError::BadSigma(0.0))
    );
    assert!(matches!(
        SmoothedWindingNumber::new(&mesh, f64::NAN, FieldOptions::default()),
        Err(FieldError::BadSigma(_))
    ));
    assert_eq!(
        SmoothedWindingNumber::new(&TriMesh::default(), 0.1, FieldOptions::default()).err(),
        Some(FieldError::EmptyMesh)
    );
    let bad = FieldOptions {
        angular_order: 99,
        ..Default::default()
    };
    assert!(matches!(
        SmoothedWindingNumber::new(&mesh, 0.1, bad),
        Err(FieldError::BadOption { .. })
    ));
    let mut nan = mesh.clone();
    nan.positions[3].y = f64::NAN;
    assert_eq!(
        SmoothedWindingNumber::new(&nan, 0.1, FieldOptions::default()).err(),
        Some(FieldError::NonFinite(3))
    );
}
