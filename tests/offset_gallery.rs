//! The engine on real CAD parts (heavy: minutes each on 2 cores, so `#[ignore]`;
//! run with `cargo test --release --test offset_gallery -- --ignored`).
//! `scripts/gallery.sh` runs the same on every model and writes docs/RESULTS.md.

mod common;

use common::load_unit;
use wnoffset::mesh::{PrepareOptions, prepare, suitability};
use wnoffset::metrics::{MetricsOptions, compute_report};
use wnoffset::offset::{CancelToken, Distance, NoProgress, OffsetParams, offset};

fn check(rel: &str, distance: f64) {
    let Some(raw) = load_unit(rel) else {
        return;
    };
    // As `wnoffset offset` does: raw CAD tessellations (needles) are prepared
    // first, and connectivity is then kept from the prepared mesh.
    let sigma = OffsetParams::default().sigma;
    let mesh = if suitability(&raw, sigma * raw.major_axis()).suitable {
        raw
    } else {
        let options = PrepareOptions {
            sigma,
            ..PrepareOptions::default()
        };
        prepare(&raw, &options).unwrap().mesh
    };
    let params = OffsetParams {
        distance: Distance::Relative(distance),
        ..OffsetParams::default()
    };
    let (out, report) = offset(&mesh, &params, &mut NoProgress, &CancelToken::new()).unwrap();
    assert_eq!(out.faces, mesh.faces, "connectivity kept");
    assert!(out.positions.iter().all(|p| p.is_finite()), "no NaN");
    let options = MetricsOptions {
        target: Some(report.target),
        ..MetricsOptions::default()
    };
    let m = compute_report(&mesh, &out, &options).unwrap();
    let rel_smooth = m.distance.smooth.relative.unwrap();
    eprintln!(
        "{rel} @ {distance}: flipped {}, dihedral mean {:.3} p95 {:.3} (kept creases {:.3}), feature distance / target min {:.3}, smooth distance / target median {:.4} p05 {:.4} p95 {:.4}, self-intersecting faces {}",
        m.flipped_faces.count,
        m.dihedral.mean_deg,
        m.dihedral.p95_deg,
        m.dihedral.kept.as_ref().map_or(f64::NAN, |k| k.mean_deg),
        m.distance.feature.relative.map_or(f64::NAN, least_ratio),
        rel_smooth.median,
        rel_smooth.p05,
        rel_smooth.p95,
        m.self_intersections.num_faces
    );
    assert_eq!(m.flipped_faces.count, 0, "flipped faces");
    assert_eq!(m.self_intersections.num_faces, 0, "self-intersecting faces");
    // Over the creases the exact offset keeps: where an inward offset
    // swallows a chamfer's tip, the exact offset has no crease there to keep
    // (on the nut at -2%, 233 of its 971 feature edges).
    let kept = m.dihedral.kept.as_ref().expect("a target was given");
    assert!(
        kept.mean_deg < 1.0,
        "dihedral deviation mean over the kept creases {}",
        kept.mean_deg
    );
    // No feature vertex is left behind near the input (a region the guard
    // held at its start every step: the nut's chamfer tips at -2% stood as
    // fins at 0.002 of the distance before the guard carried them along).
    // (For an inward target the smallest ratio is the summary's max.)
    let least = least_ratio(m.distance.feature.relative.unwrap());
    assert!(least >= 0.5, "a feature vertex at {least} x target");
    assert!(
        (rel_smooth.median - 1.0).abs() <= 0.01,
        "smooth-region median distance {} x target",
        rel_smooth.median
    );
}

/// The smallest distance / target of a summary of such ratios.
fn least_ratio(relative: wnoffset::metrics::Summary) -> f64 {
    relative.min.min(relative.max)
}

#[test]
#[ignore = "minutes on 2 cores; run with --ignored"]
fn fandisk_outward_2_percent() {
    check("gallery/libigl-tutorial-data__fandisk.off", 0.02);
}

#[test]
#[ignore = "minutes on 2 cores; run with --ignored"]
fn fandisk_inward_2_percent() {
    check("gallery/libigl-tutorial-data__fandisk.off", -0.02);
}

#[test]
#[ignore = "minutes on 2 cores; run with --ignored"]
fn nut_outward_2_percent() {
    check("gallery/NH-Rep__00000006.obj", 0.02);
}

#[test]
#[ignore = "minutes on 2 cores; run with --ignored"]
fn nut_inward_2_percent() {
    check("gallery/NH-Rep__00000006.obj", -0.02);
}
