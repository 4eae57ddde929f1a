//! Per-part control: fixed parts do not move at all, the others reach their
//! own distances (through the per-sample expected offsets o_i).

use glam::DVec3;
use std::collections::BTreeMap;
mod common;

use wnoffset::mesh::{LoadOptions, TriMesh, box_mesh, load_mesh};
use wnoffset::offset::{CancelToken, Controls, Distance, NoProgress, OffsetParams, Offsetter};
use wnoffset::spatial::SurfaceLocator;

/// Two boxes side by side, part 0 on the left, part 1 on the right.
fn two_boxes() -> (TriMesh, Vec<u32>) {
    let a = box_mesh(DVec3::new(-0.5, -0.2, -0.2), DVec3::new(-0.1, 0.2, 0.2), 8);
    let b = box_mesh(DVec3::new(0.1, -0.2, -0.2), DVec3::new(0.5, 0.2, 0.2), 8);
    let mut mesh = a.clone();
    mesh.append(&b);
    let parts = (0..mesh.num_faces())
        .map(|f| u32::from(f >= a.num_faces()))
        .collect();
    (mesh, parts)
}

/// Median distance of part `p`'s vertices to part `p` of the input.
fn median_distance(input: &TriMesh, out: &TriMesh, parts: &[u32], p: u32) -> f64 {
    let faces: Vec<[u32; 3]> = input
        .faces
        .iter()
        .zip(parts)
        .filter(|(_, q)| **q == p)
        .map(|(f, _)| *f)
        .collect();
    let sub = TriMesh::new(input.positions.clone(), faces.clone());
    let locator = SurfaceLocator::new(&sub);
    let mut verts: Vec<u32> = faces.iter().flatten().copied().collect();
    verts.sort_unstable();
    verts.dedup();
    let mut d: Vec<f64> = verts
        .iter()
        .filter_map(|&v| {
            locator
                .closest(out.positions[v as usize])
                .map(|c| c.distance)
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn run(
    mesh: &TriMesh,
    controls: &Controls,
    distance: f64,
) -> (TriMesh, wnoffset::offset::OffsetReport) {
    let params = OffsetParams {
        distance: Distance::Absolute(distance),
        sigma: 0.025,
        ..OffsetParams::default()
    };
    let mut run = Offsetter::with_controls(mesh, &params, controls).unwrap();
    run.run(&mut NoProgress, &CancelToken::new()).unwrap();
    eprintln!(
        "targets {:?}, measured {:?}",
        run.report().group_targets,
        run.report().measured_groups
    );
    (run.mesh(), run.report().clone())
}

#[test]
fn a_fixed_part_stays_bit_for_bit_while_the_other_offsets() {
    let (mesh, parts) = two_boxes();
    let d = 0.04;
    let controls = Controls {
        groups: Some(parts.clone()),
        fixed: [0].into(),
        ..Controls::default()
    };
    let (out, _) = run(&mesh, &controls, d);
    for (f, face) in mesh.faces.iter().enumerate() {
        if parts[f] == 0 {
            for &v in face {
                let (p, q) = (mesh.positions[v as usize], out.positions[v as usize]);
                assert_eq!(
                    p.to_array().map(f64::to_bits),
                    q.to_array().map(f64::to_bits)
                );
            }
        }
    }
    let m = median_distance(&mesh, &out, &parts, 1);
    eprintln!("part 1 median {m:.6} for {d}");
    assert!((m - d).abs() < 0.02 * d, "part 1 median {m}");
}

#[test]
fn each_part_reaches_its_own_distance() {
    let (mesh, parts) = two_boxes();
    let controls = Controls {
        groups: Some(parts.clone()),
        distances: BTreeMap::from([(0, Distance::Absolute(0.02)), (1, Distance::Absolute(0.05))]),
        ..Controls::default()
    };
    let (out, report) = run(&mesh, &controls, 0.0);
    for (p, d) in [(0, 0.02), (1, 0.05)] {
        let m = median_distance(&mesh, &out, &parts, p);
        eprintln!("part {p} median {m:.6} for {d}");
        assert!((m - d).abs() < 0.02 * d, "part {p} median {m} for {d}");
        // The report measures the part's smooth-region vertices, this all
        // of them: edge and corner vertices sit a little off the median.
        let reported = report.measured_groups.last().unwrap()[&p];
        assert!(
            (reported - m).abs() < 5e-3 * d,
            "reported {reported} vs {m}"
        );
    }
}

/// The check on a real assembly: pythonocc-demos as1 (18 parts by
/// its `.partid`) offset outward by 1% of the major axis with part 11 fixed.
/// Part 11's vertices keep their positions bit for bit (max displacement 0),
/// and every other part's vertices reach a median distance to their own
/// part's input surface within 2% of the target. Unprepared, like the CLI
/// with `--no-prepare`, so the parts keep their ids and connectivity.
#[test]
#[ignore = "slow: an assembly offset (about a minute)"]
fn as1_with_a_fixed_part() {
    let path = require_data!("assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj");
    let loaded = load_mesh(&path, &LoadOptions::default()).unwrap();
    let parts = loaded.parts.clone().expect("as1 has a .partid");
    let mesh = loaded.mesh;
    let d = 0.01 * mesh.major_axis();
    let controls = Controls {
        groups: Some(parts.clone()),
        fixed: [11].into(),
        ..Controls::default()
    };
    let params = OffsetParams {
        distance: Distance::Relative(0.01),
        ..OffsetParams::default()
    };
    let mut run = Offsetter::with_controls(&mesh, &params, &controls).unwrap();
    run.run(&mut NoProgress, &CancelToken::new()).unwrap();
    let out = run.mesh();
    let mut moved = 0.0f64;
    for (f, face) in mesh.faces.iter().enumerate() {
        if parts[f] == 11 {
            for &v in face {
                moved = moved.max(mesh.positions[v as usize].distance(out.positions[v as usize]));
            }
        }
    }
    eprintln!("part 11: max displacement {moved:e}");
    assert_eq!(moved, 0.0, "the fixed part moved");
    let mut ids: Vec<u32> = parts.clone();
    ids.sort_unstable();
    ids.dedup();
    let mut misses = Vec::new();
    for p in ids.into_iter().filter(|&p| p != 11) {
        let m = median_distance(&mesh, &out, &parts, p);
        eprintln!("part {p}: median distance {:.4} of the target", m / d);
        if (m / d - 1.0).abs() > 0.02 {
            misses.push(format!("part {p}: {:.4} of d", m / d));
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

/// Per-group control measures each group where the exact offset keeps its
/// surface, as the whole run does (`offset_engine.rs`' narrow gaps): group
/// 0 is three plates 0.02 apart whose facing faces, two thirds of its
/// smooth vertices, the exact offset by 0.02 swallows; group 1 a box apart
/// from them, offset by 0.01. Group 0 then measures its outer faces, which
/// reach 0.02; measured over all its vertices it would read about half of
/// that and a compensating step would push the outer faces past it.
#[test]
fn a_group_is_measured_where_its_exact_offset_keeps_surface() {
    let mut mesh = common::plate_stack(&[0.0, 0.12, 0.24], 0.1);
    let plates = mesh.num_faces();
    mesh.append(&box_mesh(
        DVec3::new(1.3, 0.3, 0.0),
        DVec3::new(1.7, 0.7, 0.34),
        8,
    ));
    let parts: Vec<u32> = (0..mesh.num_faces())
        .map(|f| u32::from(f >= plates))
        .collect();
    let controls = Controls {
        groups: Some(parts),
        distances: BTreeMap::from([(1, Distance::Absolute(0.01))]),
        ..Controls::default()
    };
    let d = 0.02;
    let params = OffsetParams {
        distance: Distance::Absolute(d),
        sigma: 0.01,
        ..OffsetParams::default()
    };
    let mut run = Offsetter::with_controls(&mesh, &params, &controls).unwrap();
    run.run(&mut NoProgress, &CancelToken::new()).unwrap();
    let out = run.mesh();
    let measured = run.report().measured_groups.last().unwrap()[&0];
    let outer = common::outer_faces_offset(&mesh, &out, 0.0, 0.34);
    eprintln!(
        "group 0 measured {measured:.5}, outer faces {outer:.5} (target {d}), {} steps",
        run.report().steps.len()
    );
    assert!((measured - d).abs() <= 0.02 * d, "measured {measured}");
    assert!((outer - d).abs() <= 0.02 * d, "outer faces at {outer}");
}
