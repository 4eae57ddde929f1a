//! Preparation of raw CAD input: repairs, feature-preserving isotropic
//! remeshing, and the suitability check (src/mesh/prepare.rs, remesh.rs).
//!
//! Each raw tessellation (and the unwelded STL) must come out with a
//! minimum angle of at least 25 degrees, the same surface and feature
//! curves (Hausdorff below 1e-3 of the major axis), faces on their own
//! patch, and the same closedness and genus.

mod common;

use common::data_dir;
use glam::DVec3;
use std::path::Path;
use wnoffset::mesh::io::read_mesh;
use wnoffset::mesh::project::{SegmentProjector, TriangleProjector};
use wnoffset::mesh::{
    EdgeKind, LoadOptions, PrepareOptions, Prepared, Topology, TriMesh, classify_edges, prepare,
    suitability,
};

/// The files the preparation must handle.
const RAW: [&str; 4] = [
    "raw/flange_occ_raw.obj",
    "raw/hinge_block_occ_raw.obj",
    "raw/stepped_shaft_occ_raw.obj",
    "dirty/trimesh__featuretype.STL",
];

/// Reads a data file exactly as stored (no validation: preparation repairs).
fn read_raw(rel: &str) -> TriMesh {
    let path = data_dir().join(rel);
    read_mesh(&path, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .0
}

/// Points on a mesh: vertices, barycentres, and a deterministic lattice of
/// barycentric points per face, at least `per_area` points per unit area.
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
                patch_distance = patch_distance.max(proj.distance(out.face_centroid(f), &mut stack));
            }
        }
        // No face may carry a patch id the input does not have.
        assert!(
            pout.iter().all(|id| ids.binary_search(id).is_ok()),
            "new patch ids appeared"
        );
    }
    Figures {
        min_angle: wnoffset::mesh::min_angle_deg(out),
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

#[test]
#[ignore]
fn diagnose_worst_faces() {
    for rel in RAW {
        let raw = read_raw(rel);
        let prepared = prepare(&raw, &PrepareOptions::default()).unwrap();
        let m = &prepared.mesh;
        let topo = Topology::new(m);
        let kinds = classify_edges(m, &topo, 30.0);
        let mut fdeg = vec![0; m.num_vertices()];
        for (e, k) in kinds.iter().enumerate() {
            if *k != EdgeKind::Smooth {
                for v in topo.edge(e) {
                    fdeg[v as usize] += 1;
                }
            }
        }
        let mut worst: Vec<(f64, usize)> = (0..m.num_faces())
            .map(|f| {
                let t = m.triangle(f);
                let a = wnoffset::metrics::triangle_angles(&t).unwrap();
                (a[0].min(a[1]).min(a[2]), f)
            })
            .collect();
        worst.sort_by(|a, b| a.0.total_cmp(&b.0));
        let bad = worst.iter().filter(|w| w.0 < 25.0).count();
        println!("== {rel}: {bad} faces below 25 deg");
        for &(a, f) in worst.iter().take(12) {
            let vs = m.faces[f];
            let degs: Vec<i32> = vs.iter().map(|&v| fdeg[v as usize]).collect();
            let vals: Vec<usize> = vs.iter().map(|&v| topo.vertex_neighbors(v as usize).len()).collect();
            let t = m.triangle(f);
            let l: Vec<f64> = (0..3).map(|i| t[i].distance(t[(i + 1) % 3]) / prepared.report.target_edge).collect();
            println!("  {a:.2} deg face {f}: feature degree {degs:?} valence {vals:?} edges/L {l:.2?}");
        }
    }
}

#[test]
#[ignore]
fn diagnose_featuretype() {
    let rel = "dirty/trimesh__featuretype.STL";
    let raw = read_raw(rel);
    let prepared = prepare(&raw, &PrepareOptions::default()).unwrap();
    let repaired = prepare(&raw, &PrepareOptions { remesh: false, ..PrepareOptions::default() }).unwrap().mesh;
    let fi = feature_segments(&repaired, 30.0);
    let fo = feature_segments(&prepared.mesh, 30.0);
    println!("feature segments in {} out {}", fi.len(), fo.len());
    let pi = SegmentProjector::new(fi.clone());
    let po = SegmentProjector::new(fo.clone());
    let mut st = Vec::new();
    let mut worst_out: Vec<(f64, DVec3)> = fo.iter().map(|s| { let m = 0.5 * (s[0] + s[1]); (pi.distance(m, &mut st), m) }).collect();
    worst_out.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("out features far from input features: {:?}", &worst_out[..8]);
    let mut worst_in: Vec<(f64, DVec3)> = fi.iter().map(|s| { let m = 0.5 * (s[0] + s[1]); (po.distance(m, &mut st), m) }).collect();
    worst_in.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("input features far from output features: {:?}", &worst_in[..8]);
    let to = TriangleProjector::new((0..prepared.mesh.num_faces()).map(|f| prepared.mesh.triangle(f)).collect());
    let mut w: Vec<(f64, DVec3)> = surface_points(&repaired, 0.01).into_iter().map(|p| (to.distance(p, &mut st), p)).collect();
    w.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("input far from output: {:?}", &w[..5]);
    // curvature: input dihedral of smooth edges
    let topo = Topology::new(&repaired);
    let mut d: Vec<(f64, f64)> = (0..topo.num_edges()).filter_map(|e| wnoffset::mesh::dihedral_angle(&repaired, &topo, e).map(|a| (a, {let [x,y]=topo.edge(e); repaired.positions[x as usize].distance(repaired.positions[y as usize])}))).filter(|x| x.0 < 30.0).collect();
    d.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("largest smooth dihedrals: {:?}", &d[..10]);
}

#[test]
#[ignore]
fn diagnose_one() {
    let rel = std::env::var("PREP_FILE").unwrap_or("raw/flange_occ_raw.obj".into());
    let raw = read_raw(&rel);
    let prepared = prepare(&raw, &PrepareOptions::default()).unwrap();
    println!("{}", prepared.report);
}
