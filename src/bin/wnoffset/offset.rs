//! `wnoffset offset`: offset a mesh by a signed distance.

use crate::batch::{self, BatchArgs, Done, Figures};
use crate::exit::Stop;
use crate::{LoadArgs, Say};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use wnoffset::mesh::{
    LoadedMesh, MeshError, PrepareOptions, TriMesh, prepare, save_mesh, suitability,
};
use wnoffset::metrics::{MetricsOptions, Requirement, compute_report};
use wnoffset::offset::{
    CancelToken, Controls, Distance, GuardOptions, LinearSolver, OffsetParams, Offsetter,
    PcgOptions, Preconditioner, ProgressEvent, QuadricPatches, RelaxOptions, RepairOptions, Scheme,
    SolveOptions, Start, StartOptions, check_offset_request, parse_distance_map,
};

/// Arguments of `wnoffset offset`.
#[derive(Args)]
pub(crate) struct OffsetArgs {
    /// Input meshes (OBJ, PLY, STL, OFF), or folders of them; more than one
    /// needs --out-dir.
    #[arg(required = true, value_name = "INPUT")]
    inputs: Vec<PathBuf>,
    /// Output mesh (OBJ, PLY, OFF or STL by extension; keeps the input's
    /// connectivity and patch groups).
    #[arg(
        short,
        long,
        conflicts_with = "out_dir",
        required_unless_present = "out_dir"
    )]
    output: Option<PathBuf>,
    /// Signed distance, > 0 outward: model units, or `2%` of the bounding box's major axis.
    #[arg(long, allow_hyphen_values = true)]
    distance: String,
    /// Gaussian width of the field, relative to the major axis.
    #[arg(long, default_value_t = 0.005)]
    sigma: f64,
    /// Expected offset per step (field units, 0 < o_hat <= 0.45).
    #[arg(long, default_value_t = 0.2)]
    o_hat: f64,
    /// Where each step's solve starts: `none` from the previous step's mesh
    /// (the paper's Algorithm 1), `miter` from the step's sharp offset where
    /// it is embedded.
    #[arg(long, value_enum, default_value_t = StartArg::None)]
    start: StartArg,
    /// field: discretisation of the flow.
    #[arg(help_heading = EXPERT, long, value_enum, default_value_t = SchemeArg::Backward)]
    scheme: SchemeArg,
    /// start: miter creases where the patches' fitted surfaces meet (exact for CAD
    /// planes, cylinders, cones, spheres), not where the facets' planes do;
    /// the facets at such creases then turn with the surfaces.
    #[arg(help_heading = EXPERT, long)]
    surface_miter: bool,
    /// solve: do not preserve dihedral angles (no E_sharp).
    #[arg(help_heading = EXPERT, long)]
    no_sharp: bool,
    /// solve: multiplier of the sharp-feature weight (1 = the paper's 1e5 x mean face area).
    #[arg(help_heading = EXPERT, long, default_value_t = 1.0)]
    sharp_weight: f64,
    /// solve: dihedral angle (degrees) above which an edge is a feature edge (when the mesh has no patches).
    #[arg(help_heading = EXPERT, long, default_value_t = 30.0)]
    feature_angle: f64,
    /// solve: linear solver of each LM iteration (default: Cholesky; PCG with --start miter).
    #[arg(help_heading = EXPERT, long, value_enum)]
    linear_solver: Option<LinearSolverArg>,
    /// solve: targets next to creases from eq. 12 alone, not from the step's sharp offset
    #[arg(help_heading = EXPERT, long)]
    no_crease_targets: bool,
    /// solve: multiplier of the quadric weights (1 = the paper's w_qpos and w_qreg).
    #[arg(help_heading = EXPERT, long, default_value_t = 1.0)]
    quadric_weight: f64,
    /// relax: no tangential relaxation after each step.
    #[arg(help_heading = EXPERT, long)]
    no_relax: bool,
    /// relax: passes of tangential relaxation after each step.
    #[arg(help_heading = EXPERT, long, default_value_t = RelaxOptions::default().passes)]
    relax_passes: usize,
    /// guard: keep self-intersections a step creates instead of shortening the step around them
    #[arg(help_heading = EXPERT, long)]
    no_untangle: bool,
    /// repair: more passes of the relaxation each step around the vertices an earlier step's untangle guard held.
    #[arg(help_heading = EXPERT, long, default_value_t = RepairOptions::default().held_relax_passes)]
    held_relax_passes: usize,
    /// repair: Levenberg-Marquardt iterations each step placing the vertices the untangle guard has held (and one ring) by the hinge energy and the input's face shapes; 0 turns it off.
    #[arg(help_heading = EXPERT, long, default_value_t = RepairOptions::default().held_shape_iterations)]
    held_shape_iterations: usize,
    /// repair: after each step, relax again around faces with an angle below this (degrees; 0: off).
    #[arg(help_heading = EXPERT, long, default_value_t = RepairOptions::default().sliver_angle)]
    sliver_angle: f64,
    /// measure: do not measure and compensate the achieved distance.
    #[arg(help_heading = EXPERT, long)]
    no_compensate: bool,
    /// Hold patches on a quadric (paper VI-D1): comma-separated patch ids, or
    /// `auto` for every curved patch whose sphere/cylinder/cone/quadric fit has
    /// an RMS residual of at most 1e-4 of the major axis (and 20+ vertices).
    /// A mesh without patch ids is segmented by --feature-angle first.
    #[arg(long, value_name = "IDS|auto")]
    quadric: Option<String>,
    /// Per-group distances: lines `id distance` (model units or `2%`); groups
    /// not listed offset by --distance. Ids are part ids (.partid) or patch
    /// ids, see --groups.
    #[arg(long, value_name = "FILE")]
    distance_map: Option<PathBuf>,
    /// Comma-separated group ids (parts or patches, see --groups) whose
    /// vertices keep their input positions exactly.
    #[arg(long, value_name = "IDS")]
    fix: Option<String>,
    /// What the ids of --distance-map and --fix name (default: parts when a
    /// .partid file exists, else patches).
    #[arg(long, value_enum)]
    groups: Option<GroupsArg>,
    /// Write parameters, per-step energies, iterations, timings and the
    /// metrics of `wnoffset check` as JSON (atomically).
    #[arg(long, visible_alias = "report", value_name = "FILE")]
    json: Option<PathBuf>,
    /// Bounds the result must meet, else the exit status is 1: e.g.
    /// `dihedral_mean<1,p05>=0.98`, or `targets` for the five of docs/RESULTS.md
    /// (see `wnoffset check --help`).
    #[arg(long, value_name = "LIST")]
    require: Vec<String>,
    /// No progress bar, step lines or closing summary (notices about the
    /// input, warnings and errors still print).
    #[arg(long)]
    quiet: bool,
    /// Write each input's offset, JSON report and log into DIR (as
    /// `<name>.<ext>`, `<name>.json`, `<name>.log`) and a summary table.
    #[arg(help_heading = BATCH, long, value_name = "DIR")]
    out_dir: Option<PathBuf>,
    /// Output format of --out-dir (default: the input's).
    #[arg(help_heading = BATCH, long, value_enum)]
    format: Option<FormatArg>,
    /// Offset again inputs whose output in --out-dir already exists.
    #[arg(help_heading = BATCH, long)]
    force: bool,
    #[command(flatten, next_help_heading = BATCH)]
    batch: BatchArgs,
    /// Never remesh automatically, even when the input is unsuitable for the field.
    #[arg(help_heading = INPUT, long)]
    no_prepare: bool,
    #[command(flatten, next_help_heading = INPUT)]
    bounds: crate::prepare::PrepareBounds,
    #[command(flatten, next_help_heading = INPUT)]
    patches: crate::PatchArgs,
    #[command(flatten, next_help_heading = INPUT)]
    load: LoadArgs,
}

/// `offset --help` heading of many inputs.
const BATCH: &str = "Batch";
/// `offset --help` heading of the input's preparation.
const INPUT: &str = "Input";
/// `offset --help` heading of the knobs of each stage (the module docs of
/// `wnoffset::offset` list the stages).
const EXPERT: &str = "Expert, by stage";

/// `--groups` values.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum GroupsArg {
    /// Part ids from the `.partid` sidecar.
    Part,
    /// Patch ids (groups, colours, `.faceid`, --patches, --segment).
    Patch,
}

/// `--start` values.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum StartArg {
    /// From the previous step's mesh (the paper's; the default).
    None,
    /// From the step's sharp offset where it is embedded.
    Miter,
}

/// `--format` values.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum FormatArg {
    /// Wavefront OBJ (with patch groups).
    Obj,
    /// Binary PLY.
    Ply,
    /// OFF.
    Off,
    /// Binary STL.
    Stl,
}

/// `--scheme` values.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum SchemeArg {
    /// Backward scheme (stable; the default).
    Backward,
    /// Forward scheme (for comparison).
    Forward,
}

/// `--linear-solver` values.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum LinearSolverArg {
    /// faer's sparse Cholesky (exact).
    Cholesky,
    /// Conjugate gradients with the 3x3 block-Jacobi preconditioner.
    Pcg,
    /// Conjugate gradients with the Jacobi preconditioner.
    PcgJacobi,
}

impl LinearSolverArg {
    fn solver(self) -> LinearSolver {
        let pcg = |preconditioner| {
            LinearSolver::Pcg(PcgOptions {
                preconditioner,
                ..PcgOptions::default()
            })
        };
        match self {
            LinearSolverArg::Cholesky => LinearSolver::Cholesky,
            LinearSolverArg::Pcg => pcg(Preconditioner::BlockJacobi),
            LinearSolverArg::PcgJacobi => pcg(Preconditioner::Jacobi),
        }
    }
}

/// Runs `wnoffset offset`: one input to `--output`, or a batch into `--out-dir`.
pub(crate) fn offset(a: &OffsetArgs) -> Result<()> {
    let requirements = parse_requirements(&a.require)?;
    let cancel = crate::interrupt::token();
    let Some(dir) = &a.out_dir else {
        let ([input], Some(output)) = (a.inputs.as_slice(), &a.output) else {
            bail!("several inputs need --out-dir DIR instead of --output");
        };
        if a.batch.shard.is_some() || a.batch.jobs != 1 || a.batch.summary.is_some() || a.force {
            bail!(
                "--jobs, --shard, --summary and --force are for batches: write into --out-dir DIR"
            );
        }
        if input.is_dir() {
            bail!(
                "{} is a folder: offset its meshes with --out-dir DIR",
                input.display()
            );
        }
        // Notices about the input (welding, preparing) and warnings print
        // even with --quiet, which hides only the routine lines.
        let say = |m: &str| eprintln!("{m}");
        let done = offset_one(
            a,
            input,
            output,
            a.json.as_deref(),
            &requirements,
            &say,
            &cancel,
        )?;
        return single_file_exit(done);
    };
    let files = batch::expand_inputs(&a.inputs, a.batch.shard)?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let rows = batch::run_jobs(&files, a.batch.jobs, a.quiet, &cancel, |input| {
        let ext = match a.format {
            Some(FormatArg::Obj) => "obj".to_string(),
            Some(FormatArg::Ply) => "ply".into(),
            Some(FormatArg::Off) => "off".into(),
            Some(FormatArg::Stl) => "stl".into(),
            None => input
                .extension()
                .map_or("obj".into(), |e| e.to_string_lossy().to_lowercase()),
        };
        let name = batch::stem(input);
        let output = dir.join(format!("{name}.{ext}"));
        let json = dir.join(format!("{name}.json"));
        if output.exists() && !a.force {
            return Ok(skipped(output, &json, &requirements));
        }
        let log = Mutex::new(String::new());
        let say = |m: &str| {
            if let Ok(mut log) = log.lock() {
                log.push_str(m);
                log.push('\n');
            }
        };
        let done = offset_one(a, input, &output, Some(&json), &requirements, &say, &cancel);
        if let Err(e) = &done {
            say(&format!("error: {e:#}"));
        }
        let text = log.into_inner().unwrap_or_default();
        wnoffset::mesh::io::write_atomic(&dir.join(format!("{name}.log")), |w| {
            std::io::Write::write_all(w, text.as_bytes())
        })?;
        done
    });
    let summary = a
        .batch
        .summary
        .clone()
        .unwrap_or_else(|| batch::summary_path(dir, a.batch.shard));
    batch::write_summary(&summary, &rows)?;
    if !a.quiet {
        eprintln!("summary: {}", summary.display());
    }
    batch::batch_exit(&rows)
}

/// A single file's exit: a missed requirement or an interrupt is an error
/// of its own kind (exit status 1 or 130).
fn single_file_exit(done: Done) -> Result<()> {
    if done.interrupted {
        return Err(Stop::Interrupted(
            "interrupted: the last finished step is saved, marked partial in the report".into(),
        )
        .into());
    }
    let missed: Vec<String> = done
        .verdicts
        .iter()
        .filter(|v| !v.met)
        .map(ToString::to_string)
        .collect();
    if missed.is_empty() {
        Ok(())
    } else {
        Err(Stop::Missed(format!("requirements missed: {}", missed.join("; "))).into())
    }
}

/// `--require` lists as requirements.
pub(crate) fn parse_requirements(lists: &[String]) -> Result<Vec<Requirement>> {
    let mut out = Vec::new();
    for list in lists {
        out.extend(Requirement::parse_list(list)?);
    }
    Ok(out)
}

/// The row of an input whose output is already there, with the figures of
/// its JSON report when that is there too.
fn skipped(output: PathBuf, json: &Path, requirements: &[Requirement]) -> Done {
    let report = std::fs::read_to_string(json)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let get = |f: wnoffset::metrics::Figure| report.as_ref().and_then(|r| figure_in_json(r, f));
    Done {
        output: Some(output),
        steps: report
            .as_ref()
            .and_then(|r| r.pointer("/offset/steps"))
            .and_then(|s| s.as_array().map(Vec::len)),
        faces: report
            .as_ref()
            .and_then(|r| r.pointer("/metrics/output/faces"))
            .and_then(serde_json::Value::as_u64)
            .map(|f| f as usize),
        figures: Figures::from_lookup(get),
        verdicts: batch::verdicts(requirements, get),
        interrupted: false,
        skipped: true,
    }
}

/// A figure read back from a report `wnoffset offset --json` wrote.
fn figure_in_json(r: &serde_json::Value, f: wnoffset::metrics::Figure) -> Option<f64> {
    use wnoffset::metrics::Figure;
    let at = match f {
        Figure::SelfIntersections => "/metrics/self_intersections/num_faces",
        Figure::Flipped => "/metrics/flipped_faces/count",
        Figure::DihedralMean => "/metrics/dihedral/mean_deg",
        Figure::DihedralP95 => "/metrics/dihedral/p95_deg",
        Figure::P05 => "/metrics/distance/smooth/relative/p05",
        Figure::Median => "/metrics/distance/smooth/relative/median",
        Figure::P95 => "/metrics/distance/smooth/relative/p95",
        Figure::MinAngle => "/metrics/output_quality/min_angle_deg",
    };
    r.pointer(at).and_then(serde_json::Value::as_f64)
}

/// Offsets `input` into `output` (and its report into `json`), telling the
/// user through `say`; the figures are measured when a report or a
/// requirement asks for them. On Ctrl-C the last finished step is saved.
fn offset_one(
    a: &OffsetArgs,
    input_path: &Path,
    output: &Path,
    json: Option<&Path>,
    requirements: &[Requirement],
    say: Say,
    cancel: &CancelToken,
) -> Result<Done> {
    if same_file(input_path, output) {
        bail!(
            "refusing to overwrite the input {}: choose another output",
            input_path.display()
        );
    }
    let distance = Distance::parse(&a.distance).map_err(anyhow::Error::msg)?;
    let quadric = match a.quadric.as_deref() {
        None => QuadricPatches::None,
        Some(text) => parse_quadric(text)?,
    };
    let mut loaded = match crate::load_with(input_path, &a.load.options(), say) {
        // Preparation welds cracks anyway (as `wnoffset prepare` does); with it
        // on, a cracked export is welded by just enough to close them.
        Err(e) if !a.no_prepare => {
            let Some(MeshError::Cracks {
                count,
                suggested_eps,
                ..
            }) = e.downcast_ref::<MeshError>()
            else {
                return Err(e);
            };
            say(&format!(
                "{count} boundary vertices have a near twin: welding them at {suggested_eps:e} \
                 before preparing (--no-prepare reports the cracks instead)"
            ));
            let mut options = a.load.options();
            options.validate.weld = Some(*suggested_eps);
            crate::load_with(input_path, &options, say)?
        }
        loaded => loaded?,
    };
    let segment_if_none = quadric != QuadricPatches::None;
    if segment_if_none && loaded.mesh.patches.is_none() && a.patches.patches.is_none() {
        say(&format!(
            "the input has no patch ids: segmenting it by the {} degree feature angle for --quadric",
            a.feature_angle
        ));
    }
    a.patches
        .apply(&mut loaded, a.feature_angle, segment_if_none)?;
    let params = params(a, distance, quadric);
    // Before a preparation that can take longer than the refusal; per-group
    // distances are checked by the engine.
    if a.distance_map.is_none() && a.fix.is_none() {
        check_offset_request(&loaded.mesh, &params)?;
    } else {
        params.validate().map_err(anyhow::Error::msg)?;
    }
    let how = Preparing {
        sigma: a.sigma,
        feature_angle: a.feature_angle,
        no_prepare: a.no_prepare,
        bounds: Some(a.bounds),
        spin: !a.quiet && a.out_dir.is_none(),
    };
    let (input, prepared_summary) = offset_input(&loaded, input_path, &how, say)?;
    let controls = controls(a, &loaded, &input, prepared_summary.is_some())?;
    let mut run = Offsetter::with_controls(&input, &params, &controls)?;
    if params.solve.quadric != QuadricPatches::None {
        let ids: Vec<String> = run.quadric_patch_ids().iter().map(u32::to_string).collect();
        say(&format!(
            "quadric regularization on patches: {}",
            ids.join(", ")
        ));
    }
    // A bar only for a single file; a batch shows one for its files.
    let bar = if a.quiet || a.out_dir.is_some() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(run.planned_steps() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] step {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // The last step that finished before Ctrl-C: the one saved if it comes.
    let mut finished = 0;
    // Where no bar can be drawn (a log, a batch's file), a line per step.
    let step_lines = !a.quiet && (a.out_dir.is_some() || !std::io::stderr().is_terminal());
    let started = std::time::Instant::now();
    let mut on_event = |e: &ProgressEvent| match *e {
        ProgressEvent::StepStarted { step, planned, .. } => {
            bar.set_length(planned as u64);
            bar.set_position(step as u64 - 1);
        }
        ProgressEvent::Iteration {
            iteration, energy, ..
        } => {
            bar.set_message(format!("LM {iteration}, energy {energy:.3e}"));
        }
        ProgressEvent::StepFinished {
            step,
            iterations,
            energy,
        } => {
            if !cancel.is_cancelled() {
                finished = step;
            }
            bar.set_position(step as u64);
            if step_lines {
                say(&format!(
                    "step {step}/{} finished: {iterations} LM iterations, energy {energy:.3e}, {:.1} s",
                    bar.length().unwrap_or(0),
                    started.elapsed().as_secs_f64()
                ));
            }
        }
    };
    run.run(&mut on_event, cancel)?;
    bar.finish_and_clear();
    if cancel.is_cancelled() {
        return save_partial(&run, finished, output, json, say);
    }
    let mesh = run.mesh();
    save_mesh(output, &mesh).with_context(|| format!("saving {}", output.display()))?;
    let report = run.report();
    // A batch's log always gets the closing lines.
    let routine = !a.quiet || a.out_dir.is_some();
    if report.stalled {
        say(&format!(
            "warning: stopped early: the last {} steps could not move the surface without new self-intersections or flipped faces, so each was given back whole; the output is the last mesh that moved",
            wnoffset::offset::MAX_STALLED_STEPS
        ));
    }
    if routine {
        tell_outcome(input_path, output, &run, &input, &mesh, &controls, say);
    }
    let mut done = Done {
        output: Some(output.to_path_buf()),
        steps: Some(report.steps.len()),
        faces: Some(mesh.num_faces()),
        ..Done::default()
    };
    if json.is_some() || !requirements.is_empty() {
        // The metrics of `wnoffset check`, so one file says what was asked and what came out.
        let options = MetricsOptions {
            feature_angle_deg: a.feature_angle,
            target: Some(report.target),
            // Part ids follow the input's faces; after preparation they no longer apply.
            parts: if prepared_summary.is_none() {
                loaded.parts.clone()
            } else {
                None
            },
            ..MetricsOptions::default()
        };
        let spinner = crate::progress::spinner(
            a.quiet || a.out_dir.is_some(),
            "measuring (the metrics of `wnoffset check`)",
        );
        let metrics = compute_report(&input, &mesh, &options);
        spinner.finish_and_clear();
        let metrics = metrics?;
        done.figures = Figures::of(&metrics);
        done.verdicts = batch::verdicts(requirements, |f| f.of_offset(&metrics));
        for v in done.verdicts.iter().filter(|_| routine) {
            say(&format!("  requirement {v}"));
        }
        if let Some(path) = json {
            let json = serde_json::to_string_pretty(&serde_json::json!({
                "offset": report,
                "prepared": prepared_summary,
                "metrics": metrics,
                "requirements": done.verdicts,
            }))?;
            wnoffset::mesh::io::write_atomic(path, |w| {
                std::io::Write::write_all(w, json.as_bytes())
            })?;
        }
    }
    Ok(done)
}

/// After Ctrl-C: saves the mesh of step `finished` (the input when none
/// finished) and a report marked partial, both atomically.
fn save_partial(
    run: &Offsetter,
    finished: usize,
    output: &Path,
    json: Option<&Path>,
    say: Say,
) -> Result<Done> {
    let mesh = run.mesh_at(finished).unwrap_or_else(|| run.mesh());
    save_mesh(output, &mesh).with_context(|| format!("saving {}", output.display()))?;
    say(&format!(
        "interrupted: saved step {finished} of {} to {} (partial)",
        run.planned_steps(),
        output.display()
    ));
    if let Some(path) = json {
        let json = serde_json::to_string_pretty(&serde_json::json!({
            "partial": true,
            "finished_steps": finished,
            "offset": run.report(),
        }))?;
        wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, json.as_bytes()))?;
    }
    Ok(Done {
        output: Some(output.to_path_buf()),
        steps: Some(finished),
        faces: Some(mesh.num_faces()),
        interrupted: true,
        ..Done::default()
    })
}

/// The run's closing lines: replanned and given-back steps, per-group
/// distances, fixed groups' displacement, an early stop, the summary line.
#[allow(clippy::too_many_arguments)]
fn tell_outcome(
    input_path: &Path,
    output: &Path,
    run: &Offsetter,
    input: &TriMesh,
    mesh: &TriMesh,
    controls: &Controls,
    say: Say,
) {
    let report = run.report();
    let total: f64 = report.steps.iter().map(|s| s.seconds.total).sum();
    for s in report.steps.iter().filter(|s| s.replanned) {
        say(&format!(
            "  step {}: given back whole to avoid self-intersections, replanned as two half steps",
            s.step
        ));
    }
    for s in report.steps.iter().filter(|s| s.given_back) {
        say(&format!(
            "  step {}: a compensating step that moved the distance away from the target, given back",
            s.step
        ));
    }
    if let Some(last) = report.measured_groups.last() {
        for (g, t) in &report.group_targets {
            let m = last.get(g).copied().unwrap_or(f64::NAN);
            say(&format!(
                "  group {g}: target {t:.6}, median {m:.6} ({:+.2}%)",
                100.0 * (m - t) / t.abs().max(f64::MIN_POSITIVE)
            ));
        }
    }
    if !controls.fixed.is_empty() {
        let moved = input
            .positions
            .iter()
            .zip(&mesh.positions)
            .zip(fixed_vertices(input, controls))
            .filter(|(_, f)| *f)
            .map(|((p, q), _)| p.distance(*q))
            .fold(0.0, f64::max);
        say(&format!(
            "  fixed groups: max vertex displacement {moved:e}"
        ));
    }
    say(&format!(
        "offset {} -> {}: {} steps in {:.1} s, target {:.6}, smooth-region median {}",
        input_path.display(),
        output.display(),
        report.steps.len(),
        total,
        report.target,
        report
            .measured
            .last()
            .map_or("not measured".to_string(), |m| format!("{m:.6}"))
    ));
}

/// The engine's parameters from the flags.
fn params(a: &OffsetArgs, distance: Distance, quadric: QuadricPatches) -> OffsetParams {
    OffsetParams {
        distance,
        sigma: a.sigma,
        o_hat: a.o_hat,
        feature_angle: a.feature_angle,
        compensate: !a.no_compensate,
        solve: SolveOptions {
            sharp: !a.no_sharp,
            sharp_weight: a.sharp_weight,
            scheme: match a.scheme {
                SchemeArg::Backward => Scheme::Backward,
                SchemeArg::Forward => Scheme::Forward,
            },
            linear_solver: a.linear_solver.map(LinearSolverArg::solver),
            crease_targets: !a.no_crease_targets,
            quadric,
            quadric_weight: a.quadric_weight,
            ..SolveOptions::default()
        },
        guard: GuardOptions {
            untangle: !a.no_untangle,
        },
        repair: RepairOptions {
            held_relax_passes: a.held_relax_passes,
            held_shape_iterations: a.held_shape_iterations,
            sliver_angle: a.sliver_angle,
        },
        start: StartOptions {
            kind: match a.start {
                StartArg::None => Start::None,
                StartArg::Miter => Start::Miter,
            },
            surface_miter: a.surface_miter,
        },
        relax: RelaxOptions {
            enabled: !a.no_relax,
            passes: a.relax_passes,
        },
    }
}

/// Share of the bounding box's volume below which a negative signed volume
/// is taken for an open or flat surface's, not for inward-facing normals.
const INWARD_VOLUME_SHARE: f64 = 1e-2;

/// Says so on stderr when `mesh` encloses a clearly negative volume: its
/// normals point inward, and a positive distance, which moves along them,
/// then moves it inward (OCCT's sewn wing, a test mesh of the gallery, is
/// such a surface).
fn warn_if_facing_inward(mesh: &TriMesh, say: Say) {
    let Some((lo, hi)) = mesh.bounding_box() else {
        return;
    };
    let extent = hi - lo;
    let volume = mesh.signed_volume();
    if volume < -INWARD_VOLUME_SHARE * extent.x * extent.y * extent.z {
        say(&format!(
            "warning: the faces point inward (signed volume {volume:.4e}); a positive distance moves along their normals, into the part. Reverse the faces (e.g. --fix-orientation on a closed mesh) for an outward offset"
        ));
    }
}

/// The options `wnoffset offset` prepares an unsuitable input from `path`
/// with, at `sigma` (relative) and `feature_angle` (degrees); `wnoffset
/// check` prepares it again with the same.
pub(crate) fn offset_prepare_options(
    path: &Path,
    sigma: f64,
    feature_angle: f64,
    bounds: Option<crate::prepare::PrepareBounds>,
) -> PrepareOptions {
    let defaults = PrepareOptions::default();
    PrepareOptions {
        sigma,
        feature_angle,
        source: path.to_path_buf(),
        max_faces: bounds.map_or(defaults.max_faces, |b| b.max_faces),
        allow_torn: bounds.is_some_and(|b| b.allow_torn),
        ..defaults
    }
}

/// How `wnoffset offset` prepares an unsuitable input.
pub(crate) struct Preparing {
    /// Sigma, relative to the major axis.
    pub sigma: f64,
    /// Feature angle, degrees.
    pub feature_angle: f64,
    /// Never prepare (`--no-prepare`).
    pub no_prepare: bool,
    /// `--max-faces` and `--allow-torn`; `None`: the defaults.
    pub bounds: Option<crate::prepare::PrepareBounds>,
    /// Show a spinner while preparing.
    pub spin: bool,
}

/// The mesh `wnoffset offset` works on: `loaded` itself, or, when it is
/// unsuitable for the field at `how.sigma` and `how.no_prepare` is off, its
/// prepared remesh, with the preparation's summary.
pub(crate) fn offset_input(
    loaded: &LoadedMesh,
    path: &Path,
    how: &Preparing,
    say: Say,
) -> Result<(TriMesh, Option<String>)> {
    let Preparing {
        sigma,
        feature_angle,
        no_prepare,
        bounds,
        spin,
    } = *how;
    warn_if_facing_inward(&loaded.mesh, say);
    // Raw CAD tessellations (needles, part-long edges) do not resolve the Gaussian:
    // prepare them first, and say so; the output then has the prepared connectivity.
    let fit = suitability(&loaded.mesh, sigma * loaded.mesh.major_axis());
    if fit.suitable || no_prepare {
        if !fit.suitable {
            say(&format!(
                "warning: the input is unsuitable for the field ({}); offsetting it as is (--no-prepare)",
                fit.reasons.join("; ")
            ));
        }
        return Ok((loaded.mesh.clone(), None));
    }
    say(&format!(
        "preparing the input first (disable with --no-prepare): {}",
        fit.reasons.join("; ")
    ));
    let spinner = crate::progress::spinner(!spin, "preparing: repairs, then remeshing");
    let prepared = prepare(
        &loaded.mesh,
        &offset_prepare_options(path, sigma, feature_angle, bounds),
    );
    spinner.finish_and_clear();
    let prepared = prepared?;
    say(&prepared.report.to_string());
    Ok((prepared.mesh, Some(prepared.report.to_string())))
}

/// `--distance-map`, `--fix` and `--groups` as controls over `input`'s faces.
fn controls(
    a: &OffsetArgs,
    loaded: &wnoffset::mesh::LoadedMesh,
    input: &wnoffset::mesh::TriMesh,
    prepared: bool,
) -> Result<Controls> {
    if a.distance_map.is_none() && a.fix.is_none() {
        return Ok(Controls::default());
    }
    let by = a.groups.unwrap_or(if loaded.parts.is_some() {
        GroupsArg::Part
    } else {
        GroupsArg::Patch
    });
    let groups = match by {
        GroupsArg::Part => {
            let Some(parts) = &loaded.parts else {
                bail!("--groups part needs a .partid file next to the input");
            };
            if prepared {
                bail!(
                    "part ids do not survive the automatic preparation; rerun with --no-prepare (or --groups patch)"
                );
            }
            parts.clone()
        }
        GroupsArg::Patch => match &input.patches {
            Some(p) => p.clone(),
            None => bail!(
                "--distance-map/--fix by patch need patch ids (.faceid, OBJ groups, --patches or --segment)"
            ),
        },
    };
    let distances = match &a.distance_map {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            parse_distance_map(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => Default::default(),
    };
    let fixed = match &a.fix {
        Some(text) => text
            .split(',')
            .map(|t| {
                t.trim()
                    .parse::<u32>()
                    .with_context(|| format!("--fix {text:?}: {t:?} is not an id"))
            })
            .collect::<Result<_>>()?,
        None => Default::default(),
    };
    Ok(Controls {
        groups: Some(groups),
        distances,
        fixed,
    })
}

/// Which vertices of `mesh` touch a fixed group.
fn fixed_vertices(mesh: &wnoffset::mesh::TriMesh, c: &Controls) -> Vec<bool> {
    let mut out = vec![false; mesh.num_vertices()];
    if let Some(groups) = &c.groups {
        for (face, g) in mesh.faces.iter().zip(groups) {
            if c.fixed.contains(g) {
                for &v in face {
                    out[v as usize] = true;
                }
            }
        }
    }
    out
}

/// `--quadric` text: `auto` or comma-separated patch ids.
fn parse_quadric(text: &str) -> Result<QuadricPatches> {
    if text.trim().eq_ignore_ascii_case("auto") {
        return Ok(QuadricPatches::Auto);
    }
    let ids = text
        .split(',')
        .map(|t| {
            t.trim().parse::<u32>().with_context(|| {
                format!(
                    "--quadric {text:?}: {t:?} is not a patch id (use ids like 3,5,7 or `auto`)"
                )
            })
        })
        .collect::<Result<Vec<u32>>>()?;
    Ok(QuadricPatches::Ids(ids))
}

fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}
