//! `wnoffset`: the command-line face of the library (info, field, slice, bench).

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};
use glam::DVec3;
use rayon::prelude::*;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;
use wnoffset::field::{
    Axis, FieldOptions, ReferenceOptions, SmoothedWindingNumber, reference_value,
    slice_axis_aligned,
};
use wnoffset::mesh::io::write_atomic;
use wnoffset::mesh::{
    EdgeKind, LoadOptions, LoadedMesh, Topology, ValidateOptions, classify_edges, load_mesh,
};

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
    /// Benchmarks (not tests): prints throughput figures.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Evaluates W at every face barycentre and reports evaluations per second.
    Field(BenchFieldArgs),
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
    load: LoadArgs,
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
    /// Output PNG.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write `x,y,z,w` rows to this CSV file.
    #[arg(long)]
    csv: Option<PathBuf>,
    #[command(flatten)]
    sigma: SigmaArgs,
    #[command(flatten)]
    load: LoadArgs,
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
    #[command(flatten)]
    sigma: SigmaArgs,
    #[command(flatten)]
    load: LoadArgs,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Info(a) => info(&a),
        Command::Field(a) => field(&a),
        Command::Slice(a) => slice(&a),
        Command::Bench(BenchCommand::Field(a)) => bench_field(&a),
    }
}

fn load(path: &Path, options: &LoadOptions) -> Result<LoadedMesh> {
    let loaded = load_mesh(path, options)?;
    for w in &loaded.warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    Ok(loaded)
}

fn build_field(loaded: &LoadedMesh, sigma: &SigmaArgs) -> Result<SmoothedWindingNumber> {
    let s = sigma.absolute(loaded.mesh.major_axis());
    SmoothedWindingNumber::new(&loaded.mesh, s, FieldOptions::default())
        .with_context(|| format!("building the field of {}", loaded.source.display()))
}

fn info(a: &InfoArgs) -> Result<()> {
    // Accept what can be inspected, so that `info` reports problems instead of stopping at the first.
    let mut options = a.load.options();
    options.validate.allow_non_manifold = true;
    options.validate.allow_cracks = true;
    let loaded = match load_mesh(&a.mesh, &options) {
        Ok(l) => l,
        Err(e) => bail!("{e}"),
    };
    let mesh = &loaded.mesh;
    let topo = Topology::new(mesh);
    let kinds = classify_edges(mesh, &topo, a.feature_angle);
    let count = |k: EdgeKind| kinds.iter().filter(|&&x| x == k).count();
    let (lo, hi) = mesh.bounding_box().unwrap_or((DVec3::ZERO, DVec3::ZERO));
    println!("file            {}", a.mesh.display());
    println!("vertices        {}", mesh.num_vertices());
    println!("faces           {}", mesh.num_faces());
    println!("edges           {}", topo.num_edges());
    println!("bbox min        {:.6} {:.6} {:.6}", lo.x, lo.y, lo.z);
    println!("bbox max        {:.6} {:.6} {:.6}", hi.x, hi.y, hi.z);
    println!("major axis      {:.6}", mesh.major_axis());
    println!(
        "mean edge       {:.6} ({:.2} sigma at the default sigma 0.005 x major axis)",
        mesh.mean_edge_length(),
        mesh.mean_edge_length() / (0.005 * mesh.major_axis()).max(f64::MIN_POSITIVE)
    );
    println!("components      {}", topo.num_components());
    println!("boundary loops  {}", topo.boundary_loops().len());
    match topo.genus() {
        Some(g) => println!("genus           {g}"),
        None => println!("genus           - (not a closed manifold)"),
    }
    let patches = mesh.patches.as_ref().map(|p| {
        let mut ids = p.clone();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    });
    println!(
        "patches         {}",
        patches.map_or("none".to_string(), |n| n.to_string())
    );
    if let Some(parts) = &loaded.parts {
        let mut ids = parts.clone();
        ids.sort_unstable();
        ids.dedup();
        println!("parts           {}", ids.len());
    }
    println!(
        "feature edges   {} ({} from {})",
        count(EdgeKind::Feature),
        if mesh.patches.is_some() {
            "patch boundaries"
        } else {
            "dihedral angle"
        },
        if mesh.patches.is_some() {
            "patch ids".to_string()
        } else {
            format!("{} deg", a.feature_angle)
        }
    );
    println!("signed volume   {:.6e}", mesh.signed_volume());
    let mut problems = Vec::new();
    if !topo.non_manifold_edges().is_empty() {
        problems.push(format!(
            "{} non-manifold edges (more than two faces); the offset needs a manifold mesh",
            topo.non_manifold_edges().len()
        ));
    }
    if !topo.inconsistent_edges().is_empty() {
        problems.push(format!(
            "{} edges with inconsistent orientation; try --fix-orientation",
            topo.inconsistent_edges().len()
        ));
    }
    if !topo.boundary_edges().is_empty() {
        problems.push(format!(
            "{} boundary edges in {} loops (open surface)",
            topo.boundary_edges().len(),
            topo.boundary_loops().len()
        ));
    }
    for w in &loaded.warnings {
        problems.push(w.to_string());
    }
    if problems.is_empty() {
        println!("problems        none");
    } else {
        println!("problems");
        for p in problems {
            println!("  - {p}");
        }
    }
    Ok(())
}

fn read_points(path: &Path) -> Result<Vec<DVec3>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading points from {}", path.display()))?;
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let nums: Vec<f64> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|t| !t.is_empty())
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| {
                format!(
                    "{}:{}: expected three numbers `x y z`",
                    path.display(),
                    i + 1
                )
            })?;
        if nums.len() != 3 || nums.iter().any(|x| !x.is_finite()) {
            bail!(
                "{}:{}: expected three finite numbers `x y z`, got `{line}`",
                path.display(),
                i + 1
            );
        }
        points.push(DVec3::new(nums[0], nums[1], nums[2]));
    }
    Ok(points)
}

fn field(a: &FieldArgs) -> Result<()> {
    let points = read_points(&a.points)?;
    let loaded = load(&a.mesh, &a.load.options())?;
    let field = build_field(&loaded, &a.sigma)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    if a.gradient {
        for s in field.samples(&points) {
            writeln!(
                out,
                "{} {} {} {}",
                s.value, s.gradient.x, s.gradient.y, s.gradient.z
            )?;
        }
    } else {
        for w in field.values(&points) {
            writeln!(out, "{w}")?;
        }
    }
    out.flush()?;
    Ok(())
}

fn slice(a: &SliceArgs) -> Result<()> {
    if !(0.0..=1.0).contains(&a.at) {
        bail!(
            "--at {} is outside [0, 1]: it is a fraction of the bounding box",
            a.at
        );
    }
    if a.res < 2 || a.res > 8192 {
        bail!("--res {} is outside 2..=8192", a.res);
    }
    let loaded = load(&a.mesh, &a.load.options())?;
    let field = build_field(&loaded, &a.sigma)?;
    let (lo, hi) = loaded
        .mesh
        .bounding_box()
        .context("the mesh has no vertices")?;
    let axis = match a.axis {
        AxisArg::X => Axis::X,
        AxisArg::Y => Axis::Y,
        AxisArg::Z => Axis::Z,
    };
    let grid = slice_axis_aligned(&field, lo, hi, axis, a.at, a.res, 0.05);
    let rgba = grid.to_rgba(&[(0.5, [0, 0, 0, 255])]);
    write_png(&a.output, grid.width as u32, grid.height as u32, &rgba)?;
    if let Some(csv) = &a.csv {
        write_atomic(csv, |w| {
            writeln!(w, "x,y,z,w")?;
            for row in 0..grid.height {
                for col in 0..grid.width {
                    let p = grid.point(col, row);
                    writeln!(w, "{},{},{},{}", p.x, p.y, p.z, grid.value(col, row))?;
                }
            }
            Ok(())
        })?;
    }
    eprintln!(
        "wrote {} ({}x{}, plane {:?} = {:.6}, W range {:.4}..{:.4})",
        a.output.display(),
        grid.width,
        grid.height,
        axis,
        grid.offset,
        grid.values.iter().copied().fold(f64::INFINITY, f64::min),
        grid.values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    );
    Ok(())
}

fn write_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    write_atomic(path, |w| {
        let mut enc = png::Encoder::new(w, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(rgba)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)?;
        Ok(())
    })?;
    Ok(())
}

fn bench_field(a: &BenchFieldArgs) -> Result<()> {
    let loaded = load(&a.mesh, &a.load.options())?;
    let mesh = &loaded.mesh;
    let sigma = a.sigma.absolute(mesh.major_axis());
    let t = Instant::now();
    let field = build_field(&loaded, &a.sigma)?;
    let build = t.elapsed().as_secs_f64();
    let points: Vec<DVec3> = (0..mesh.num_faces())
        .map(|f| mesh.face_centroid(f))
        .collect();
    let mut times = Vec::new();
    let mut values = Vec::new();
    for _ in 0..a.repeat.max(1) {
        let t = Instant::now();
        values = field.values(&points);
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let stride = (points.len() / a.check.max(1)).max(1);
    let checked: Vec<usize> = (0..points.len()).step_by(stride).collect();
    let max_err = checked
        .par_iter()
        .map(|&i| {
            (values[i] - reference_value(mesh, sigma, points[i], ReferenceOptions::default())).abs()
        })
        .reduce(|| 0.0, f64::max);
    println!(
        "mesh            {} ({} vertices, {} faces)",
        a.mesh.display(),
        mesh.num_vertices(),
        mesh.num_faces()
    );
    println!(
        "sigma           {sigma:.6e} model units ({} of the major axis)",
        sigma / mesh.major_axis()
    );
    println!("threads         {}", rayon::current_num_threads());
    println!("build           {:.3} s", build);
    println!(
        "evaluation      median {:.3} s over {} runs (min {:.3}, max {:.3})",
        median,
        times.len(),
        times[0],
        times[times.len() - 1]
    );
    println!(
        "throughput      {:.0} evaluations/s",
        points.len() as f64 / median
    );
    println!(
        "max |W - ref|   {:.3e} over {} barycentres",
        max_err,
        checked.len()
    );
    Ok(())
}
