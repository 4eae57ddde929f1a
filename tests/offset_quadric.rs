//! Quadric regularization (paper VI-D1): a patch that is a quadric stays one
//! through the offset. Fast cases on procedural shapes; the gallery cylinders
//! (the acceptance figures) are ignored by default, being slow.

mod common;

use common::run_offset as run;

use wnoffset::mesh::patches::{
    DEFAULT_CLASSIFY_TOLERANCE, classify_patches, patch_members, patch_samples,
};
use wnoffset::mesh::quadric_fit::{Shape, SurfaceKind, fit_cylinder, fit_sphere};
use wnoffset::mesh::{
    LoadOptions, PrepareOptions, TriMesh, icosphere, load_mesh, prepare, suitability,
};
use wnoffset::offset::{
    Distance, OffsetParams, QuadricPatches, RelaxOptions, SolveOptions, StartOptions,
};

/// Radius and RMS residual of the best sphere through the vertices.
fn sphere_of(mesh: &TriMesh) -> (f64, f64) {
    let f = fit_sphere(&mesh.positions).unwrap();
    let Shape::Sphere { radius, .. } = f.shape else {
        unreachable!()
    };
    (radius, f.rms)
}

#[test]
fn a_sphere_patch_stays_a_sphere_of_the_offset_radius() {
    // A coarse sphere at a wide sigma, started from the old positions (no
    // miter) and without relaxation, so that LM has to move the vertices and
    // the quadric parameters together (from the mitered start it has nothing
    // to do). The plain run is the reference: the solve's own tolerance
    // leaves it round to about 1e-4 of the radius, the held quadric to about 1e-6.
    let radius = 0.5;
    let mut mesh = icosphere(2, radius);
    mesh.patches = Some(vec![0; mesh.num_faces()]);
    let d = 0.04;
    for quadric in [QuadricPatches::Ids(vec![0]), QuadricPatches::None] {
        let params = OffsetParams {
            distance: Distance::Absolute(d),
            sigma: 0.03,
            solve: SolveOptions {
                quadric: quadric.clone(),
                ..SolveOptions::default()
            },
            relax: RelaxOptions {
                enabled: false,
                ..RelaxOptions::default()
            },
            ..OffsetParams::default()
        };
        let out = run(&mesh, &params);
        let (r, e) = sphere_of(&out);
        eprintln!(
            "{quadric:?}: radius {r:.6} (expect {:.6}), rms {e:.2e}",
            radius + d
        );
        assert!((r - (radius + d)).abs() < 0.01 * d, "radius {r}");
        let bound = if quadric == QuadricPatches::None {
            1e-4
        } else {
            2e-6
        };
        assert!(e < bound * radius, "rms {e}");
    }
}

#[test]
fn bad_quadric_selections_are_refused() {
    let mesh = icosphere(2, 0.5);
    let params = OffsetParams {
        solve: SolveOptions {
            quadric: QuadricPatches::Auto,
            ..SolveOptions::default()
        },
        ..OffsetParams::default()
    };
    let err = wnoffset::offset::Offsetter::new(&mesh, &params)
        .err()
        .unwrap();
    assert!(err.to_string().contains("patch ids"), "{err}");
    let mut mesh = mesh;
    mesh.patches = Some(vec![3; mesh.num_faces()]);
    let params = OffsetParams {
        solve: SolveOptions {
            quadric: QuadricPatches::Ids(vec![4]),
            ..SolveOptions::default()
        },
        ..OffsetParams::default()
    };
    let err = wnoffset::offset::Offsetter::new(&mesh, &params)
        .err()
        .unwrap();
    assert!(err.to_string().contains("patch 4 does not exist"), "{err}");
}

/// Radius and RMS residual (model units) of the least-squares cylinder of a
/// patch's vertices.
fn cylinder_of(mesh: &TriMesh, id: u32) -> (f64, f64) {
    let members = patch_members(mesh, mesh.patches.as_deref().unwrap());
    let (faces, verts) = &members[&id];
    let s = patch_samples(mesh, faces, verts);
    let fit = fit_cylinder(&s.points, &s.normals).unwrap();
    let Shape::Cylinder { radius, .. } = fit.shape else {
        unreachable!()
    };
    (radius, fit.rms)
}

/// The acceptance check: every cylinder patch of radius r, offset by d,
/// is a cylinder of radius r +- d (within 1% of d) with RMS residual below 1e-3
/// of the major axis. Prints the same figures without the regularizer.
///
/// The nut runs at the default sigma and d = 1%. 00007974_5's holes have a
/// radius of 0.5 (0.53% of its major axis), about one default sigma, and an
/// outward 1% would close them: it runs at sigma 0.002 (the holes are 2.6
/// sigma) and d = 0.2%, which leaves them 0.31. Like `wnoffset offset`, the
/// test prepares an input the field cannot resolve (00007974_5) first.
///
/// Checked on the regularised run with `surface_miter` (which also repairs
/// slivers before the guard): a hole's rim then
/// lands where the offset cylinder meets the offset plane; with the facets'
/// miter (the default, also printed) it stays where the chords' planes
/// meet, off the cylinder by up to a fifth of d on 00007974_5, and the
/// fit through the patch's vertices misses by 1-3% of d.
#[test]
#[ignore = "slow: four gallery offsets per model (minutes)"]
fn gallery_cylinders_stay_cylinders() {
    for (file, sigma, distance) in [
        ("gallery/NH-Rep__00000006.obj", 0.005, 0.01),
        ("gallery/NH-Rep__00007974_5.obj", 0.002, 0.002),
    ] {
        let Some(path) = common::data_file(file) else {
            common::skip(file);
            continue;
        };
        let mesh = load_mesh(&path, &LoadOptions::default()).unwrap().mesh;
        let major = mesh.major_axis();
        let d = distance * major;
        let ids = mesh.patches.clone().unwrap();
        let cylinders: Vec<(u32, f64, bool)> =
            classify_patches(&mesh, &ids, DEFAULT_CLASSIFY_TOLERANCE)
                .into_iter()
                .filter(|p| {
                    p.fit
                        .is_some_and(|f| f.shape.kind() == SurfaceKind::Cylinder)
                })
                .map(|p| {
                    let (r, _) = cylinder_of(&mesh, p.id);
                    // Convex (a boss) when the outward normals point away from the axis.
                    let Some(Shape::Cylinder { point, axis, .. }) = p.fit.map(|f| f.shape) else {
                        unreachable!()
                    };
                    let members = patch_members(&mesh, &ids);
                    let f = members[&p.id].0[0] as usize;
                    let c = mesh.face_centroid(f) - point;
                    let radial = c - axis * c.dot(axis);
                    (p.id, r, mesh.face_normal(f).dot(radial) > 0.0)
                })
                .collect();
        // As `wnoffset offset` does: a raw tessellation is prepared first
        // (onto its exact cylinders), the radii to reach are the B-rep's.
        let input = if suitability(&mesh, sigma * major).suitable {
            mesh.clone()
        } else {
            let options = PrepareOptions {
                sigma,
                ..PrepareOptions::default()
            };
            prepare(&mesh, &options).unwrap().mesh
        };
        let mut failures = Vec::new();
        for (quadric, surface_miter) in [
            (QuadricPatches::Auto, true),
            (QuadricPatches::None, true),
            (QuadricPatches::Auto, false),
            (QuadricPatches::None, false),
        ] {
            let params = OffsetParams {
                distance: Distance::Relative(distance),
                sigma,
                start: StartOptions {
                    surface_miter,
                    ..StartOptions::default()
                },
                solve: SolveOptions {
                    quadric: quadric.clone(),
                    ..SolveOptions::default()
                },
                ..OffsetParams::default()
            };
            let out = run(&input, &params);
            for &(id, r, convex) in &cylinders {
                let expect = if convex { r + d } else { r - d };
                let (r2, rms) = cylinder_of(&out, id);
                let miss = (r2 - expect).abs() / d;
                let rel = rms / major;
                eprintln!(
                    "{file} {quadric:?} surface miter {surface_miter}: patch {id}: r {r:.6} -> {r2:.6} (expect {expect:.6}, miss {:.2}% of d), rms {rel:.2e} of the major axis",
                    100.0 * miss
                );
                if quadric == QuadricPatches::Auto && surface_miter && (miss > 0.01 || rel > 1e-3) {
                    failures.push(format!(
                        "{file} patch {id}: miss {miss:.4} d, rms {rel:.2e}"
                    ));
                }
            }
        }
        assert!(failures.is_empty(), "{failures:#?}");
    }
}
