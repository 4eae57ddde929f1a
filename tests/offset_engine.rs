//! The offset engine on procedural shapes with known answers: a sphere stays a
//! sphere, a cube stays a mitered cube, two touching boxes separate.

mod common;

use common::run_offset as run;
use glam::DVec3;
use wnoffset::mesh::{Topology, TriMesh, box_mesh, dihedral_angle, icosphere};
use wnoffset::offset::{
    Distance, LinearSolver, OffsetParams, PcgOptions, RelaxOptions, Scheme, SolveOptions, Start,
    StartOptions,
};

/// Mean distance of the vertices to the origin, and max minus min of it.
fn radius_mean_and_spread(mesh: &TriMesh) -> (f64, f64) {
    let radii: Vec<f64> = mesh.positions.iter().map(|p| p.length()).collect();
    let mean = radii.iter().sum::<f64>() / radii.len() as f64;
    let (lo, hi) = radii
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    (mean, hi - lo)
}

#[test]
fn icosphere_offset_stays_a_sphere() {
    let radius = 0.5;
    let mesh = icosphere(4, radius);
    for d in [0.04, -0.04] {
        let params = OffsetParams {
            distance: Distance::Absolute(d),
            sigma: 0.01,
            ..OffsetParams::default()
        };
        let out = run(&mesh, &params);
        let (mean, spread) = radius_mean_and_spread(&out);
        eprintln!(
            "d {d}: mean radius {mean:.6} (expect {:.6}), spread {:.2e}",
            radius + d,
            spread
        );
        assert!(
            spread <= 0.01 * d.abs(),
            "radial spread {} > 1% of {d}",
            spread
        );
        assert!(
            (mean - (radius + d)).abs() <= 0.01 * d.abs(),
            "mean radius {mean} vs {}",
            radius + d
        );
    }
}

#[test]
fn icosphere_offset_is_the_same_with_the_pcg_solver() {
    let mesh = icosphere(3, 0.5);
    let d = 0.04;
    let mut means = Vec::new();
    for linear_solver in [
        LinearSolver::Cholesky,
        LinearSolver::Pcg(PcgOptions::default()),
    ] {
        let params = OffsetParams {
            distance: Distance::Absolute(d),
            sigma: 0.01,
            solve: SolveOptions {
                linear_solver: Some(linear_solver),
                ..SolveOptions::default()
            },
            ..OffsetParams::default()
        };
        let out = run(&mesh, &params);
        let (mean, spread) = radius_mean_and_spread(&out);
        eprintln!(
            "{linear_solver:?}: mean radius {mean:.6}, spread {:.2e}",
            spread
        );
        // PCG's inexact steps leave the sphere a little less round.
        let bound = if linear_solver == LinearSolver::Cholesky {
            0.01
        } else {
            0.015
        };
        assert!(spread <= bound * d, "{linear_solver:?}: spread {}", spread);
        assert!(
            (mean - (0.5 + d)).abs() <= 0.01 * d,
            "{linear_solver:?}: {mean}"
        );
        means.push(mean);
    }
    assert!((means[0] - means[1]).abs() <= 0.003 * d, "{means:?}");
}

/// The same offset on one, two and three threads gives the same positions
/// bit for bit: a reduction whose order follows the thread count rounds
/// differently, and the untangle guard's decisions carry that far (a
/// gallery row's dihedral mean went from 1.96 to 3.61 between one thread
/// and two).
#[test]
fn an_offset_does_not_depend_on_the_thread_count() {
    // 2,402 vertices: the solver's vectors (7,206 entries) span eight of the
    // parallel chunks its dot products add up (the four of a 14 x 14 box
    // happened to add up alike on every thread count).
    let mesh = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 20);
    let params = OffsetParams {
        distance: Distance::Absolute(-0.03),
        sigma: 0.01,
        ..OffsetParams::default()
    };
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&mesh, &params))
    };
    let one = on(1);
    for threads in [2, 3] {
        let other = on(threads);
        let differ = one
            .positions
            .iter()
            .zip(&other.positions)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(
            differ, 0,
            "{differ} vertices differ between 1 and {threads} threads"
        );
    }
}

/// Largest |dihedral(out) - dihedral(in)| over the input's edges sharper than 30 degrees.
fn feature_dihedral_deviation(input: &TriMesh, output: &TriMesh) -> f64 {
    let topo = Topology::new(input);
    (0..topo.num_edges())
        .filter_map(|e| {
            let a = dihedral_angle(input, &topo, e)?;
            let b = dihedral_angle(output, &topo, e)?;
            (a > 30.0).then_some((a - b).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn cube_offset_outward_stays_a_mitered_cube() {
    let mesh = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 10);
    let d = 0.05;
    let params = OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.025,
        ..OffsetParams::default()
    };
    let out = run(&mesh, &params);
    let dev = feature_dihedral_deviation(&mesh, &out);
    eprintln!("cube: max feature dihedral deviation {dev:.4} deg");
    assert!(dev < 1.0);
    // Each vertex strictly inside an input face moves with that face's plane.
    let mut worst: f64 = 0.0;
    for (p, q) in mesh.positions.iter().zip(&out.positions) {
        let on = (0..3).filter(|&k| p[k].abs() == 0.5).collect::<Vec<_>>();
        if let [k] = on.as_slice() {
            worst = worst.max((q[*k].abs() - (0.5 + d)).abs());
        }
    }
    eprintln!(
        "cube: worst face-plane error {worst:.2e} (1% of d = {:.2e})",
        0.01 * d
    );
    assert!(worst <= 0.01 * d);
}

fn two_touching_boxes() -> TriMesh {
    let a = box_mesh(
        DVec3::new(-0.5, -0.25, -0.25),
        DVec3::new(0.0, 0.25, 0.25),
        6,
    );
    let b = box_mesh(
        DVec3::new(0.0, -0.25, -0.25),
        DVec3::new(0.5, 0.25, 0.25),
        6,
    );
    let mut m = a.clone();
    let n = m.positions.len() as u32;
    m.positions.extend(&b.positions);
    m.faces.extend(b.faces.iter().map(|f| f.map(|i| i + n)));
    m
}

/// Smallest x of box B's interface vertices minus largest x of box A's (away from the rims).
fn interface_gap(input: &TriMesh, output: &TriMesh) -> f64 {
    let half = input.positions.len() / 2;
    let interior = |i: usize| {
        let p = input.positions[i];
        p.x == 0.0 && p.y.abs() < 0.2 && p.z.abs() < 0.2
    };
    let max_a = (0..half)
        .filter(|&i| interior(i))
        .map(|i| output.positions[i].x)
        .fold(f64::NEG_INFINITY, f64::max);
    let min_b = (half..input.positions.len())
        .filter(|&i| interior(i))
        .map(|i| output.positions[i].x)
        .fold(f64::INFINITY, f64::min);
    min_b - max_a
}

/// Paper Fig. 6: two boxes sharing a face, offset inward, must come apart.
/// In the paper the forward scheme leaves them touching; ours, solved by the
/// same trust-region LM with its stability term, separates them as well
/// (0.064 against the backward scheme's 0.060), so both are held to it.
#[test]
fn touching_boxes_separate_inward() {
    let mesh = two_touching_boxes();
    for scheme in [Scheme::Backward, Scheme::Forward] {
        let params = OffsetParams {
            distance: Distance::Absolute(-0.03),
            sigma: 0.02,
            compensate: false,
            solve: SolveOptions {
                scheme,
                ..SolveOptions::default()
            },
            ..OffsetParams::default()
        };
        let out = run(&mesh, &params);
        let gap = interface_gap(&mesh, &out);
        eprintln!("{scheme:?}: gap between the boxes {gap:.4}");
        assert!(
            gap > 0.02,
            "{scheme:?}: the boxes must separate (gap {gap})"
        );
    }
}

/// The solve alone brings a sphere to R + d: no start guess, no relaxation.
#[test]
fn the_solve_alone_brings_a_sphere_to_its_offset() {
    let radius = 0.5;
    let mesh = icosphere(3, radius);
    let d = 0.04;
    let params = OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.01,
        relax: RelaxOptions {
            enabled: false,
            ..RelaxOptions::default()
        },
        ..OffsetParams::default()
    };
    let out = run(&mesh, &params);
    let (mean, spread) = radius_mean_and_spread(&out);
    eprintln!("solve alone: mean radius {mean:.6}, spread {spread:.2e}");
    assert!(spread <= 0.01 * d, "spread {spread}");
    assert!(
        (mean - (radius + d)).abs() <= 0.01 * d,
        "mean radius {mean}"
    );
}

/// The solve alone on a cube (no start guess, no relaxation): a vertex
/// inside a face moves along the face's normal and an edge vertex across its
/// edge, up to the tilt the faces get from step to step (each step takes the
/// normals of its start); the faces reach d and the cube stays mitered.
#[test]
fn the_solve_moves_cube_vertices_only_across_their_face_or_edge() {
    let mesh = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), 10);
    let d = 0.05;
    let params = OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.025,
        relax: RelaxOptions {
            enabled: false,
            ..RelaxOptions::default()
        },
        ..OffsetParams::default()
    };
    let out = run(&mesh, &params);
    let (mut slide, mut plane): (f64, f64) = (0.0, 0.0);
    for (p, q) in mesh.positions.iter().zip(&out.positions) {
        let on: Vec<usize> = (0..3).filter(|&k| p[k].abs() == 0.5).collect();
        // Face vertex: the two in-face coordinates; edge vertex: the one along the edge.
        if on.len() < 3 {
            for k in (0..3).filter(|k| !on.contains(k)) {
                slide = slide.max((q[k] - p[k]).abs());
            }
        }
        if let [k] = on.as_slice() {
            plane = plane.max((q[*k].abs() - (0.5 + d)).abs());
        }
    }
    let dev = feature_dihedral_deviation(&mesh, &out);
    eprintln!(
        "solve alone: sideways {slide:.2e}, face-plane error {plane:.2e}, dihedral deviation {dev:.4} deg"
    );
    assert!(slide <= 1e-4 * d, "sideways {slide}");
    assert!(plane <= 0.01 * d, "face-plane error {plane}");
    assert!(dev < 1.0, "dihedral deviation {dev}");
}

/// A closed cylinder of radius 1 and height 2 about the z axis: `n` chords
/// around, `m` rows along, caps fanned from their centres. Patches: 0 the
/// tube, 1 the top cap, 2 the bottom one.
fn capped_cylinder(n: u32, m: u32) -> TriMesh {
    let mut positions = Vec::new();
    for j in 0..=m {
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            positions.push(DVec3::new(
                t.cos(),
                t.sin(),
                -1.0 + 2.0 * j as f64 / m as f64,
            ));
        }
    }
    let (top, bottom) = (positions.len() as u32, positions.len() as u32 + 1);
    positions.extend([DVec3::Z, -DVec3::Z]);
    let mut faces = Vec::new();
    let mut patches = Vec::new();
    for j in 0..m {
        for i in 0..n {
            let [a, b] = [j * n + i, j * n + (i + 1) % n];
            faces.extend([[a, b, b + n], [a, b + n, a + n]]);
            patches.extend([0, 0]);
        }
    }
    for i in 0..n {
        let next = (i + 1) % n;
        faces.push([top, m * n + i, m * n + next]);
        faces.push([bottom, next, i]);
        patches.extend([1, 2]);
    }
    TriMesh {
        positions,
        faces,
        patches: Some(patches),
    }
}

/// The tube of a coarse cylinder (chords turning by 15 degrees) offset by d
/// stays on the cylinder of radius 1 + d, where moving the facets' planes by
/// d would put its vertices 0.86% of d further out (d / cos 7.5 degrees).
/// The rims go there too with the surfaces' miter; with the facets' (the
/// default) they stay where the facets' planes meet, up to what the last
/// step's solve trades for the hinge rows (3e-4 of the radius measured).
#[test]
fn a_capped_cylinder_stays_on_its_offset_cylinder() {
    let (n, m) = (24, 4);
    let mesh = capped_cylinder(n, m);
    let d = 0.2;
    let radius = |p: DVec3| p.truncate().length();
    let facets = 1.0 + d / (std::f64::consts::PI / n as f64).cos();
    for surface_miter in [false, true] {
        let params = OffsetParams {
            distance: Distance::Absolute(d),
            sigma: 0.02,
            start: StartOptions {
                // The rims' placement is the miter's; the solve keeps it.
                kind: Start::Miter,
                surface_miter,
            },
            ..OffsetParams::default()
        };
        let out = run(&mesh, &params);
        let tube = |j: u32| (j * n..(j + 1) * n).map(|v| out.positions[v as usize]);
        let inner = (1..m).flat_map(tube).map(|p| (radius(p) - 1.0 - d).abs());
        let inner = inner.fold(0.0, f64::max);
        let rims: Vec<DVec3> = [0, m].into_iter().flat_map(tube).collect();
        let (lo, hi) = rims.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &p| {
            (a.min(radius(p)), b.max(radius(p)))
        });
        let caps = rims
            .iter()
            .map(|p| (p.z.abs() - 1.0 - d).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "surface miter {surface_miter}: tube radius off by {inner:.2e}, rims at \
             {lo:.5}..{hi:.5} (1 + d = {}, facets' miter {facets:.5}), rims off the \
             caps' planes by {caps:.2e}",
            1.0 + d
        );
        assert!(inner < 1e-3 * d, "tube off the offset cylinder by {inner}");
        assert!(caps < 3e-3 * d, "rims off the offset caps by {caps}");
        let rim = if surface_miter { 1.0 + d } else { facets };
        assert!((lo - rim).abs() < 3e-3 * d && (hi - rim).abs() < 3e-3 * d);
    }
}

/// An inward offset deeper than half the part's thinnest side leaves
/// nothing of a closed mesh: it is refused with the figures, before any
/// step, while an open sheet or a mesh whose normals face in may go there.
#[test]
fn an_inward_offset_that_would_leave_nothing_is_refused() {
    use wnoffset::offset::{OffsetError, Offsetter};
    let slab = box_mesh(DVec3::ZERO, DVec3::new(2.0, 2.0, 1.0), 2);
    let params = |d: f64| OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.05,
        ..OffsetParams::default()
    };
    match Offsetter::new(&slab, &params(-0.6)) {
        Err(OffsetError::NothingLeft {
            distance,
            half_side,
        }) => assert_eq!((distance, half_side), (-0.6, 0.5)),
        other => panic!("expected NothingLeft, got {:?}", other.err()),
    }
    let message = Offsetter::new(&slab, &params(-0.6))
        .err()
        .unwrap()
        .to_string();
    assert!(message.contains("smaller distance"), "{message}");
    for d in [-0.4, 0.6] {
        assert!(Offsetter::new(&slab, &params(d)).is_ok(), "{d}");
    }
    // The normals facing in: -0.6 moves the faces out.
    let mut inside_out = slab.clone();
    for f in &mut inside_out.faces {
        f.swap(1, 2);
    }
    assert!(Offsetter::new(&inside_out, &params(-0.6)).is_ok());
    // Without its top the slab is an open sheet: no inside to run out of.
    let mut open = slab.clone();
    open.faces
        .retain(|f| f.iter().any(|&v| slab.positions[v as usize].z < 1.0));
    assert!(Offsetter::new(&open, &params(-0.6)).is_ok());
}

/// The CLI refuses such an offset before it prepares the raw input, and
/// writes nothing.
#[test]
fn cli_refuses_an_offset_that_would_leave_nothing_before_preparing() {
    let dir = std::env::temp_dir().join(format!("wnoffset-nothing-left-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("o.obj");
    let run = common::wnoffset_cli()
        .arg("offset")
        .arg(require_data!("gallery/trimesh__groups.obj"))
        .arg("-o")
        .arg(&out)
        .args(["--distance=-200%", "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains("nothing of the closed mesh"), "{stderr}");
    // groups is unsuitable as it is: the refusal came first.
    assert!(!stderr.contains("preparing the input"), "{stderr}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A mesh without patch ids (an STL or OFF export) gets the primitives of
/// its regions between feature edges for the mitered start, the same as
/// when the patches are given, so its planes move as planes: every vertex
/// of a box, creases and corners too, lands exactly on the moved sides.
#[test]
fn a_mesh_without_patches_starts_its_steps_on_the_planes_of_its_faces() {
    use wnoffset::offset::Offsetter;
    let bare = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
    let mut sided = bare.clone();
    let per_side = (bare.num_faces() / 6) as u32;
    sided.patches = Some((0..bare.num_faces() as u32).map(|f| f / per_side).collect());
    let params = OffsetParams {
        distance: Distance::Absolute(0.05),
        sigma: 0.05,
        start: StartOptions {
            kind: Start::Miter,
            ..StartOptions::default()
        },
        ..OffsetParams::default()
    };
    let start = |mesh: &TriMesh| -> Vec<f64> {
        let run = Offsetter::new(mesh, &params).unwrap();
        let start = run.next_system().unwrap().unwrap().start;
        start.iter().flat_map(|p| p.to_array()).collect()
    };
    let (from_bare, from_sided) = (start(&bare), start(&sided));
    assert_eq!(from_bare, from_sided);
    // In normalised units (the box's centre at 0, its major axis 1) one
    // step moves each side out by the same distance; coordinates off the
    // sides stay.
    let unit: Vec<DVec3> = bare
        .positions
        .iter()
        .map(|p| *p - DVec3::splat(0.5))
        .collect();
    let side = unit.iter().position(|p| p.x == -0.5).unwrap();
    let step = unit[side].x - from_bare[3 * side];
    assert!(step > 0.0);
    for (v, p) in unit.iter().enumerate() {
        for k in 0..3 {
            let expect = if p[k].abs() == 0.5 {
                p[k] + step * p[k].signum()
            } else {
                p[k]
            };
            let got = from_bare[3 * v + k];
            assert!(
                (got - expect).abs() < 1e-12,
                "vertex {v} axis {k}: {got} against {expect}"
            );
        }
    }
}

/// Three plates 0.02 apart, offset outward by 0.02: the exact offset has no
/// surface for the plates' facing faces (each offset point lands on the
/// next plate), which hold two thirds of the smooth vertices. The distance
/// the run measures, and compensates, is over the vertices it keeps
/// surface for, so the outer faces end at the target; measured over every
/// smooth vertex the median would be the facing faces' and two
/// compensating steps would push the outer faces half a step past it.
#[test]
fn narrow_gaps_do_not_drive_the_rest_past_the_target() {
    let mesh = common::plate_stack(&[0.0, 0.12, 0.24], 0.1);
    let d = 0.02;
    let params = OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.01,
        ..OffsetParams::default()
    };
    let (out, report) = wnoffset::offset::offset(
        &mesh,
        &params,
        &mut wnoffset::offset::NoProgress,
        &wnoffset::offset::CancelToken::new(),
    )
    .unwrap();
    let measured = report.measured.last().copied().unwrap_or(0.0);
    // The outer big faces' inner vertices: the bottom one of the lowest
    // plate and the top one of the highest.
    let (z_lo, z_hi) = (0.0, 0.34);
    let median = common::outer_faces_offset(&mesh, &out, z_lo, z_hi);
    eprintln!(
        "measured {measured:.5} over {} steps, outer faces' median offset {median:.5} (target {d})",
        report.steps.len()
    );
    assert!((measured - d).abs() <= 0.02 * d, "measured {measured}");
    assert!((median - d).abs() <= 0.02 * d, "outer faces at {median}");
}
