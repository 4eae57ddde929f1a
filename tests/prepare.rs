//! Preparation of raw CAD input: repairs, feature-preserving isotropic
//! remeshing, and the suitability check (src/mesh/prepare.rs, remesh.rs).
//!
//! Each raw tessellation (and the unwelded STL) must come out with a
//! minimum angle of at least 25 degrees, the same surface and feature
//! curves (Hausdorff below 1e-3 of the major axis), faces on their own
//! patch, and the same closedness and genus.

mod common;

use common::{run_ok, wnoffset_cli};
use glam::DVec3;
use std::path::Path;
use wnoffset::mesh::io::read_mesh;
use wnoffset::mesh::{
    EdgeKind, LoadOptions, PrepareOptions, Prepared, Topology, TriMesh, classify_edges,
    min_angle_deg, prepare, suitability,
};
use wnoffset::metrics::self_intersections;
use wnoffset::spatial::{SegmentProjector, TriangleProjector};

/// The files the preparation must handle.
const RAW: [&str; 4] = [
    "raw/flange_occ_raw.obj",
    "raw/hinge_block_occ_raw.obj",
    "raw/stepped_shaft_occ_raw.obj",
    "dirty/trimesh__featuretype.STL",
];

/// A mesh of the repository's test data (`tests/data`), which always has
/// the raw exports and the meshes below.
fn data_dir_file(rel: &str) -> std::path::PathBuf {
    common::data_file(rel).unwrap_or_else(|| panic!("{rel} is missing from tests/data"))
}

/// Reads a data file exactly as stored (no validation: preparation repairs).
fn read_raw(rel: &str) -> TriMesh {
    let path = data_dir_file(rel);
    read_mesh(&path, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .0
}

/// Points on a mesh: its vertices and a barycentric lattice on each face,
/// with lattice steps at most `spacing` along the longest edge.
fn surface_points(mesh: &TriMesh, spacing: f64) -> Vec<DVec3> {
    let mut pts = mesh.positions.clone();
    for f in 0..mesh.num_faces() {
        let [a, b, c] = mesh.triangle(f);
        let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
        let n = ((longest / spacing).ceil() as usize).clamp(1, 200);
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                pts.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    pts
}

/// Sampled two-sided Hausdorff distance between two surfaces.
fn surface_hausdorff(a: &TriMesh, b: &TriMesh, spacing: f64) -> f64 {
    let one = |from: &TriMesh, to: &TriMesh| {
        let proj = TriangleProjector::new((0..to.num_faces()).map(|f| to.triangle(f)).collect());
        let mut stack = Vec::new();
        surface_points(from, spacing)
            .iter()
            .map(|&p| proj.distance(p, &mut stack))
            .fold(0.0, f64::max)
    };
    one(a, b).max(one(b, a))
}

/// Feature polylines of a mesh: patch boundaries (or sharp edges without
/// patches) and boundary edges, as segments.
fn feature_segments(mesh: &TriMesh, angle: f64) -> Vec<[DVec3; 2]> {
    let topo = Topology::new(mesh);
    classify_edges(mesh, &topo, angle)
        .iter()
        .enumerate()
        .filter(|(_, k)| matches!(k, EdgeKind::Feature | EdgeKind::Boundary))
        .map(|(e, _)| {
            let [a, b] = topo.edge(e);
            [mesh.positions[a as usize], mesh.positions[b as usize]]
        })
        .collect()
}

/// Sampled two-sided Hausdorff distance between two segment sets.
fn polyline_hausdorff(a: &[[DVec3; 2]], b: &[[DVec3; 2]], spacing: f64) -> f64 {
    let one = |from: &[[DVec3; 2]], to: &[[DVec3; 2]]| {
        let proj = SegmentProjector::new(to.to_vec());
        let mut stack = Vec::new();
        from.iter()
            .flat_map(|&[p, q]| {
                let n = ((p.distance(q) / spacing).ceil() as usize).clamp(1, 10_000);
                (0..=n).map(move |i| p + (q - p) * (i as f64 / n as f64))
            })
            .map(|p| proj.distance(p, &mut stack))
            .fold(0.0, f64::max)
    };
    one(a, b).max(one(b, a))
}

/// What a prepared mesh measures against its input.
struct Figures {
    min_angle: f64,
    hausdorff: f64,
    feature_hausdorff: f64,
    patch_distance: f64,
}

/// Measures `prepared` against the repaired input (welded etc., not remeshed).
fn measure(input: &TriMesh, prepared: &Prepared, angle: f64) -> Figures {
    let out = &prepared.mesh;
    let major = input.major_axis();
    let spacing = 2e-3 * major;
    let hausdorff = surface_hausdorff(input, out, spacing);
    let feature_hausdorff = polyline_hausdorff(
        &feature_segments(input, angle),
        &feature_segments(out, angle),
        spacing,
    );
    // Each output face's barycentre against the input faces of its patch.
    let mut patch_distance = 0.0f64;
    if let (Some(pin), Some(pout)) = (&input.patches, &out.patches) {
        let mut ids = pin.clone();
        ids.sort_unstable();
        ids.dedup();
        for &id in &ids {
            let tris = (0..input.num_faces())
                .filter(|&f| pin[f] == id)
                .map(|f| input.triangle(f))
                .collect();
            let proj = TriangleProjector::new(tris);
            let mut stack = Vec::new();
            for f in (0..out.num_faces()).filter(|&f| pout[f] == id) {
                patch_distance =
                    patch_distance.max(proj.distance(out.face_centroid(f), &mut stack));
            }
        }
        // No face may carry a patch id the input does not have.
        assert!(
            pout.iter().all(|id| ids.binary_search(id).is_ok()),
            "new patch ids appeared"
        );
    }
    Figures {
        min_angle: min_angle_deg(out),
        hausdorff,
        feature_hausdorff,
        patch_distance,
    }
}

#[test]
fn raw_cad_input_is_prepared() {
    let mut failures = Vec::new();
    for rel in RAW {
        let raw = read_raw(rel);
        let options = PrepareOptions {
            source: Path::new(rel).to_path_buf(),
            ..PrepareOptions::default()
        };
        let prepared = prepare(&raw, &options).unwrap_or_else(|e| panic!("{rel}: {e}"));
        // The reference: the same repairs without remeshing.
        let repaired = prepare(
            &raw,
            &PrepareOptions {
                remesh: false,
                ..options.clone()
            },
        )
        .unwrap_or_else(|e| panic!("{rel}: {e}"))
        .mesh;
        let major = repaired.major_axis();
        let fig = measure(&repaired, &prepared, options.feature_angle);
        let (ti, to) = (Topology::new(&repaired), Topology::new(&prepared.mesh));
        println!("== {rel}\n{}", prepared.report);
        println!(
            "measured: min angle {:.2} deg, Hausdorff {:.2e}, feature Hausdorff {:.2e}, \
             patch distance {:.2e} (x major axis); closed {} -> {}, genus {:?} -> {:?}",
            fig.min_angle,
            fig.hausdorff / major,
            fig.feature_hausdorff / major,
            fig.patch_distance / major,
            ti.is_closed(),
            to.is_closed(),
            ti.genus(),
            to.genus()
        );
        let s = suitability(&prepared.mesh, prepared.report.sigma);
        println!("suitability after: {s}");
        if fig.min_angle < 25.0 {
            failures.push(format!("{rel}: min angle {:.2}", fig.min_angle));
        }
        if prepared.report.inverted_faces > 0 {
            failures.push(format!(
                "{rel}: {} inverted faces",
                prepared.report.inverted_faces
            ));
        }
        if fig.hausdorff > 1e-3 * major {
            failures.push(format!("{rel}: Hausdorff {:.2e}", fig.hausdorff / major));
        }
        if fig.feature_hausdorff > 1e-3 * major {
            failures.push(format!(
                "{rel}: feature Hausdorff {:.2e}",
                fig.feature_hausdorff / major
            ));
        }
        if fig.patch_distance > 1e-3 * major {
            failures.push(format!(
                "{rel}: patch distance {:.2e}",
                fig.patch_distance / major
            ));
        }
        if ti.is_closed() != to.is_closed() || ti.genus() != to.genus() {
            failures.push(format!("{rel}: topology changed"));
        }
        if raw.patches.is_some() != prepared.mesh.patches.is_some() {
            failures.push(format!("{rel}: patch ids lost or invented"));
        }
        if !s.suitable {
            failures.push(format!("{rel}: not suitable after preparation: {s}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A box whose long sides are fans of needles (angles down to ~1 degree):
/// points along the four long edges at uneven spacing, shared by the sides.
fn needle_box(lo: DVec3, hi: DVec3, n: usize) -> TriMesh {
    let mut positions = Vec::new();
    // Long edges run along x at the four (y, z) corners; point i at x_i.
    let xs: Vec<f64> = (0..=n)
        .map(|i| lo.x + (hi.x - lo.x) * (i as f64 / n as f64).powi(2))
        .collect();
    let mut edge = [[0u32; 2]; 2].map(|_| [Vec::new(), Vec::new()]);
    for (j, y) in [lo.y, hi.y].into_iter().enumerate() {
        for (k, z) in [lo.z, hi.z].into_iter().enumerate() {
            for &x in &xs {
                edge[j][k].push(positions.len() as u32);
                positions.push(DVec3::new(x, y, z));
            }
        }
    }
    let centre = 0.5 * (lo + hi);
    let mut faces = Vec::new();
    let push = |faces: &mut Vec<[u32; 3]>, t: [u32; 3], positions: &[DVec3]| {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        // Outward: the normal points away from the box centre.
        if (b - a).cross(c - a).dot((a + b + c) / 3.0 - centre) > 0.0 {
            faces.push(t);
        } else {
            faces.push([t[0], t[2], t[1]]);
        }
    };
    // The four long sides: strips between two long edges, each tiled by a
    // fan from a's first point to all of b and from b's last point to all of a.
    let sides = [
        (&edge[0][0], &edge[0][1]),
        (&edge[1][0], &edge[1][1]),
        (&edge[0][0], &edge[1][0]),
        (&edge[0][1], &edge[1][1]),
    ];
    for (a, b) in sides {
        for j in 0..n {
            push(&mut faces, [a[0], b[j], b[j + 1]], &positions);
            push(&mut faces, [b[n], a[j], a[j + 1]], &positions);
        }
    }
    // The two ends: one quad each.
    for i in [0, n] {
        let q = [edge[0][0][i], edge[1][0][i], edge[1][1][i], edge[0][1][i]];
        push(&mut faces, [q[0], q[1], q[2]], &positions);
        push(&mut faces, [q[0], q[2], q[3]], &positions);
    }
    TriMesh::new(positions, faces)
}

#[test]
fn needle_box_keeps_its_12_edges_and_8_corners_exactly() {
    let (lo, hi) = (DVec3::ZERO, DVec3::new(4.0, 1.0, 0.5));
    let mesh = needle_box(lo, hi, 12);
    assert!(min_angle_deg(&mesh) < 2.0, "not a needle mesh");
    let prepared = prepare(&mesh, &PrepareOptions::default()).unwrap();
    let out = &prepared.mesh;
    println!("{}", prepared.report);
    assert_eq!(prepared.report.corners, 8);
    assert!(out.patches.is_none());
    // Corners exactly.
    let corners: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    for c in &corners {
        assert!(out.positions.contains(c), "corner {c} lost");
    }
    // Every vertex exactly on the box surface.
    let on = |p: DVec3, d: usize| p[d] == lo[d] || p[d] == hi[d];
    for p in &out.positions {
        assert!((0..3).any(|d| on(*p, d)), "{p} is off the surface");
    }
    // Feature edges: exactly the 12 box edges, each covered completely.
    let topo = Topology::new(out);
    let kinds = classify_edges(out, &topo, 30.0);
    let mut covered = std::collections::HashMap::new();
    for (e, k) in kinds.iter().enumerate() {
        if *k != EdgeKind::Feature {
            continue;
        }
        let [a, b] = topo.edge(e);
        let (pa, pb) = (out.positions[a as usize], out.positions[b as usize]);
        // On a box edge: two coordinates at a bound, the same for both ends.
        let key: Vec<(usize, u64)> = (0..3)
            .filter(|&d| on(pa, d) && on(pb, d) && pa[d] == pb[d])
            .map(|d| (d, pa[d].to_bits()))
            .collect();
        assert_eq!(
            key.len(),
            2,
            "feature edge {pa} - {pb} is not on a box edge"
        );
        *covered.entry(key).or_insert(0.0) += pa.distance(pb);
    }
    assert_eq!(
        covered.len(),
        12,
        "box edges with features: {}",
        covered.len()
    );
    for (key, len) in &covered {
        let d = 3 - key[0].0 - key[1].0;
        let full = hi[d] - lo[d];
        assert!(
            (len - full).abs() < 1e-12 * full,
            "edge {key:?}: {len} of {full}"
        );
    }
    assert!(topo.is_closed() && topo.genus() == Some(0));
    let min_angle = min_angle_deg(out);
    assert!(min_angle >= 25.0, "min angle {min_angle}");
}

#[test]
fn raw_input_is_unsuitable_with_reasons() {
    for rel in RAW {
        let raw = read_raw(rel);
        let sigma = PrepareOptions::default().sigma_for(&raw);
        let s = suitability(&raw, sigma);
        println!("{rel}: {s}");
        assert!(!s.suitable && !s.reasons.is_empty());
        assert!(
            s.reasons
                .iter()
                .any(|r| r.contains("smallest triangle angle"))
        );
        assert!(s.reasons.iter().any(|r| r.contains("longest edge")));
    }
    let stl = read_raw("dirty/trimesh__featuretype.STL");
    let s = suitability(&stl, PrepareOptions::default().sigma_for(&stl));
    assert!(s.reasons.iter().any(|r| r.contains("cracks")), "{s}");
}

#[test]
fn unwelded_stl_is_welded_and_reported() {
    let raw = read_raw("dirty/trimesh__featuretype.STL");
    assert!(!Topology::new(&raw).is_closed());
    let p = prepare(
        &raw,
        &PrepareOptions {
            remesh: false,
            ..PrepareOptions::default()
        },
    )
    .unwrap();
    assert_eq!(p.report.welded_vertices, 288);
    assert_eq!(p.report.unreferenced_vertices, 288);
    assert_eq!(p.report.remaining_cracks, 0);
    assert!(Topology::new(&p.mesh).is_closed());
    assert!(p.report.to_string().contains("288 vertices merged"));
    // Without a weld the cracks stay and are reported.
    let q = prepare(
        &raw,
        &PrepareOptions {
            remesh: false,
            weld: Some(0.0),
            ..PrepareOptions::default()
        },
    )
    .unwrap();
    assert!(q.report.remaining_cracks > 0);
    // A closed assembly of touching parts is not welded by default: that
    // would fuse the parts into non-manifold edges. Two blocks sharing a
    // face, each with its own vertices there, and the as1 assembly.
    let mut blocks = wnoffset::mesh::box_mesh(DVec3::ZERO, DVec3::ONE, 3);
    blocks.append(&wnoffset::mesh::box_mesh(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(2.0, 1.0, 1.0),
        3,
    ));
    let mut assemblies = vec![blocks];
    let as1 = "assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj";
    match common::data_file(as1) {
        Some(path) => assemblies.push(read_mesh(&path, &LoadOptions::default()).unwrap().0),
        None => common::skip(as1),
    }
    for asm in assemblies {
        let a = prepare(
            &asm,
            &PrepareOptions {
                remesh: false,
                ..PrepareOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.report.welded_vertices, 0);
        assert_eq!(a.mesh.num_faces(), asm.num_faces());
    }
}

#[test]
fn inconsistent_orientation_is_fixed_only_when_asked() {
    let mut mesh = wnoffset::mesh::box_mesh(DVec3::ZERO, DVec3::ONE, 2);
    for f in [0, 5, 9] {
        mesh.faces[f].swap(1, 2);
    }
    let err = prepare(&mesh, &PrepareOptions::default()).unwrap_err();
    assert!(err.to_string().contains("--fix-orientation"), "{err}");
    let p = prepare(
        &mesh,
        &PrepareOptions {
            fix_orientation: true,
            ..PrepareOptions::default()
        },
    )
    .unwrap();
    assert_eq!(p.report.flipped_faces, 3);
    assert!(p.mesh.signed_volume() > 0.0);
    assert!(Topology::new(&p.mesh).is_consistently_oriented());
}

#[test]
fn cli_prepare_writes_output_and_never_the_input() {
    let dir = std::env::temp_dir().join(format!("wnoffset-prepare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("hinge.obj");
    std::fs::copy(data_dir_file("raw/hinge_block_occ_raw.obj"), &input).unwrap();
    let before = std::fs::read(&input).unwrap();
    let same = wnoffset_cli()
        .args([
            "prepare",
            input.to_str().unwrap(),
            "-o",
            input.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!same.status.success());
    assert!(String::from_utf8_lossy(&same.stderr).contains("refusing to overwrite"));
    let output = dir.join("hinge_prepared.obj");
    let stdout = run_ok(wnoffset_cli().args([
        "prepare",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--edge-sigma",
        "4",
    ]));
    assert!(
        stdout.contains("target edge") && stdout.contains("4.00 sigma"),
        "{stdout}"
    );
    assert!(stdout.contains("suitable for offsetting"), "{stdout}");
    assert_eq!(std::fs::read(&input).unwrap(), before, "input changed");
    let loaded = wnoffset::mesh::load_mesh(&output, &LoadOptions::default()).unwrap();
    assert!(loaded.mesh.num_faces() > 1000 && loaded.mesh.patches.is_some());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn cli_bench_prepare_times_the_same_preparation_as_prepare() {
    let input = data_dir_file("raw/hinge_block_occ_raw.obj");
    let stdout = run_ok(wnoffset_cli().args([
        "bench",
        "prepare",
        input.to_str().unwrap(),
        "--edge-sigma",
        "6",
        "--repeat",
        "3",
    ]));
    let (mesh, _) = read_mesh(&input, &LoadOptions::default()).unwrap();
    let options = PrepareOptions {
        edge: wnoffset::mesh::EdgeLength::Sigmas(6.0),
        ..PrepareOptions::default()
    };
    let prepared = prepare(&mesh, &options).unwrap();
    let faces = format!(
        "{} vertices, {} faces (target edge",
        prepared.mesh.positions.len(),
        prepared.mesh.num_faces()
    );
    assert!(stdout.contains(&faces), "expected {faces:?} in\n{stdout}");
    assert!(stdout.contains("6.00 sigma"), "{stdout}");
    assert!(stdout.contains("over 3 runs"), "{stdout}");
}

#[test]
fn cli_offset_welds_a_cracked_input_before_preparing_it() {
    let dir = std::env::temp_dir().join(format!("wnoffset-crack-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A box whose top faces use their own copies of the vertices, 1e-9 away: a crack.
    let cube = wnoffset::mesh::box_mesh(DVec3::ZERO, DVec3::ONE, 3);
    let mut text = String::new();
    for p in &cube.positions {
        text += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for p in &cube.positions {
        text += &format!("v {} {} {}\n", p.x + 1e-9, p.y, p.z);
    }
    let n = cube.positions.len();
    for f in &cube.faces {
        let top = f.iter().all(|&v| cube.positions[v as usize].z == 1.0);
        let shift = if top { n } else { 0 };
        let [a, b, c] = f.map(|v| v as usize + shift + 1);
        text += &format!("f {a} {b} {c}\n");
    }
    let input = dir.join("cracked.obj");
    std::fs::write(&input, text).unwrap();
    let run = |extra: &[&str]| {
        wnoffset_cli()
            .args(["offset", input.to_str().unwrap(), "-o"])
            .arg(dir.join("out.obj"))
            .args(["--distance=1%", "--sigma", "0.05", "--quiet"])
            .args(extra)
            .output()
            .unwrap()
    };
    let strict = run(&["--no-prepare"]);
    let stderr = String::from_utf8_lossy(&strict.stderr);
    assert!(
        !strict.status.success() && stderr.contains("--weld"),
        "{stderr}"
    );
    let welded = run(&[]);
    let stderr = String::from_utf8_lossy(&welded.stderr);
    assert!(welded.status.success(), "{stderr}");
    assert!(stderr.contains("welding them"), "{stderr}");
    let out = wnoffset::mesh::load_mesh(dir.join("out.obj"), &LoadOptions::default()).unwrap();
    assert!(Topology::new(&out.mesh).is_closed(), "still cracked");
    std::fs::remove_dir_all(&dir).ok();
}

/// A unit-section bar along y whose edge at x = 1, z = 1 is chamfered by `w`:
/// the profile (0,0) (1,0) (1,1-w) (1-w,1) (0,1) extruded over y in [0, len],
/// one patch per profile side (the chamfer is patch 2) and per cap (5, 6).
fn chamfered_bar(w: f64, len: f64) -> TriMesh {
    let profile = [
        (0.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0 - w),
        (1.0 - w, 1.0),
        (0.0, 1.0),
    ];
    let mut positions = Vec::new();
    for y in [0.0, len] {
        for &(x, z) in &profile {
            positions.push(DVec3::new(x, y, z));
        }
    }
    let mut faces = Vec::new();
    let mut patches = Vec::new();
    for i in 0..5u32 {
        let j = (i + 1) % 5;
        faces.push([i, j, j + 5]);
        faces.push([i, j + 5, i + 5]);
        patches.extend([i, i]);
    }
    for k in 1..4u32 {
        faces.push([0, k + 1, k]);
        faces.push([5, 5 + k, 5 + k + 1]);
        patches.extend([5, 6]);
    }
    let mut m = TriMesh::new(positions, faces);
    if m.signed_volume() < 0.0 {
        for f in &mut m.faces {
            f.swap(1, 2);
        }
    }
    m.patches = Some(patches);
    m
}

/// A B-rep face far narrower than sigma (the 0.007-sigma chamfer of
/// NH-Rep 00007974_5) is merged into a neighbour, and its tiny end edges
/// collapse to one corner, so no sliver triangle remains; kept as a patch,
/// it forces slivers along its whole length.
#[test]
fn a_sub_sigma_chamfer_is_merged_instead_of_tiled_with_slivers() {
    let (w, len) = (1e-3, 10.0);
    let mesh = chamfered_bar(w, len);
    assert!(mesh.signed_volume() > 0.0, "the bar must face outward");
    let options = PrepareOptions {
        sigma_abs: Some(0.05),
        ..PrepareOptions::default()
    };
    let merged = prepare(&mesh, &options).unwrap();
    let r = &merged.report;
    assert_eq!(r.merged_slivers.len(), 1, "{r}");
    assert_eq!(r.merged_slivers[0].patch, 2);
    // The chamfer face is w sqrt 2 wide.
    assert!(
        (r.merged_slivers[0].width - w * 2f64.sqrt()).abs() < 1e-6,
        "{r}"
    );
    let mut ids = merged.mesh.patches.clone().unwrap();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 6, "seven patches less the merged one");
    let angle = min_angle_deg(&merged.mesh);
    assert!(angle >= 25.0, "min angle {angle} deg\n{r}");
    // The surface moves by no more than the chamfer's width.
    let d = surface_hausdorff(&mesh, &merged.mesh, 0.02);
    assert!(d < 2.0 * w, "Hausdorff {d}");
    assert!(Topology::new(&merged.mesh).is_closed());

    let kept = prepare(
        &mesh,
        &PrepareOptions {
            sliver_width: 0.0,
            ..options
        },
    )
    .unwrap();
    let angle = min_angle_deg(&kept.mesh);
    assert!(kept.report.merged_slivers.is_empty());
    assert!(
        angle < 10.0,
        "kept, the chamfer should force slivers: {angle} deg"
    );
}

/// NH-Rep 00007974_5's two side holes (radius 0.5, length 7.75) are
/// tessellated with chords spanning 90 to 120 degrees, which dip far inside
/// the cylinder, and its groove with two chords over 283 degrees. Prepared,
/// every vertex of the holes and the groove lies on the true cylinder and
/// their area is the cylinder's; onto the chords (primitive snapping off)
/// vertices sit down to 0.21 from the axis. No face folds over a hole.
#[test]
fn a_coarsely_tessellated_hole_is_remeshed_onto_its_cylinder() {
    let path = data_dir_file("gallery/NH-Rep__00007974_5.obj");
    let mesh = wnoffset::mesh::load_mesh(&path, &LoadOptions::default())
        .unwrap()
        .mesh;
    let major = mesh.major_axis();
    let radii = |m: &TriMesh, patch: u32| {
        let ids = m.patches.as_deref().unwrap();
        let axis = |p: DVec3| DVec3::new(0.0, p.y - 5.6, p.z + 11.15).length();
        let mut r: Vec<f64> = Vec::new();
        let mut area = 0.0;
        for (f, tri) in m.faces.iter().enumerate() {
            if ids[f] == patch {
                r.extend(tri.iter().map(|&v| axis(m.positions[v as usize])));
                area += 0.5 * m.face_cross(f).length();
            }
        }
        let (lo, hi) = r
            .iter()
            .fold((f64::MAX, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        (lo, hi, area)
    };
    let snapped = prepare(&mesh, &PrepareOptions::default()).unwrap();
    assert!(snapped.report.primitive_patches >= 6, "{}", snapped.report);
    let cylinder_area = std::f64::consts::TAU * 0.5 * 7.75;
    for patch in [13, 15] {
        let (lo, hi, area) = radii(&snapped.mesh, patch);
        assert!(
            (lo - 0.5).abs() < 1e-5 * major && (hi - 0.5).abs() < 1e-5 * major,
            "patch {patch}: radius {lo} .. {hi}"
        );
        assert!(
            (area / cylinder_area - 1.0).abs() < 0.01,
            "patch {patch}: area {area} against {cylinder_area}"
        );
    }
    // The groove along the bottom edge (patch 22, radius 0.5 about the line
    // y = 5.5, z = -84.5) is tessellated by three rulings only: two chords
    // over 283 degrees, which cut 24% of its area off.
    let groove = |m: &TriMesh| {
        let ids = m.patches.as_deref().unwrap();
        let mut r: Vec<f64> = Vec::new();
        let mut area = 0.0;
        for (f, tri) in m.faces.iter().enumerate() {
            if ids[f] == 22 {
                r.extend(tri.iter().map(|&v| {
                    let p = m.positions[v as usize];
                    (p.y - 5.5).hypot(p.z + 84.5)
                }));
                area += 0.5 * m.face_cross(f).length();
            }
        }
        let lo = r.iter().copied().fold(f64::MAX, f64::min);
        let hi = r.iter().copied().fold(0.0, f64::max);
        (lo, hi, area)
    };
    let groove_area = 0.5 * 283.3f64.to_radians() * 94.5;
    let (lo, hi, area) = groove(&snapped.mesh);
    assert!(
        (lo - 0.5).abs() < 1e-5 * major && (hi - 0.5).abs() < 1e-5 * major,
        "groove: radius {lo} .. {hi}"
    );
    assert!(
        (area / groove_area - 1.0).abs() < 0.01,
        "groove: area {area} against {groove_area}"
    );
    let (_, _, raw_area) = groove(&mesh);
    assert!(raw_area < 0.8 * groove_area, "raw groove area {raw_area}");
    assert!(min_angle_deg(&snapped.mesh) >= 25.0);
    // The snap moves the holes' rims outward by the chords' sag (up to 0.25,
    // more than the plane's edges next to them): the end planes' vertices
    // must be pushed along, not passed, or faces fold over the holes.
    assert_eq!(snapped.report.inverted_faces, 0, "{}", snapped.report);
    let topo = Topology::new(&snapped.mesh);
    let si = self_intersections(&snapped.mesh, &topo, None).unwrap();
    assert_eq!(si.num_pairs, 0, "prepared 00007974_5 intersects itself");
    let chords = prepare(
        &mesh,
        &PrepareOptions {
            primitive_tolerance: 0.0,
            ..PrepareOptions::default()
        },
    )
    .unwrap();
    assert_eq!(chords.report.primitive_patches, 0);
    let (lo, _, _) = radii(&chords.mesh, 13);
    assert!(lo < 0.3, "onto the chords the hole's vertices dip to {lo}");
}

/// `wnoffset info` marks the curved patches that preparation remeshes onto
/// their exact primitive: 00007974_5's side hole (vertices on several rulings)
/// and its groove (three rulings over 283 degrees) are; a plane is not.
#[test]
fn cli_info_marks_the_patches_prepare_snaps() {
    let run = wnoffset_cli()
        .arg("info")
        .arg(data_dir_file("gallery/NH-Rep__00007974_5.obj"))
        .output()
        .unwrap();
    assert!(run.status.success());
    let stdout = String::from_utf8_lossy(&run.stdout);
    let line = |id: &str| {
        stdout
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("patch {id:>5} ")))
            .unwrap_or_else(|| panic!("no line for patch {id}:\n{stdout}"))
            .to_string()
    };
    assert!(
        line("13").contains("exact (prepare snaps onto it)"),
        "{}",
        line("13")
    );
    assert!(
        line("22").contains("cylinder") && line("22").contains("exact (prepare snaps onto it)"),
        "{}",
        line("22")
    );
    assert!(
        line("2").contains("plane") && !line("2").contains("exact"),
        "{}",
        line("2")
    );
}

/// The curvature bounds are the user's to loosen: on a sphere twice as
/// large a turn per edge gives about a quarter of the faces, the chordal
/// bound on top of it shortens them again, and nonsense values are refused.
#[test]
fn the_curvature_bounds_set_the_edge_length_on_curved_patches() {
    let sphere = wnoffset::mesh::icosphere(2, 1.0);
    let options = |curvature_angle: f64, max_deviation: f64| PrepareOptions {
        sigma_abs: Some(0.2),
        curvature_angle,
        max_deviation,
        ..PrepareOptions::default()
    };
    let faces = |o: &PrepareOptions| prepare(&sphere, o).unwrap().mesh.num_faces();
    // Target 0.6; on radius 1 an edge turning by 15 degrees is 0.26 long,
    // by 30 degrees 0.52.
    let (fine, coarse) = (faces(&options(15.0, 0.0)), faces(&options(30.0, 0.0)));
    let ratio = fine as f64 / coarse as f64;
    assert!((3.0..7.0).contains(&ratio), "{fine} vs {coarse} faces");
    // A chord of 0.52 leaves the unit sphere by 0.52^2 / 8 = 0.034; allowing
    // 0.005 (of the major axis 2) asks for edges of sqrt(8 * 0.005) = 0.2.
    let chordal = faces(&options(30.0, 0.0025));
    println!(
        "sphere: {fine} faces at 15 degrees, {coarse} at 30, {chordal} at 30 with the chordal bound"
    );
    assert!(
        chordal as f64 > 1.5 * coarse as f64,
        "{chordal} vs {coarse}"
    );
    for bad in [
        options(0.0, 0.0),
        options(f64::NAN, 0.0),
        options(95.0, 0.0),
        options(15.0, -1.0),
    ] {
        let err = prepare(&sphere, &bad).unwrap_err().to_string();
        assert!(
            err.contains("curvature angle") || err.contains("deviation"),
            "{err}"
        );
    }
}
