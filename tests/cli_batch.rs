//! The command line in pipelines: batches over several files, shards,
//! requirements with their exit status, Ctrl-C, and garbled input refused
//! early. Procedural meshes at a coarse sigma keep each offset to a second.

mod common;

use glam::DVec3;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};
use wnoffset::mesh::io::read_mesh;
use wnoffset::mesh::{LoadOptions, Topology, box_mesh, icosphere, save_mesh};

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wnoffset-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Three small closed meshes in `dir/in`: two boxes and a sphere.
fn three_meshes(dir: &Path) -> PathBuf {
    let inputs = dir.join("in");
    std::fs::create_dir_all(&inputs).unwrap();
    save_mesh(
        inputs.join("box.obj"),
        &box_mesh(DVec3::ZERO, DVec3::new(1.0, 0.8, 0.6), 8),
    )
    .unwrap();
    save_mesh(
        inputs.join("slab.obj"),
        &box_mesh(DVec3::ZERO, DVec3::new(1.0, 1.0, 0.5), 8),
    )
    .unwrap();
    save_mesh(inputs.join("ball.obj"), &icosphere(3, 0.5)).unwrap();
    inputs
}

/// A coarse sigma for the procedural meshes: their edges are then a few
/// sigma, so nothing is prepared and each offset takes a moment.
const SIGMA: &str = "--sigma=0.04";

/// The summary's data rows (header left out).
fn summary_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.starts_with("input,output,outcome,exit_code"),
        "{header}"
    );
    lines.map(split_csv).collect()
}

/// One CSV line's cells (quoted cells may hold commas and doubled quotes).
fn split_csv(line: &str) -> Vec<String> {
    let mut cells = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                cells.last_mut().unwrap().push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => cells.push(String::new()),
            _ => cells.last_mut().unwrap().push(c),
        }
    }
    cells
}

/// `wnoffset offset INPUTS --out-dir OUT` by 2% at [`SIGMA`], quiet, with
/// `extra` flags.
fn offset_batch(inputs: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    common::wnoffset_cli()
        .args(["offset", "--distance=2%", SIGMA, "--quiet"])
        .args(extra)
        .arg(inputs)
        .arg("--out-dir")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn a_batch_with_two_jobs_writes_every_output_and_a_summary_row_each() {
    let dir = scratch("batch");
    let inputs = three_meshes(&dir);
    let out = dir.join("out");
    let run = offset_batch(&inputs, &out, &["--jobs=2"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for name in ["box", "slab", "ball"] {
        let (mesh, _) =
            read_mesh(&out.join(format!("{name}.obj")), &LoadOptions::default()).unwrap();
        assert!(mesh.num_faces() > 0);
        assert!(out.join(format!("{name}.json")).is_file());
        assert!(out.join(format!("{name}.log")).is_file());
    }
    let rows = summary_rows(&out.join("summary.csv"));
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert!(rows.iter().all(|r| r[2] == "ok" && r[3] == "0"), "{rows:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().map(Vec::len), Some(3));
    // Run again: every output exists, so every file is skipped.
    let again = offset_batch(&inputs, &out, &[]);
    assert!(again.status.success());
    let rows = summary_rows(&out.join("summary.csv"));
    assert!(rows.iter().all(|r| r[2] == "skipped"), "{rows:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_garbage_file_fails_alone_and_the_others_finish() {
    let dir = scratch("garbage");
    let inputs = three_meshes(&dir);
    std::fs::remove_file(inputs.join("slab.obj")).unwrap();
    std::fs::write(
        inputs.join("junk.obj"),
        "v 1 2\nf 1 2 x\nthis is not a mesh\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = offset_batch(&inputs, &out, &["--jobs=2"]);
    // Bad input: status 2, after the other two files are done.
    assert_eq!(
        run.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows = summary_rows(&out.join("summary.csv"));
    assert_eq!(rows.len(), 3);
    for r in &rows {
        if r[0].ends_with("junk.obj") {
            assert_eq!(r[2], "failed", "{r:?}");
            assert_eq!(r[3], "2", "{r:?}");
            assert!(r.last().is_some_and(|e| e.contains("junk.obj")), "{r:?}");
        } else {
            assert_eq!(r[2], "ok", "{r:?}");
        }
    }
    assert!(out.join("box.obj").is_file() && out.join("ball.obj").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shards_cover_every_input_exactly_once() {
    let dir = scratch("shards");
    let inputs = dir.join("in");
    std::fs::create_dir_all(&inputs).unwrap();
    for k in 0..7 {
        let size = 1.0 + 0.1 * k as f64;
        save_mesh(
            inputs.join(format!("part{k}.obj")),
            &box_mesh(DVec3::ZERO, DVec3::splat(size), 2),
        )
        .unwrap();
    }
    let mut seen = Vec::new();
    for shard in ["1/2", "2/2"] {
        let summary = dir.join(format!("check-{}.csv", shard.replace('/', "-")));
        let run = common::wnoffset_cli()
            .args(["check", "--quiet", "--shard", shard])
            .arg(&inputs)
            .arg("--summary")
            .arg(&summary)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let rows = summary_rows(&summary);
        assert!(
            !rows.is_empty() && rows.len() < 7,
            "shard {shard}: {rows:?}"
        );
        seen.extend(rows.into_iter().map(|r| r[0].clone()));
    }
    seen.sort();
    let mut all: Vec<String> = (0..7)
        .map(|k| inputs.join(format!("part{k}.obj")).display().to_string())
        .collect();
    all.sort();
    assert_eq!(seen, all);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_require_exits_one_on_a_miss_and_zero_when_met() {
    let dir = scratch("require");
    let inputs = three_meshes(&dir);
    let input = inputs.join("box.obj");
    let output = dir.join("box-offset.obj");
    common::run_ok(
        common::wnoffset_cli()
            .args(["offset", "--distance=2%", SIGMA, "--quiet"])
            .arg(&input)
            .arg("-o")
            .arg(&output),
    );
    let check = |offset: &Path, require: &str| {
        common::wnoffset_cli()
            .args(["check", "--quiet", "--target=2%", "--require", require])
            .arg(&input)
            .arg(offset)
            .output()
            .unwrap()
    };
    let met = check(
        &output,
        "self_intersections==0,flipped==0,p05>=0.98,p95<=1.02",
    );
    assert_eq!(
        met.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&met.stderr)
    );
    // The input as its own "offset" has moved nowhere: its distances are 0.
    let missed = check(&input, "self_intersections==0,p05>=0.98");
    assert_eq!(missed.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&missed.stderr);
    assert!(stderr.contains("MISSED: p05>=0.98"), "{stderr}");
    assert!(!stderr.contains("MISSED: self_intersections"), "{stderr}");
    // A requirement that cannot be read is a usage error.
    assert_eq!(check(&output, "wobble<1").status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Ctrl-C after the first step: the last finished step is saved as a valid
/// mesh with the input's connectivity, the report says partial, status 130.
#[cfg(unix)]
#[test]
fn sigint_after_the_first_step_saves_it_and_exits_130() {
    let dir = scratch("sigint");
    let input = dir.join("ball.obj");
    let ball = icosphere(4, 0.5);
    save_mesh(&input, &ball).unwrap();
    let output = dir.join("partial.obj");
    let json = dir.join("partial.json");
    let mut child = common::wnoffset_cli()
        .args(["offset", "--distance=6%", SIGMA])
        .arg(&input)
        .arg("-o")
        .arg(&output)
        .arg("--json")
        .arg(&json)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // With stderr not a terminal, each finished step is a line.
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    let start = Instant::now();
    loop {
        let line = lines
            .next()
            .expect("offset ended before its first step")
            .unwrap();
        if line.starts_with("step 1/") {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "no step line");
    }
    let pid = libc::pid_t::try_from(child.id()).unwrap();
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{rest:?}");
    let (mesh, _) = read_mesh(&output, &LoadOptions::default()).unwrap();
    assert_eq!(mesh.faces, ball.faces);
    assert!(Topology::new(&mesh).is_closed());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["partial"], serde_json::json!(true));
    let finished = report["finished_steps"].as_u64().unwrap();
    assert!(finished >= 1, "{report}");
    // The saved mesh moved outward by the steps it finished, no further.
    let radius =
        mesh.positions.iter().map(|p| p.length()).sum::<f64>() / mesh.num_vertices() as f64;
    assert!(radius > 0.5, "mean radius {radius}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A copy of trimesh__groups.obj with two `v` lines inserted (every later
/// face index then names the wrong vertex) and one face line blanked loads,
/// but `prepare` and `offset` refuse it at once, naming what is wrong.
#[test]
fn a_garbled_file_is_refused_within_seconds() {
    let dir = scratch("garbled");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/trimesh__groups.obj");
    let text = std::fs::read_to_string(source).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.splice(1218..1218, ["v 0.5 0.5 0.5", "v -0.5 0.25 1.0"]);
    let faces: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with("f "))
        .collect();
    lines[faces[faces.len() / 2]] = "";
    let garbled = dir.join("garbled.obj");
    std::fs::write(&garbled, lines.join("\n")).unwrap();
    for args in [
        vec!["prepare", "-o", "p.obj"],
        vec!["offset", "-o", "o.obj", "--distance=2%", "--quiet"],
    ] {
        let start = Instant::now();
        let run = common::wnoffset_cli()
            .current_dir(&dir)
            .args(&args)
            .arg(&garbled)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{args:?} took {:?}",
            start.elapsed()
        );
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("torn across the part"), "{stderr}");
        assert!(stderr.contains("--allow-torn"), "{stderr}");
    }
    assert!(!dir.join("p.obj").exists() && !dir.join("o.obj").exists());
    // Raising the first bound meets the next one: the face budget.
    let run = common::wnoffset_cli()
        .args(["prepare", "--allow-torn", "--max-faces=1000", "-o"])
        .arg(dir.join("p.obj"))
        .arg(&garbled)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--max-faces"));
    let _ = std::fs::remove_dir_all(&dir);
}
