//! `wnoffset prepare`: repair and remesh raw CAD output into a mesh the
//! offset can use, and print what was done.

use anyhow::{Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use wnoffset::mesh::io::read_mesh;
use wnoffset::mesh::{
    DEFAULT_CURVATURE_ANGLE, DEFAULT_EDGE_SIGMAS, DEFAULT_MAX_DEVIATION,
    DEFAULT_PRIMITIVE_TOLERANCE, DEFAULT_SLIVER_SIGMAS, EdgeLength, LoadOptions, PrepareOptions,
    prepare, save_mesh, suitability,
};

/// Arguments of `wnoffset prepare`.
#[derive(Args)]
pub(crate) struct PrepareArgs {
    /// Input mesh (OBJ, PLY, STL, OFF); it is read as stored, the repairs happen here.
    input: PathBuf,
    /// Output mesh (OBJ keeps patch ids as `g patch_<id>` groups); never the input.
    #[arg(short, long)]
    output: PathBuf,
    /// Also write what was done (the preparation's report and the
    /// suitability before and after) as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    tuning: PrepareTuning,
}

/// How a mesh is repaired and remeshed: the options `wnoffset prepare` and
/// `wnoffset bench prepare` share.
#[derive(Args)]
pub(crate) struct PrepareTuning {
    /// Target edge length in model units.
    #[arg(long, value_name = "L", conflicts_with = "edge_sigma")]
    edge: Option<f64>,
    /// Target edge length in sigmas (default 3).
    #[arg(long, value_name = "K")]
    edge_sigma: Option<f64>,
    #[command(flatten)]
    sigma: crate::SigmaArgs,
    /// Dihedral angle (degrees) above which an edge is a feature edge (without patch ids).
    #[arg(long, default_value_t = 30.0, value_name = "DEG")]
    feature_angle: f64,
    /// Weld vertices closer than EPS (model units); by default only a mesh with cracks is
    /// welded, just enough to close them.
    #[arg(long, value_name = "EPS")]
    weld: Option<f64>,
    /// Re-orient inconsistent faces (closed parts outward) instead of failing.
    #[arg(long)]
    fix_orientation: bool,
    /// Remeshing iterations.
    #[arg(long, default_value_t = 10)]
    iterations: usize,
    /// Merge patches narrower than K sigmas (2 area / perimeter) into a neighbour
    /// before remeshing; 0 keeps every patch.
    #[arg(long, default_value_t = DEFAULT_SLIVER_SIGMAS, value_name = "K")]
    sliver_width: f64,
    /// Remesh patches whose vertices lie on a plane, sphere, cylinder or cone (RMS distance
    /// up to TOL times the major axis) onto that surface instead of onto its chords; 0 turns
    /// this off.
    #[arg(long, default_value_t = DEFAULT_PRIMITIVE_TOLERANCE, value_name = "TOL")]
    primitive_tolerance: f64,
    /// Largest angle (degrees) one remeshed edge may turn through on a curved patch or
    /// feature curve; larger values give fewer, longer edges on fillets and small holes.
    #[arg(long, default_value_t = DEFAULT_CURVATURE_ANGLE, value_name = "DEG")]
    curvature_angle: f64,
    /// Largest chordal deviation of a remeshed edge from a curved input surface, as a
    /// fraction of the major axis; 0 leaves only the angle bound.
    #[arg(long, default_value_t = DEFAULT_MAX_DEVIATION, value_name = "F")]
    max_deviation: f64,
    /// Only repair (weld, drop degenerate faces, orientation); do not remesh.
    #[arg(long)]
    no_remesh: bool,
    #[command(flatten)]
    bounds: PrepareBounds,
}

/// The bounds on what preparing a mesh may cost, shared with `wnoffset offset`.
#[derive(Args, Clone, Copy)]
pub(crate) struct PrepareBounds {
    /// Refuse to remesh when the target edge would need more faces than N.
    #[arg(long, value_name = "N", default_value_t = PrepareOptions::default().max_faces)]
    pub max_faces: usize,
    /// Prepare the mesh even when faces are torn across it (long edges
    /// folding back beside faces that pass through the surface, the mark of
    /// shifted vertex indices); by default such a file is refused at once.
    #[arg(long)]
    pub allow_torn: bool,
}

impl PrepareTuning {
    /// The library's options for preparing the mesh read from `source`.
    pub(crate) fn options(&self, source: &Path) -> PrepareOptions {
        PrepareOptions {
            sigma: self.sigma.sigma,
            sigma_abs: self.sigma.sigma_abs,
            edge: match (self.edge, self.edge_sigma) {
                (Some(l), _) => EdgeLength::Absolute(l),
                (None, Some(k)) => EdgeLength::Sigmas(k),
                (None, None) => EdgeLength::Sigmas(DEFAULT_EDGE_SIGMAS),
            },
            feature_angle: self.feature_angle,
            iterations: self.iterations,
            weld: self.weld,
            fix_orientation: self.fix_orientation,
            remesh: !self.no_remesh,
            sliver_width: self.sliver_width,
            primitive_tolerance: self.primitive_tolerance,
            curvature_angle: self.curvature_angle,
            max_deviation: self.max_deviation,
            max_faces: self.bounds.max_faces,
            allow_torn: self.bounds.allow_torn,
            source: source.to_path_buf(),
        }
    }
}

/// Whether two paths name the same file (the output may not exist yet).
fn same_file(a: &Path, b: &Path) -> bool {
    let canonical = |p: &Path| -> Option<PathBuf> {
        if let Ok(c) = p.canonicalize() {
            return Some(c);
        }
        let parent = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(parent.canonicalize().ok()?.join(p.file_name()?))
    };
    a == b || matches!((canonical(a), canonical(b)), (Some(x), Some(y)) if x == y)
}

/// Runs `wnoffset prepare`.
pub(crate) fn prepare_cmd(a: &PrepareArgs) -> Result<()> {
    if same_file(&a.input, &a.output) {
        bail!(
            "refusing to overwrite the input {}: choose another --output",
            a.input.display()
        );
    }
    let (mesh, warnings) = read_mesh(&a.input, &LoadOptions::default())?;
    for w in &warnings {
        eprintln!("warning: {}: {w}", a.input.display());
    }
    let say = |line: String| {
        if !a.quiet {
            println!("{line}");
        }
    };
    let options = a.tuning.options(&a.input);
    let before = suitability(&mesh, options.sigma_for(&mesh));
    say(format!("file            {}", a.input.display()));
    say(format!("before          {before}"));
    let spinner = crate::progress::spinner(
        a.quiet,
        &format!(
            "preparing {} faces: repairs, then remeshing",
            mesh.num_faces()
        ),
    );
    let prepared = prepare(&mesh, &options);
    spinner.finish_and_clear();
    let prepared = prepared?;
    say(prepared.report.to_string());
    let after = suitability(&prepared.mesh, prepared.report.sigma);
    say(format!("after           {after}"));
    save_mesh(&a.output, &prepared.mesh)?;
    say(format!("written         {}", a.output.display()));
    if let Some(path) = &a.json {
        let json = serde_json::to_string_pretty(&serde_json::json!({
            "input": a.input,
            "output": a.output,
            "before": before.to_string(),
            "after": after.to_string(),
            "report": prepared.report.to_string(),
            "faces": prepared.mesh.num_faces(),
            "vertices": prepared.mesh.num_vertices(),
        }))?;
        wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, json.as_bytes()))?;
    }
    Ok(())
}
