//! Many files in one command: the inputs (files and folders), a
//! deterministic shard of them for job arrays, a pool of parallel jobs in
//! which one failure never stops the rest, and the summary table (CSV and
//! JSON) with one row per file.

use crate::exit;
use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, PoisonError};
use wnoffset::mesh::MeshFormat;
use wnoffset::metrics::{Figure, MetricsReport, Requirement, Verdict};
use wnoffset::offset::CancelToken;

/// Flags shared by the subcommands that take many inputs.
#[derive(Args, Clone, Default)]
pub(crate) struct BatchArgs {
    /// Files run at once (each with an equal share of the cores).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub jobs: usize,
    /// Only this share of the inputs: `K/N` takes the K-th of N disjoint
    /// shares (1 <= K <= N), picked by a hash of each file's name, so every
    /// task of a job array (Slurm `--array`, Kubernetes indexed Jobs) can run
    /// the same command with its own K.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Write the summary table here (`.csv`, with a `.json` beside it).
    /// Default: `DIR/summary.csv` for `offset --out-dir DIR`, `DIR/check.csv`
    /// for `check --offsets DIR`, else `check.csv` here; a shard's name ends
    /// in `-K-of-N`.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
}

/// A share `K/N` of a batch's inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Shard {
    /// Which share, from 1.
    pub k: u64,
    /// How many.
    pub n: u64,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("--shard {s:?}: write K/N with 1 <= K <= N, e.g. 3/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n) = (
            k.trim().parse::<u64>().map_err(|_| bad())?,
            n.trim().parse::<u64>().map_err(|_| bad())?,
        );
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

impl Shard {
    /// Whether `name` (a file's name, without its folders, so that every
    /// machine of an array agrees wherever the dataset is mounted) belongs
    /// to this share: FNV-1a of the name, modulo N.
    pub fn takes(&self, name: &str) -> bool {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in name.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        h % self.n == self.k - 1
    }
}

/// The mesh files named by `paths`: files as given, folders by the mesh
/// files directly in them (OBJ, OFF, PLY, STL by extension), sorted by name;
/// then only `shard`'s share. Two inputs with the same file stem are refused,
/// since their outputs would collide.
pub(crate) fn expand_inputs(paths: &[PathBuf], shard: Option<Shard>) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading the folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && MeshFormat::from_path(f).is_some())
                .collect();
            if found.is_empty() {
                bail!(
                    "the folder {} holds no mesh file (.obj, .off, .ply, .stl)",
                    p.display()
                );
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    let mut stems: Vec<(String, &PathBuf)> = files.iter().map(|f| (stem(f), f)).collect();
    stems.sort();
    for w in stems.windows(2) {
        if w[0].0 == w[1].0 {
            bail!(
                "{} and {} share the name {:?}: their outputs would overwrite each other; run them in separate batches",
                w[0].1.display(),
                w[1].1.display(),
                w[0].0
            );
        }
    }
    Ok(match shard {
        Some(s) => files
            .into_iter()
            .filter(|f| s.takes(&file_name(f)))
            .collect(),
        None => files,
    })
}

/// A file's stem (its name without the extension), for output names.
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem()
        .map_or_else(|| "mesh".into(), |s| s.to_string_lossy().into_owned())
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
}

/// How one file of a batch ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Outcome {
    /// Done, every requirement met.
    Ok,
    /// Done, but a requirement was missed.
    Missed,
    /// Its output already existed (no `--force`).
    Skipped,
    /// It failed; see the error.
    Failed,
    /// Stopped by Ctrl-C; what was finished is saved.
    Interrupted,
}

impl Outcome {
    fn exit_code(self, error_code: u8) -> u8 {
        match self {
            Outcome::Ok | Outcome::Skipped => exit::SUCCESS,
            Outcome::Missed => exit::MISSED,
            Outcome::Failed => error_code,
            Outcome::Interrupted => exit::INTERRUPTED,
        }
    }
}

/// The figures a summary row shows, from a metrics report.
#[derive(Clone, Debug, Default, Serialize)]
pub(crate) struct Figures {
    pub self_intersections: Option<f64>,
    pub flipped: Option<f64>,
    pub dihedral_mean: Option<f64>,
    pub p05: Option<f64>,
    pub median: Option<f64>,
    pub p95: Option<f64>,
    pub min_angle: Option<f64>,
}

impl Figures {
    /// The summary's figures of an offset's report.
    pub fn of(r: &MetricsReport) -> Self {
        Self::from_lookup(|f| f.of_offset(r))
    }

    /// The figures through `get`.
    pub fn from_lookup(get: impl Fn(Figure) -> Option<f64>) -> Self {
        Self {
            self_intersections: get(Figure::SelfIntersections),
            flipped: get(Figure::Flipped),
            dihedral_mean: get(Figure::DihedralMean),
            p05: get(Figure::P05),
            median: get(Figure::Median),
            p95: get(Figure::P95),
            min_angle: get(Figure::MinAngle),
        }
    }
}

/// What one file's job reports back.
#[derive(Clone, Debug, Default)]
pub(crate) struct Done {
    /// Where the result went (empty for `check`).
    pub output: Option<PathBuf>,
    /// Offset steps run.
    pub steps: Option<usize>,
    /// Output faces.
    pub faces: Option<usize>,
    /// Its figures.
    pub figures: Figures,
    /// Each requirement against them.
    pub verdicts: Vec<Verdict>,
    /// Stopped by Ctrl-C (what was finished is saved).
    pub interrupted: bool,
    /// Not run: the output was already there.
    pub skipped: bool,
}

impl Done {
    /// How a command on one file (no batch) ends: a missed requirement or
    /// an interrupt is an error of its own kind (exit status 1 or 130),
    /// naming the misses.
    pub fn single_file_exit(self) -> Result<()> {
        if self.interrupted {
            return Err(exit::Stop::Interrupted(
                "interrupted: the last finished step is saved, marked partial in the report".into(),
            )
            .into());
        }
        let missed: Vec<String> = self
            .verdicts
            .iter()
            .filter(|v| !v.met)
            .map(ToString::to_string)
            .collect();
        if missed.is_empty() {
            Ok(())
        } else {
            Err(exit::Stop::Missed(format!("requirements missed: {}", missed.join("; "))).into())
        }
    }
}

/// One row of the summary.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Row {
    pub input: String,
    pub output: Option<String>,
    pub outcome: Outcome,
    pub exit_code: u8,
    pub error: Option<String>,
    pub steps: Option<usize>,
    pub seconds: f64,
    pub faces: Option<usize>,
    #[serde(flatten)]
    pub figures: Figures,
    /// The requirements missed, as `figure<bound (measured value)`.
    pub missed: Vec<String>,
}

/// Runs `job` on every file, `jobs` at a time, each inside a thread pool of
/// its share of the cores; a failure or a panic ends only its own file.
/// Once `cancel` fires, files not yet started are reported as interrupted.
pub(crate) fn run_jobs(
    files: &[PathBuf],
    jobs: usize,
    quiet: bool,
    cancel: &CancelToken,
    job: impl Fn(&Path) -> Result<Done> + Sync,
) -> Vec<Row> {
    let jobs = jobs.clamp(1, files.len().max(1));
    // RAYON_NUM_THREADS, as rayon's own pool honours it (a cluster task's cores).
    let cores = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let threads = (cores / jobs).max(1);
    let bar = crate::progress::bar(quiet, files.len() as u64, "{pos}/{len} files {msg}");
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<(usize, Row)>> = Mutex::new(Vec::with_capacity(files.len()));
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(file) = files.get(i) else { break };
                    let t = std::time::Instant::now();
                    let result = if cancel.is_cancelled() {
                        Ok(Done {
                            interrupted: true,
                            ..Done::default()
                        })
                    } else {
                        let run = || catch_unwind(AssertUnwindSafe(|| job(file)));
                        match &pool {
                            Ok(pool) => pool.install(run),
                            Err(_) => run(),
                        }
                        .unwrap_or_else(|panic| {
                            let what = panic
                                .downcast_ref::<String>()
                                .cloned()
                                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                                .unwrap_or_default();
                            Err(anyhow::anyhow!("internal error (panic): {what}"))
                        })
                    };
                    let row = row(file, result, t.elapsed().as_secs_f64());
                    bar.inc(1);
                    bar.set_message(format!("{}: {:?}", file_name(file), row.outcome));
                    rows.lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .push((i, row));
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut rows = rows.into_inner().unwrap_or_else(PoisonError::into_inner);
    rows.sort_by_key(|(i, _)| *i);
    rows.into_iter().map(|(_, r)| r).collect()
}

fn row(file: &Path, result: Result<Done>, seconds: f64) -> Row {
    let input = file.display().to_string();
    match result {
        Ok(done) => {
            let missed: Vec<String> = done
                .verdicts
                .iter()
                .filter(|v| !v.met)
                .map(|v| match v.value {
                    Some(x) => format!("{} ({x:.6})", v.requirement),
                    None => format!("{} (not measured)", v.requirement),
                })
                .collect();
            let outcome = if done.interrupted {
                Outcome::Interrupted
            } else if done.skipped {
                Outcome::Skipped
            } else if !missed.is_empty() {
                Outcome::Missed
            } else {
                Outcome::Ok
            };
            Row {
                input,
                output: done.output.map(|p| p.display().to_string()),
                outcome,
                exit_code: outcome.exit_code(exit::SUCCESS),
                error: None,
                steps: done.steps,
                seconds,
                faces: done.faces,
                figures: done.figures,
                missed,
            }
        }
        Err(e) => {
            let code = exit::code_of(&e);
            let outcome = if code == exit::INTERRUPTED {
                Outcome::Interrupted
            } else {
                Outcome::Failed
            };
            Row {
                input,
                output: None,
                outcome,
                exit_code: outcome.exit_code(code),
                error: Some(format!("{e:#}")),
                steps: None,
                seconds,
                faces: None,
                figures: Figures::default(),
                missed: Vec::new(),
            }
        }
    }
}

/// The batch's exit status: the most severe of its rows' (interrupted, then
/// internal error, bad input, missed).
pub(crate) fn batch_exit(rows: &[Row]) -> Result<()> {
    let count = |o: Outcome| rows.iter().filter(|r| r.outcome == o).count();
    let worst = rows
        .iter()
        .map(|r| r.exit_code)
        .max_by_key(|&c| match c {
            exit::INTERRUPTED => 4,
            exit::INTERNAL => 3,
            exit::BAD_INPUT => 2,
            exit::MISSED => 1,
            _ => 0,
        })
        .unwrap_or(exit::SUCCESS);
    let line = format!(
        "{} files: {} ok, {} missed a requirement, {} failed, {} skipped, {} interrupted",
        rows.len(),
        count(Outcome::Ok),
        count(Outcome::Missed),
        count(Outcome::Failed),
        count(Outcome::Skipped),
        count(Outcome::Interrupted)
    );
    match worst {
        exit::SUCCESS => {
            eprintln!("{line}");
            Ok(())
        }
        exit::MISSED => Err(exit::Stop::Missed(line).into()),
        exit::INTERRUPTED => Err(exit::Stop::Interrupted(line).into()),
        code => Err(exit::Stop::Failed { line, code }.into()),
    }
}

/// The summary table's columns, in order.
const COLUMNS: [&str; 15] = [
    "input",
    "output",
    "outcome",
    "exit_code",
    "steps",
    "seconds",
    "faces",
    "self_intersections",
    "flipped",
    "dihedral_mean",
    "p05",
    "median",
    "p95",
    "min_angle",
    "missed_or_error",
];

/// Writes `rows` as `path` (CSV) and the same path with `.json` (atomically).
pub(crate) fn write_summary(path: &Path, rows: &[Row]) -> Result<()> {
    let num = |x: Option<f64>| x.map_or_else(String::new, |v| format!("{v}"));
    let mut csv = COLUMNS.join(",");
    csv.push('\n');
    for r in rows {
        let note = r.error.clone().unwrap_or_else(|| r.missed.join("; "));
        let cells = [
            quote(&r.input),
            quote(r.output.as_deref().unwrap_or("")),
            format!("{:?}", r.outcome).to_lowercase(),
            r.exit_code.to_string(),
            r.steps.map_or_else(String::new, |s| s.to_string()),
            format!("{:.1}", r.seconds),
            r.faces.map_or_else(String::new, |s| s.to_string()),
            num(r.figures.self_intersections),
            num(r.figures.flipped),
            num(r.figures.dihedral_mean),
            num(r.figures.p05),
            num(r.figures.median),
            num(r.figures.p95),
            num(r.figures.min_angle),
            quote(&note),
        ];
        csv.push_str(&cells.join(","));
        csv.push('\n');
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, csv.as_bytes()))?;
    let json = serde_json::to_string_pretty(rows)?;
    wnoffset::mesh::io::write_atomic(&path.with_extension("json"), |w| {
        std::io::Write::write_all(w, json.as_bytes())
    })?;
    Ok(())
}

/// A CSV cell, quoted where it must be.
fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\"").replace('\n', " "))
    } else {
        s.to_string()
    }
}

/// The default summary path of a batch writing to `dir` (`summary.csv`, or
/// `summary-K-of-N.csv` for a shard, so that shards sharing a folder do not
/// overwrite each other's).
pub(crate) fn summary_path(dir: &Path, shard: Option<Shard>) -> PathBuf {
    match shard {
        Some(s) => dir.join(format!("summary-{}-of-{}.csv", s.k, s.n)),
        None => dir.join("summary.csv"),
    }
}

/// Each requirement against `get`'s figures.
pub(crate) fn verdicts(
    requirements: &[Requirement],
    get: impl Fn(Figure) -> Option<f64>,
) -> Vec<Verdict> {
    requirements
        .iter()
        .map(|r| r.check(get(r.figure)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_name_once() {
        let names: Vec<String> = (0..200).map(|i| format!("part_{i}.obj")).collect();
        for n in 1..6 {
            for name in &names {
                let takers = (1..=n).filter(|&k| Shard { k, n }.takes(name)).count();
                assert_eq!(takers, 1, "{name} in {takers} of {n} shards");
            }
        }
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { k: 2, n: 3 }));
    }

    #[test]
    fn csv_cells_are_quoted() {
        assert_eq!(quote("a,b"), "\"a,b\"");
        assert_eq!(quote("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(quote("plain"), "plain");
    }
}
