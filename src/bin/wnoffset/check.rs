//! `wnoffset check`: the metrics of an offset (or of one mesh) as a short
//! table, and optionally the full report as JSON.

use crate::CheckArgs;
use crate::batch::{Done, Figures};
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;
use wnoffset::mesh::io::{read_mesh, write_atomic};
use wnoffset::mesh::{LoadOptions, Topology, TriMesh, prepare, suitability};
use wnoffset::metrics::Requirement;
use wnoffset::metrics::{
    CurveDeviation, DihedralDeviation, HausdorffOptions, MetricsOptions, SelfIntersections,
    Summary, VertexDistances, check_mesh_report, check_same_connectivity, compute_report,
    report_to_json, signed_dihedral_angle,
};
use wnoffset::offset::OffsetParams;

/// Runs `wnoffset check`: one mesh, an input and its offset, or a batch.
pub fn check(a: &CheckArgs) -> Result<()> {
    let requirements = crate::offset::parse_requirements(&a.require)?;
    let batch = a.offsets.is_some() || a.meshes.len() > 2 || a.meshes.iter().any(|m| m.is_dir());
    if !batch {
        let print = Printer(!a.quiet);
        let done = match a.meshes.as_slice() {
            [input] => check_one(a, input, &requirements, print)?,
            [input, output] => check_pair(a, input, output, &requirements, print)?,
            _ => anyhow::bail!("name a mesh, or an input and its offset"),
        };
        return done.single_file_exit();
    }
    if a.json.is_some() || a.dihedral_csv.is_some() || a.distance_csv.is_some() {
        anyhow::bail!(
            "--json, --dihedral-csv and --distance-csv name one file; a batch writes its figures to --summary"
        );
    }
    let files = crate::batch::expand_inputs(&a.meshes, a.batch.shard)?;
    let cancel = crate::interrupt::token();
    let rows = crate::batch::run_jobs(&files, a.batch.jobs, a.quiet, &cancel, |input| {
        let print = Printer(false);
        match &a.offsets {
            Some(dir) => {
                let output = offset_of(input, dir)?;
                check_pair(a, input, &output, &requirements, print)
            }
            None => check_one(a, input, &requirements, print),
        }
    });
    // `check.csv` (or `check-K-of-N.csv`) beside the offsets, else here.
    let name = crate::batch::summary_path(Path::new(""), a.batch.shard)
        .to_string_lossy()
        .replace("summary", "check");
    let summary = match (&a.batch.summary, &a.offsets) {
        (Some(path), _) => path.clone(),
        (None, Some(dir)) => dir.join(name),
        (None, None) => std::path::PathBuf::from(name),
    };
    crate::batch::write_summary(&summary, &rows)?;
    if !a.quiet {
        eprintln!("summary: {}", summary.display());
    }
    crate::batch::batch_exit(&rows)
}

/// The offset of `input` in `dir`: `<stem>.<ext>` with the input's
/// extension first, then any mesh format.
fn offset_of(input: &Path, dir: &Path) -> Result<std::path::PathBuf> {
    let stem = crate::batch::stem(input);
    let own = input
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    [own.as_str(), "obj", "ply", "off", "stl"]
        .iter()
        .map(|ext| dir.join(format!("{stem}.{ext}")))
        .find(|p| p.is_file())
        .with_context(|| {
            format!(
                "no offset of {} in {} (looked for {stem}.obj, .ply, .off, .stl)",
                input.display(),
                dir.display()
            )
        })
}

/// Prints the table's rows, or nothing (a batch's files).
#[derive(Clone, Copy)]
struct Printer(bool);

impl Printer {
    fn row(self, label: &str, value: &str) {
        if self.0 {
            row(label, value);
        }
    }
}

/// One mesh: self-intersections and triangle angles only.
fn check_one(a: &CheckArgs, path: &Path, requirements: &[Requirement], p: Printer) -> Result<Done> {
    // Report on what is there instead of refusing dirty meshes, as `info` does.
    let mut options = a.load.options();
    options.validate.allow_non_manifold = true;
    options.validate.allow_cracks = true;
    let loaded = crate::load(path, &options)?;
    let spinner = crate::progress::spinner(!p.0, "measuring");
    let report = check_mesh_report(&loaded.mesh, loaded.parts.as_deref());
    spinner.finish_and_clear();
    let report = report.with_context(|| format!("checking {}", path.display()))?;
    p.row("mesh", &describe(path, &loaded.mesh));
    p.row(
        "self-intersections",
        &intersections(&report.self_intersections),
    );
    p.row(
        "min angle",
        &format!(
            "{:.3} deg (p05 of face minima {:.3} deg)",
            report.quality.min_angle_deg, report.quality.p05_min_angle_deg
        ),
    );
    p.row(
        "time",
        &format!(
            "{:.0} ms",
            report.timings.self_intersections_ms + report.timings.other_ms
        ),
    );
    let verdicts = crate::batch::verdicts(requirements, |f| f.of_mesh(&report));
    for v in &verdicts {
        p.row("requirement", &v.to_string());
    }
    write_json(a, &[path], &report_to_json(&report)?, p)?;
    Ok(Done {
        faces: Some(loaded.mesh.num_faces()),
        figures: Figures::from_lookup(|f| f.of_mesh(&report)),
        verdicts,
        ..Done::default()
    })
}

/// An offset and its input: every metric.
fn check_pair(
    a: &CheckArgs,
    input_path: &Path,
    output_path: &Path,
    requirements: &[Requirement],
    p: Printer,
) -> Result<Done> {
    // The input is read as an offset command reads it (validated, with the
    // same repair flags); the output exactly as written, since any repair
    // would change the connectivity the comparison relies on.
    let mut input = crate::load(input_path, &a.load.options())?;
    let (output, warnings) = read_mesh(output_path, &LoadOptions::default())?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", output_path.display());
    }
    let prepared = check_same_connectivity(&input.mesh, &output).is_err()
        && as_offset_prepared_it(&mut input.mesh, input_path, a.feature_angle, &output)?;
    let major = input.mesh.major_axis();
    let target = a.target.map(|t| t.resolve(major));
    let options = MetricsOptions {
        feature_angle_deg: a.feature_angle,
        target,
        parts: input.parts.clone(),
        hausdorff: HausdorffOptions {
            min_random: a.samples,
            ..HausdorffOptions::default()
        },
    };
    let spinner = crate::progress::spinner(!p.0, "measuring");
    let r = compute_report(&input.mesh, &output, &options);
    spinner.finish_and_clear();
    let r = r.with_context(|| {
        format!(
            "comparing {} with {} (the output must be an offset of the input as loaded, after any repairs listed above; \
             for an output of `wnoffset offset --sigma S` on a prepared input, check against `wnoffset prepare INPUT --sigma S`)",
            output_path.display(),
            input_path.display()
        )
    })?;

    p.row("input", &describe(input_path, &input.mesh));
    if prepared {
        p.row(
            "",
            "prepared as `wnoffset offset` prepares it (default sigma): the output has that connectivity",
        );
    }
    p.row("output", &describe(output_path, &output));
    if let (Some(t), Some(spec)) = (target, a.target) {
        p.row("target", &format!("{t:.6} ({spec})"));
    }
    p.row("self-intersections", &intersections(&r.self_intersections));
    p.row("flipped faces", &r.flipped_faces.count.to_string());
    p.row(
        "dihedral deviation",
        &format!(
            "mean {:.3}  p95 {:.3}  max {:.3} deg over {} feature edges",
            r.dihedral.mean_deg, r.dihedral.p95_deg, r.dihedral.max_deg, r.dihedral.edges
        ),
    );
    if let Some(k) = &r.dihedral.kept {
        p.row(
            "  kept creases",
            &format!(
                "mean {:.3}  p95 {:.3}  max {:.3} deg over the {} the exact offset keeps ({} it swallows)",
                k.mean_deg, k.p95_deg, k.max_deg, k.edges, k.left_out
            ),
        );
    }
    let v = &r.dihedral.vs_offset;
    p.row(
        "  vs exact offset",
        &format!(
            "mean {:.3}  p95 {:.3}  max {:.3} deg against the angle the exact offset has at each crease ({} edges without one)",
            v.mean_deg, v.p95_deg, v.max_deg, v.left_out
        ),
    );
    if let Some(k) = &r.dihedral.vs_offset_kept {
        p.row(
            "    kept creases",
            &format!(
                "mean {:.3}  p95 {:.3}  max {:.3} deg",
                k.mean_deg, k.p95_deg, k.max_deg
            ),
        );
    }
    for c in r.dihedral.curves.iter().take(SHOWN_CURVES) {
        p.row(
            if c.rank == 0 { "  worst curves" } else { "" },
            &curve_line(c),
        );
    }
    p.row("smooth distance", &five(r.distance.smooth.summary.as_ref()));
    if let Some(rel) = &r.distance.smooth.relative {
        p.row("  / target", &five(Some(rel)));
    }
    if let Some(k) = &r.distance.smooth_kept {
        p.row(
            "  kept surface",
            &format!(
                "{} / target, without the {} smooth vertices the exact offset has no surface for",
                five(k.stats.relative.as_ref()),
                k.left_out
            ),
        );
    }
    let zone = &r.distance.miter_zone;
    if let Some(s) = &zone.summary {
        p.row(
            "miter zone",
            &format!(
                "{} smooth vertices past a crease; their distance to the mitered offset{}: {}",
                s.count,
                if zone.relative.is_some() {
                    " / target"
                } else {
                    ""
                },
                five(zone.relative.as_ref().or(Some(s)))
            ),
        );
    }
    let feature = &r.distance.feature;
    let mut fd = feature
        .summary
        .map_or("- (no feature vertices)".to_string(), |s| {
            format!("median {:.6} over {} vertices", s.median, s.count)
        });
    if let Some(rel) = &feature.relative {
        fd.push_str(&format!("  (/ target {:.4})", rel.median));
    }
    p.row("feature distance", &fd);
    p.row(
        "min angle",
        &format!(
            "output {:.3} deg, input {:.3} deg",
            r.output_quality.min_angle_deg, r.input_quality.min_angle_deg
        ),
    );
    if let Some(u) = &r.unsqueezed_quality {
        p.row(
            "  unsqueezed",
            &format!(
                "output {:.3} deg without the {} faces within {} ring of a swallowed crease",
                u.quality.min_angle_deg, u.squeezed_faces, u.rings
            ),
        );
    }
    let h = &r.hausdorff;
    p.row(
        "hausdorff",
        &format!(
            "{:.6} (output->input {:.6}, input->output {:.6}; {} + {} samples)",
            h.distance,
            h.a_to_b.max,
            h.b_to_a.max,
            samples(&h.a_to_b.sampling),
            samples(&h.b_to_a.sampling)
        ),
    );
    let t = &r.timings;
    p.row(
        "time",
        &format!(
            "{:.0} ms (intersections {:.0}, distances {:.0}, hausdorff {:.0})",
            t.self_intersections_ms + t.distance_ms + t.hausdorff_ms + t.other_ms,
            t.self_intersections_ms,
            t.distance_ms,
            t.hausdorff_ms
        ),
    );
    if let Some(path) = &a.dihedral_csv {
        refuse_checked_mesh(&[input_path, output_path], path, "--dihedral-csv")?;
        let csv = dihedral_csv(&input.mesh, &output, &r.dihedral);
        write_atomic(path, |w| w.write_all(csv.as_bytes()))?;
        p.row("dihedral csv", &path.display().to_string());
    }
    if let Some(path) = &a.distance_csv {
        refuse_checked_mesh(&[input_path, output_path], path, "--distance-csv")?;
        let csv = distance_csv(&input.mesh, &output, &r.distance);
        write_atomic(path, |w| w.write_all(csv.as_bytes()))?;
        p.row("distance csv", &path.display().to_string());
    }
    let verdicts = crate::batch::verdicts(requirements, |f| f.of_offset(&r));
    for v in &verdicts {
        p.row("requirement", &v.to_string());
    }
    write_json(a, &[input_path, output_path], &report_to_json(&r)?, p)?;
    Ok(Done {
        output: Some(output_path.to_path_buf()),
        faces: Some(output.num_faces()),
        figures: Figures::of(&r),
        verdicts,
        ..Done::default()
    })
}

/// Replaces `mesh` by its preparation when `wnoffset offset` at the default
/// sigma would have prepared it and `output` has the prepared connectivity;
/// whether it did. Why: an offset of an unsuitable input has the prepared
/// mesh's connectivity, so the per-vertex metrics need that mesh, which the
/// preparation (deterministic) gives again.
fn as_offset_prepared_it(
    mesh: &mut TriMesh,
    path: &Path,
    feature_angle: f64,
    output: &TriMesh,
) -> Result<bool> {
    let sigma = OffsetParams::default().sigma;
    if suitability(mesh, sigma * mesh.major_axis()).suitable {
        return Ok(false);
    }
    let options = crate::offset::offset_prepare_options(path, sigma, feature_angle, None);
    let prepared = prepare(mesh, &options)?.mesh;
    if check_same_connectivity(&prepared, output).is_err() {
        return Ok(false);
    }
    *mesh = prepared;
    Ok(true)
}

/// The feature curves `check` prints (the JSON has `metrics::WORST_CURVES`).
const SHOWN_CURVES: usize = 3;

/// A feature curve's share of the dihedral mean, its edges and where it lies.
fn curve_line(c: &CurveDeviation) -> String {
    let kept = c.kept.map_or(String::new(), |k| format!(" ({k} kept)"));
    let span = |k: usize| {
        if (c.max[k] - c.min[k]).abs() < 5e-4 * (1.0 + c.min[k].abs()) {
            format!("{:.3}", c.min[k])
        } else {
            format!("{:.3}..{:.3}", c.min[k], c.max[k])
        }
    };
    format!(
        "{:.3} of the mean: {} edges{kept}, mean {:.2}, max {:.2} deg, input angle {:.0}, at x {} y {} z {}",
        c.share_deg,
        c.edges,
        c.mean_deg,
        c.max_deg,
        c.angle_in_deg,
        span(0),
        span(1),
        span(2)
    )
}

/// One line per measured feature edge (`DihedralDeviation::per_edge`), in
/// the topology both meshes share; when the report had a target, whether
/// the exact offset keeps the crease (`kept`: 1 or 0, `metrics::kept_creases`);
/// `vs_offset`: the deviation from the exact offset's angle at the crease
/// (`metrics::offset_crease_angles`), empty where it has none; `curve`: the
/// rank of the edge's feature curve by its share of the mean (0: the worst,
/// `metrics::crease_curves`).
fn dihedral_csv(input: &TriMesh, output: &TriMesh, d: &DihedralDeviation) -> String {
    let topo = Topology::new(input);
    let vs_offset: std::collections::HashMap<u32, f64> =
        d.per_edge_vs_offset.iter().copied().collect();
    let patch = |f: Option<&u32>| {
        f.and_then(|&f| input.patches.as_ref()?.get(f as usize).copied())
            .map_or(String::new(), |p| p.to_string())
    };
    let mut csv = String::from(
        "edge,a,b,x,y,z,patch_f,patch_g,angle_in,angle_out,deviation,kept,vs_offset,curve\n",
    );
    for (i, &(e, deviation)) in d.per_edge.iter().enumerate() {
        let vs = vs_offset
            .get(&e)
            .map_or(String::new(), |v| format!("{v:.6}"));
        let e = e as usize;
        let [a, b] = topo.edge(e);
        let mid = 0.5 * (input.positions[a as usize] + input.positions[b as usize]);
        let faces = topo.edge_faces(e);
        let angle = |m: &TriMesh| signed_dihedral_angle(m, &topo, e).unwrap_or(f64::NAN);
        csv.push_str(&format!(
            "{e},{a},{b},{},{},{},{},{},{:.6},{:.6},{deviation:.6},{},{vs},{}\n",
            mid.x,
            mid.y,
            mid.z,
            patch(faces.first()),
            patch(faces.get(1)),
            angle(input),
            angle(output),
            d.per_edge_kept
                .as_ref()
                .and_then(|k| k.get(i))
                .map_or(String::new(), |&k| u8::from(k).to_string()),
            d.per_edge_curve
                .get(i)
                .map_or(String::new(), |c| c.to_string()),
        ));
    }
    csv
}

/// One line per vertex of `output` (same vertex ids as `input`): both
/// positions, the class its distance is summarised in, the distance that
/// class uses (`VertexDistances::mitered` in the miter zone, else the signed
/// distance), that over the target, and `kept` (1 or 0, with a target).
fn distance_csv(input: &TriMesh, output: &TriMesh, d: &VertexDistances) -> String {
    let mut csv =
        String::from("vertex,x_in,y_in,z_in,x_out,y_out,z_out,class,distance,relative,kept\n");
    for (v, (p, q)) in input.positions.iter().zip(&output.positions).enumerate() {
        let signed = d.signed.get(v).copied().unwrap_or(f64::NAN);
        let mitered = d.mitered.get(v).copied().flatten();
        let class = d
            .class
            .get(v)
            .copied()
            .flatten()
            .map_or("unused", |c| c.name());
        let distance = mitered.unwrap_or(signed);
        let relative = d
            .target
            .map_or(String::new(), |t| format!("{:.6}", distance / t));
        let kept = d
            .kept
            .get(v)
            .map_or(String::new(), |&k| u8::from(k).to_string());
        csv.push_str(&format!(
            "{v},{},{},{},{},{},{},{class},{distance:.9},{relative},{kept}\n",
            p.x, p.y, p.z, q.x, q.y, q.z
        ));
    }
    csv
}

/// Prints one aligned `label  value` line.
fn row(label: &str, value: &str) {
    println!("{label:<20}{value}");
}

fn describe(path: &Path, mesh: &TriMesh) -> String {
    format!(
        "{} ({} vertices, {} faces)",
        path.display(),
        mesh.num_vertices(),
        mesh.num_faces()
    )
}

fn samples(s: &wnoffset::metrics::Sampling) -> usize {
    s.vertices + s.barycentres + s.random
}

fn intersections(s: &SelfIntersections) -> String {
    let (what, one) = match s.grouping {
        wnoffset::metrics::Grouping::Components => ("components", "component"),
        wnoffset::metrics::Grouping::Parts => ("parts", "part"),
    };
    format!(
        "{} faces, {} pairs, {} crossing ({} within {what}, {} between; {} {one} pairs in contact, {} crossing)",
        s.num_faces,
        s.num_pairs,
        s.num_crossing_pairs,
        s.pairs_within(),
        s.pairs_between(),
        s.between_groups.len(),
        s.crossing_group_pairs()
    )
}

fn five(s: Option<&Summary>) -> String {
    s.map_or("- (no vertices)".to_string(), |s| {
        format!(
            "min {:.6}  p05 {:.6}  median {:.6}  p95 {:.6}  max {:.6}",
            s.min, s.p05, s.median, s.p95, s.max
        )
    })
}

/// Never write over a mesh being checked.
fn refuse_checked_mesh(checked: &[&Path], path: &Path, flag: &str) -> Result<()> {
    let same = |p: &Path| {
        std::fs::canonicalize(p)
            .ok()
            .is_some_and(|c| std::fs::canonicalize(path).ok() == Some(c))
    };
    if checked.iter().any(|c| same(c)) {
        anyhow::bail!(
            "{flag} {} names a mesh being checked; choose another file",
            path.display()
        );
    }
    Ok(())
}

/// Writes the JSON through a temporary file and a rename, when asked.
fn write_json(a: &CheckArgs, checked: &[&Path], json: &str, p: Printer) -> Result<()> {
    if let Some(path) = &a.json {
        refuse_checked_mesh(checked, path, "--json")?;
        write_atomic(path, |w| w.write_all(json.as_bytes()))?;
        p.row("json", &path.display().to_string());
    }
    Ok(())
}
