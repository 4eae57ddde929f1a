//! The fast field against the slow adaptive reference on every gallery model,
//! plus open surfaces and an interpenetrating assembly.

mod common;

use common::{GALLERY, load_unit};
use glam::DVec3;
use rayon::prelude::*;
use wnoffset::field::{FieldOptions, ReferenceOptions, SmoothedWindingNumber, reference_value};
use wnoffset::mesh::TriMesh;

const SIGMA: f64 = 0.005;
/// The accuracy the design asks for, absolute.
const TOLERANCE: f64 = 1e-4;

/// Face barycentres (every `stride`-th face) and points 1 and 3 sigma along their normals.
fn probe_points(mesh: &TriMesh, count: usize) -> Vec<DVec3> {
    let stride = (mesh.num_faces() / count).max(1);
    (0..mesh.num_faces())
        .step_by(stride)
        .flat_map(|f| {
            let c = mesh.face_centroid(f);
            let n = mesh.face_normal(f);
            [0.0, 1.0, -1.0, 3.0, -3.0].map(|k| c + n * (k * SIGMA))
        })
        .collect()
}

/// Largest |fast - reference| over the probes, with the worst point.
fn max_error(mesh: &TriMesh, points: &[DVec3]) -> (f64, DVec3) {
    max_error_with(mesh, points, FieldOptions::default())
}

/// [`max_error`] for the field built with `options`.
fn max_error_with(mesh: &TriMesh, points: &[DVec3], options: FieldOptions) -> (f64, DVec3) {
    let field = SmoothedWindingNumber::new(mesh, SIGMA, options).unwrap();
    let fast = field.values(points);
    points
        .par_iter()
        .zip(fast)
        .map(|(&q, w)| {
            (
                (w - reference_value(mesh, SIGMA, q, ReferenceOptions::default())).abs(),
                q,
            )
        })
        .reduce(|| (0.0, DVec3::ZERO), |a, b| if a.0 >= b.0 { a } else { b })
}

#[test]
fn fast_field_matches_reference_on_every_gallery_model() {
    for rel in GALLERY {
        let Some(mesh) = load_unit(rel) else {
            continue;
        };
        let points = probe_points(&mesh, 64);
        let (err, at) = max_error(&mesh, &points);
        eprintln!("{rel}: {} probes, max |W - ref| = {err:.2e}", points.len());
        assert!(err <= TOLERANCE, "{rel}: error {err:.3e} at {at}");
    }
}

/// The offset engine's options stay eight times inside the
/// engine's residual tolerance (4e-3 at the default o_hat).
#[test]
fn offsetting_options_err_by_less_than_5e_4() {
    for rel in GALLERY {
        let Some(mesh) = load_unit(rel) else {
            continue;
        };
        let points = probe_points(&mesh, 64);
        let (err, at) = max_error_with(&mesh, &points, FieldOptions::offsetting());
        eprintln!("{rel}: offsetting options, max |W - ref| = {err:.2e}");
        assert!(err <= 5e-4, "{rel}: error {err:.3e} at {at}");
    }
}

#[test]
fn reference_is_converged() {
    // Halving the refinement ratio must not move the reference: it is the oracle.
    // The first gallery model at hand (fandisk with the shared data).
    let Some(mesh) = GALLERY.iter().find_map(|rel| load_unit(rel)) else {
        return;
    };
    for q in probe_points(&mesh, 4) {
        let a = reference_value(&mesh, SIGMA, q, ReferenceOptions::default());
        let b = reference_value(
            &mesh,
            SIGMA,
            q,
            ReferenceOptions {
                refine: 0.125,
                ..Default::default()
            },
        );
        assert!(
            (a - b).abs() < 1e-7,
            "reference moved by {:.2e} at {q}",
            (a - b).abs()
        );
    }
}

#[test]
fn open_surfaces_and_assemblies_match_reference() {
    for rel in [
        "open/OCCT__shell1.brep__gmsh.obj",
        "open/NH-Rep__00000006__open-minus-patch7.obj",
        "assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj",
    ] {
        let Some(mesh) = load_unit(rel) else {
            continue;
        };
        let points = probe_points(&mesh, 8);
        let (err, at) = max_error(&mesh, &points);
        eprintln!("{rel}: max |W - ref| = {err:.2e}");
        assert!(err <= TOLERANCE, "{rel}: error {err:.3e} at {at}");
    }
}

/// A box tessellated far finer than sigma (edges of a quarter sigma), the
/// case the near expansions are for: with them the values stay within the
/// tolerance of the reference on, beside and off its faces, edges and
/// corners, as without them, and so do the gradients.
#[test]
fn near_expansions_keep_finely_tessellated_faces_accurate() {
    let sigma = 0.1;
    let mesh = wnoffset::mesh::box_mesh(DVec3::ZERO, DVec3::new(1.0, 0.8, 0.6), 40);
    let with = SmoothedWindingNumber::new(&mesh, sigma, FieldOptions::default()).unwrap();
    let without = SmoothedWindingNumber::new(
        &mesh,
        sigma,
        FieldOptions {
            near_expansion_sigmas: 0.0,
            ..FieldOptions::default()
        },
    )
    .unwrap();
    assert!(with.num_near_expansions() > 0);
    assert_eq!(without.num_near_expansions(), 0);
    let mut points: Vec<DVec3> = (0..mesh.num_faces())
        .step_by(487)
        .flat_map(|f| {
            let (c, n) = (mesh.face_centroid(f), mesh.face_normal(f));
            [0.0, 0.5, -1.0, 3.0].map(|k| c + n * (k * sigma))
        })
        .collect();
    points.extend([
        DVec3::ZERO,
        DVec3::new(0.5, 0.0, 0.0),
        DVec3::new(1.0, 0.4, 0.6),
        DVec3::new(0.5, 0.4, 0.3),
    ]);
    let reference: Vec<f64> = points
        .par_iter()
        .map(|&q| reference_value(&mesh, sigma, q, ReferenceOptions::default()))
        .collect();
    for (name, field) in [("with", &with), ("without", &without)] {
        for ((q, w), r) in points.iter().zip(field.values(&points)).zip(&reference) {
            assert!(
                (w - r).abs() <= TOLERANCE,
                "{name} near expansions: W({q}) = {w}, reference {r}"
            );
        }
    }
    // The gradients, which take only the clusters small against sigma,
    // against those of every face, relative to the largest (1 / sigma order).
    let (a, b) = (with.samples(&points), without.samples(&points));
    let largest = b.iter().map(|s| s.gradient.length()).fold(0.0, f64::max);
    for (((q, a), b), r) in points.iter().zip(&a).zip(&b).zip(&reference) {
        assert!(
            (a.value - r).abs() <= TOLERANCE,
            "W({q}) = {}, reference {r}",
            a.value
        );
        let err = (a.gradient - b.gradient).length();
        assert!(
            err <= 1e-3 * largest,
            "grad W({q}) = {} against {}",
            a.gradient,
            b.gradient
        );
    }
}

#[test]
fn interpenetrating_parts_count_twice() {
    // Two overlapping cubes: the overlap is inside both, so W reaches 2 there.
    let mut a = wnoffset::mesh::box_mesh(DVec3::splat(-0.5), DVec3::splat(0.1), 4);
    let b = wnoffset::mesh::box_mesh(DVec3::splat(-0.1), DVec3::splat(0.5), 4);
    let offset = a.positions.len() as u32;
    a.positions.extend(&b.positions);
    a.faces
        .extend(b.faces.iter().map(|f| f.map(|i| i + offset)));
    let field = SmoothedWindingNumber::new(&a, 0.01, FieldOptions::default()).unwrap();
    let w = field.values(&[
        DVec3::ZERO,
        DVec3::splat(-0.3),
        DVec3::splat(0.3),
        DVec3::splat(0.9),
    ]);
    let expect = [2.0, 1.0, 1.0, 0.0];
    for (w, e) in w.iter().zip(expect) {
        assert!(
            // The field's accuracy target: 10 sigma from the nearest face the
            // value comes from cluster expansions, which err by ~1e-5 here.
            w.is_finite() && (w - e).abs() < TOLERANCE,
            "W = {w}, expected {e}"
        );
    }
}
