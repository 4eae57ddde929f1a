//! `wnoffset offset`: offset a mesh by a signed distance.

use crate::LoadArgs;
use crate::batch::{self, BatchArgs};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::sync::{Mutex, PoisonError};
use wnoffset::metrics::Requirement;
use wnoffset::offset::{
    Controls, Distance, GuardOptions, LinearSolver, OffsetParams, PcgOptions, Preconditioner,
    QuadricPatches, RelaxOptions, RepairOptions, Scheme, SolveOptions, Start, StartOptions,
    parse_distance_map,
};

mod input;
mod run;

pub(crate) use input::{Preparing, offset_input, offset_prepare_options};
use run::{offset_one, skipped};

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
        return done.single_file_exit();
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
            let mut log = log.lock().unwrap_or_else(PoisonError::into_inner);
            log.push_str(m);
            log.push('\n');
        };
        let done = offset_one(a, input, &output, Some(&json), &requirements, &say, &cancel);
        if let Err(e) = &done {
            say(&format!("error: {e:#}"));
        }
        let text = log.into_inner().unwrap_or_else(PoisonError::into_inner);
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

/// `--require` lists as requirements.
pub(crate) fn parse_requirements(lists: &[String]) -> Result<Vec<Requirement>> {
    let mut out = Vec::new();
    for list in lists {
        out.extend(Requirement::parse_list(list)?);
    }
    Ok(out)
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
