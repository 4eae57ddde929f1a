//! `wnoffset`: the command-line face of the library. Each subcommand lives in
//! its own file; this one holds the argument definitions and the dispatch.

mod batch;
mod bench;
mod check;
mod exit;
mod field;
mod info;
mod interrupt;
mod layer;
mod offset;
mod prepare;
mod progress;
mod slice;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use wnoffset::field::{FieldOptions, SmoothedWindingNumber};
use wnoffset::mesh::{LoadOptions, LoadedMesh, ValidateOptions, load_mesh};

#[derive(Parser)]
#[command(
    name = "wnoffset",
    version,
    about = "Offset triangle meshes by the smoothed winding number"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Counts, bounding box, components, boundary loops, patches, feature edges and problems.
    Info(InfoArgs),
    /// Evaluates the smoothed winding number at points read from a file.
    Field(FieldArgs),
    /// Renders the field on an axis-aligned plane as a PNG (and optionally CSV).
    Slice(SliceArgs),
    /// Offsets a mesh by a signed distance (keeps connectivity and patch groups).
    Offset(offset::OffsetArgs),
    /// Repairs and remeshes raw CAD output (needles, part-long edges, unwelded
    /// STL) into well-shaped triangles of a few sigma, keeping features and patches.
    Prepare(prepare::PrepareArgs),
    /// Metrics of an offset against its input (or of one mesh): self-intersections,
    /// flipped faces, dihedral deviation, distances, min angle, Hausdorff.
    Check(CheckArgs),
    /// Padding layer: offsets in --layers sub-steps (no relaxation) and writes
    /// prisms (triangles) or hexahedra (quads) as a legacy VTK unstructured grid.
    Layer(layer::LayerArgs),
    /// Benchmarks (not tests): prints throughput figures.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Evaluates W at every face barycentre and reports evaluations per second.
    Field(BenchFieldArgs),
    /// Builds the first offset step's damped normal equations on a mesh and times
    /// faer's sparse Cholesky against PCG (Jacobi and 3x3 block Jacobi), then runs
    /// that step with each solver.
    Solve(BenchSolveArgs),
    /// Times `wnoffset prepare` (repairs and remeshing, nothing written) and
    /// reports the median of the repetitions.
    Prepare(BenchPrepareArgs),
}

/// How a mesh file is read and repaired.
#[derive(Args, Clone)]
struct LoadArgs {
    /// Weld vertices closer than EPS (model units) before checking the mesh.
    #[arg(long, value_name = "EPS")]
    weld: Option<f64>,
    /// Re-orient faces consistently (closed parts outward) instead of failing.
    #[arg(long)]
    fix_orientation: bool,
    /// Accept edges shared by more than two faces.
    #[arg(long)]
    allow_non_manifold: bool,
    /// Accept unwelded near-coincident boundary vertices.
    #[arg(long)]
    allow_cracks: bool,
}

impl LoadArgs {
    fn options(&self) -> LoadOptions {
        LoadOptions {
            validate: ValidateOptions {
                weld: self.weld,
                fix_orientation: self.fix_orientation,
                allow_non_manifold: self.allow_non_manifold,
                allow_cracks: self.allow_cracks,
                ..ValidateOptions::default()
            },
            ..LoadOptions::default()
        }
    }
}

/// The smoothing width, relative or absolute.
#[derive(Args, Clone)]
struct SigmaArgs {
    /// Smoothing width as a fraction of the bounding box's major axis.
    #[arg(long, default_value_t = 0.005, conflicts_with = "sigma_abs")]
    sigma: f64,
    /// Smoothing width in model units (overrides --sigma).
    #[arg(long, value_name = "S")]
    sigma_abs: Option<f64>,
}

impl SigmaArgs {
    fn absolute(&self, major_axis: f64) -> f64 {
        self.sigma_abs.unwrap_or(self.sigma * major_axis)
    }
}

#[derive(Args)]
struct InfoArgs {
    /// Mesh file (OBJ, PLY, STL, OFF).
    mesh: PathBuf,
    /// Dihedral angle (degrees) above which an edge counts as a feature edge.
    #[arg(long, default_value_t = 30.0)]
    feature_angle: f64,
    #[command(flatten)]
    patches: PatchArgs,
    /// RMS residual (fraction of the major axis) up to which a patch counts as
    /// exactly its simplest fitted kind (plane, sphere, cylinder, cone, quadric).
    #[arg(long, default_value_t = wnoffset::mesh::patches::DEFAULT_CLASSIFY_TOLERANCE)]
    classify_tolerance: f64,
    /// Also write the facts as JSON to this file (atomically).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Print nothing (with --json: only the file).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    load: LoadArgs,
}

/// Where patch ids come from, besides the file itself.
#[derive(Args, Clone)]
pub(crate) struct PatchArgs {
    /// Patch ids from FILE: one non-negative integer per line, one line per
    /// triangle of the input file (replaces the file's own patches).
    #[arg(long, value_name = "FILE", conflicts_with = "segment")]
    patches: Option<PathBuf>,
    /// Segment into patches bounded by feature edges (dihedral angle above
    /// --feature-angle), replacing the file's own patches.
    #[arg(long)]
    segment: bool,
}

impl PatchArgs {
    /// Applies `--patches` or `--segment` to the loaded mesh; with neither,
    /// meshes without patches are segmented only when `segment_if_none`.
    pub(crate) fn apply(
        &self,
        loaded: &mut LoadedMesh,
        feature_angle: f64,
        segment_if_none: bool,
    ) -> Result<()> {
        if let Some(path) = &self.patches {
            let ids = wnoffset::mesh::io::read_id_sidecar(path)?;
            loaded.mesh.patches = Some(loaded.face_ids_from_file(&ids, path)?);
        } else if self.segment || (segment_if_none && loaded.mesh.patches.is_none()) {
            let topo = wnoffset::mesh::Topology::new(&loaded.mesh);
            loaded.mesh.patches = Some(wnoffset::mesh::segment_by_features(
                &loaded.mesh,
                &topo,
                feature_angle,
            ));
        }
        Ok(())
    }
}

#[derive(Args)]
struct FieldArgs {
    /// Mesh file (OBJ, PLY, STL, OFF).
    mesh: PathBuf,
    /// Text file with one `x y z` per line (model units); `#` starts a comment.
    #[arg(long)]
    points: PathBuf,
    /// Also print the spatial gradient: `value gx gy gz` per line.
    #[arg(long)]
    gradient: bool,
    /// No warnings about the mesh (the values still print: they are the output).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    sigma: SigmaArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Clone, Copy, ValueEnum)]
enum AxisArg {
    X,
    Y,
    Z,
}

#[derive(Args)]
struct SliceArgs {
    /// Mesh file (OBJ, PLY, STL, OFF).
    mesh: PathBuf,
    /// Axis the plane is perpendicular to.
    #[arg(long, value_enum)]
    axis: AxisArg,
    /// Plane position as a fraction of the bounding box along the axis (0..=1).
    #[arg(long, default_value_t = 0.5)]
    at: f64,
    /// Samples along the longer side of the image.
    #[arg(long, default_value_t = 512)]
    res: usize,
    /// A square `res x res` image: the shorter side of the box is widened
    /// about its centre (pixels stay square).
    #[arg(long)]
    square: bool,
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write `x,y,z,w` rows to this CSV file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// No summary line (warnings and errors still print).
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    sigma: SigmaArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args)]
struct CheckArgs {
    /// `INPUT`: the one mesh to check; `INPUT OUTPUT`: an input and its
    /// offset (the output read without repairs); more meshes or folders: a
    /// batch, each checked alone, or against its offset in --offsets.
    #[arg(required = true, value_name = "MESH")]
    meshes: Vec<PathBuf>,
    /// A batch's offsets: each input's is `DIR/<name>.<ext>` (as `wnoffset
    /// offset --out-dir DIR` writes them).
    #[arg(long, value_name = "DIR")]
    offsets: Option<PathBuf>,
    /// Bounds the figures must meet, else the exit status is 1 (the missed
    /// ones are named): comma-separated `FIGURE OP BOUND` with OP one of
    /// < <= > >= ==, and FIGURE one of self_intersections, flipped,
    /// dihedral_mean, dihedral_p95 (degrees), p05, median, p95 (smooth
    /// distance / target, need --target), min_angle (degrees); `targets`
    /// stands for the five of docs/RESULTS.md:
    /// self_intersections==0,flipped==0,dihedral_mean<1,p05>=0.98,p95<=1.02,min_angle>=10.
    #[arg(long, value_name = "LIST")]
    require: Vec<String>,
    /// No table (errors and missed requirements still print).
    #[arg(long)]
    quiet: bool,
    /// Target offset distance: `2%` of the input's bounding-box major axis, or
    /// model units; negative for an inward offset. Distances are also given / target.
    #[arg(long, allow_hyphen_values = true, value_name = "D")]
    target: Option<wnoffset::metrics::TargetDistance>,
    /// Write the full report as JSON to this file (atomically).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write every measured feature edge as a CSV line to this file
    /// (atomically): its edge and vertex ids, midpoint in the input, the
    /// patches of its two faces, its signed dihedral angle in the input and
    /// the output and their difference (degrees). Shows where creases were lost.
    #[arg(long, value_name = "FILE")]
    dihedral_csv: Option<PathBuf>,
    /// Write every output vertex as a CSV line to this file (atomically): its
    /// id, input and output position, class (smooth, miter, feature or
    /// unused), signed distance (to the mitered offset in the miter zone) and
    /// that over the target, and whether the exact offset keeps its offset
    /// point (with --target). Shows where the offset fell short
    #[arg(long, value_name = "FILE")]
    distance_csv: Option<PathBuf>,
    /// Dihedral angle (degrees) above which an input edge is a feature edge
    /// (patch boundaries are used instead when the input has patch ids).
    #[arg(long, default_value_t = 30.0, value_name = "DEG")]
    feature_angle: f64,
    /// Least number of random surface samples per mesh for the Hausdorff
    /// distance (besides vertices and face barycentres).
    #[arg(long, default_value_t = 100_000)]
    samples: usize,
    #[command(flatten)]
    load: LoadArgs,
    #[command(flatten, next_help_heading = "Batch")]
    batch: batch::BatchArgs,
}

#[derive(Args)]
struct BenchFieldArgs {
    /// Mesh file (OBJ, PLY, STL, OFF).
    mesh: PathBuf,
    /// Timed repetitions; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Barycentres checked against the slow reference.
    #[arg(long, default_value_t = 64)]
    check: usize,
    /// Also check points 1 and 3 sigma off each checked barycentre, on both
    /// sides along its face's normal (the accuracy the field must keep within
    /// 3 sigma of the surface); the timed evaluation stays at the barycentres.
    #[arg(long)]
    off_surface: bool,
    /// Time (and check) the points this many sigmas off the barycentres
    /// along their faces' normals instead of the barycentres themselves,
    /// e.g. 0.5: where an offset step's residuals evaluate the field, a
    /// step's distance from the surface (0: on it).
    #[arg(long, default_value_t = 0.0)]
    lift: f64,
    /// Use the offset engine's field options (`FieldOptions::offsetting`)
    /// instead of the default, 1e-4-accurate ones.
    #[arg(long)]
    offsetting: bool,
    /// Override `FieldOptions::beta` (cluster acceptance, in cluster radii).
    #[arg(long)]
    beta: Option<f64>,
    /// Override `FieldOptions::near_sigmas` (smoothed-kernel radius in sigmas).
    #[arg(long)]
    near_sigmas: Option<f64>,
    /// Override `FieldOptions::angular_order` (near-triangle quadrature order).
    #[arg(long)]
    angular_order: Option<usize>,
    /// Override `FieldOptions::leaf_size` (faces per BVH leaf).
    #[arg(long)]
    leaf_size: Option<usize>,
    /// Override `FieldOptions::near_expansion_sigmas` (clusters of at most
    /// this radius, in sigmas, are expanded inside the near radius; 0: none).
    #[arg(long)]
    near_expansion_sigmas: Option<f64>,
    #[command(flatten)]
    sigma: SigmaArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args)]
struct BenchSolveArgs {
    /// Mesh file (OBJ, PLY, STL, OFF).
    mesh: PathBuf,
    /// Signed offset distance (sets the first step's direction): model units or `2%`.
    #[arg(long, default_value = "2%", allow_hyphen_values = true)]
    distance: String,
    /// Gaussian width of the field, relative to the major axis.
    #[arg(long, default_value_t = 0.005)]
    sigma: f64,
    /// Timed repetitions of each solve; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// The solves are also timed at the first LM damping divided by this (later iterations).
    #[arg(long, default_value_t = 16.0)]
    lambda_divisor: f64,
    /// CG relative-residual tolerances to compare (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [1e-2, 1e-3])]
    pcg_tolerance: Vec<f64>,
    /// CG iteration cap per solve.
    #[arg(long, default_value_t = wnoffset::offset::PcgOptions::default().max_iterations)]
    pcg_max_iterations: usize,
    /// Only the solvers whose name (as printed) contains one of these (comma-separated).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Offset steps run with each solver (from the input), each reported.
    #[arg(long, default_value_t = 1)]
    steps: usize,
    /// Only the linear solves, no full LM step per solver.
    #[arg(long)]
    no_step: bool,
    /// Also print the energy along fractions of the Cholesky step against the
    /// linear model (checks the Jacobian; costs three residual evaluations per damping).
    #[arg(long)]
    probe: bool,
    /// Benchmark the mesh as is even when `wnoffset offset` would prepare it first.
    #[arg(long)]
    no_prepare: bool,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args)]
struct BenchPrepareArgs {
    /// Mesh file (OBJ, PLY, STL, OFF), read as `wnoffset prepare` reads it.
    mesh: PathBuf,
    /// Timed repetitions; the median is reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    #[command(flatten)]
    tuning: prepare::PrepareTuning,
}

fn main() -> std::process::ExitCode {
    quit_quietly_on_a_closed_pipe();
    // Library warnings (rayon, faer) on stderr; RUST_LOG=info and finer for more.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    // clap itself exits with 2 on a usage error.
    let cli = Cli::parse();
    exit::exit_code(run(cli))
}

/// `wnoffset info mesh.obj | head` ends quietly when `head` stops reading,
/// as Unix tools do, instead of panicking on the failed write (Rust ignores
/// SIGPIPE by default).
fn quit_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restoring a signal's default disposition at the start of
    // `main`, before any thread exists, has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info(a) => info::info(&a),
        Command::Offset(a) => offset::offset(&a),
        Command::Layer(a) => layer::layer(&a),
        Command::Prepare(a) => prepare::prepare_cmd(&a),
        Command::Field(a) => field::field(&a),
        Command::Slice(a) => slice::slice(&a),
        Command::Check(a) => check::check(&a),
        Command::Bench(BenchCommand::Field(a)) => bench::bench_field(&a),
        Command::Bench(BenchCommand::Solve(a)) => bench::bench_solve(&a),
        Command::Bench(BenchCommand::Prepare(a)) => bench::bench_prepare(&a),
    }
}

/// Where a command's messages go: stderr for one file, a log for each file of a batch.
pub(crate) type Say<'a> = &'a (dyn Fn(&str) + Sync);

fn load(path: &Path, options: &LoadOptions) -> Result<LoadedMesh> {
    load_with(path, options, &|m: &str| eprintln!("{m}"))
}

/// [`load`], its warnings through `say`.
pub(crate) fn load_with(path: &Path, options: &LoadOptions, say: Say) -> Result<LoadedMesh> {
    let loaded = load_mesh(path, options)?;
    for w in &loaded.warnings {
        say(&format!("warning: {}: {w}", path.display()));
    }
    Ok(loaded)
}

fn build_field(loaded: &LoadedMesh, sigma: &SigmaArgs) -> Result<SmoothedWindingNumber> {
    build_field_with(loaded, sigma, FieldOptions::default())
}

/// [`build_field`] with explicit field options.
fn build_field_with(
    loaded: &LoadedMesh,
    sigma: &SigmaArgs,
    options: FieldOptions,
) -> Result<SmoothedWindingNumber> {
    let s = sigma.absolute(loaded.mesh.major_axis());
    SmoothedWindingNumber::new(&loaded.mesh, s, options)
        .with_context(|| format!("building the field of {}", loaded.source.display()))
}
