//! `wnoffset-editor`: parses the command line and starts the desktop editor.

use anyhow::{Result, anyhow, bail};
use clap::Parser;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use wnoffset::app::colormap::ColorBy;
use wnoffset::app::state::{ParamsUi, SideTab};
use wnoffset::app::{EditorApp, StartOptions, default_model_path};

/// The desktop editor of wnoffset: offsets a triangle mesh by the smoothed
/// winding number and shows the field, the metrics and the patches.
///
/// Without --open and without a last file, it opens its bundled model, the
/// ABC hex nut NH-Rep 00000006, from a copy in the temporary directory.
/// Under a headless session run it with `xvfb-run`.
#[derive(Parser, Debug)]
#[command(name = "wnoffset-editor", version)]
struct Args {
    /// Mesh to open (.obj, .off, .ply, .stl); default: the last file, or the bundled model.
    #[arg(long, value_name = "MESH")]
    open: Option<PathBuf>,
    /// Run N offset steps right away.
    #[arg(long, value_name = "N")]
    run_steps: Option<usize>,
    /// Once the steps (and slice, metrics) are done, save a window screenshot as PNG and exit.
    #[arg(long, value_name = "OUT.png")]
    screenshot: Option<PathBuf>,
    /// Once the steps (and metrics) are done, save the report File > Save report writes
    /// (`wnoffset offset --json`'s shape, with the metrics when --tab metrics computed them)
    /// and exit.
    #[arg(long, value_name = "OUT.json")]
    report: Option<PathBuf>,
    /// Show the field slice on that plane (of the offset once steps ran):
    /// z=0.5 for an axis, 1,1,0=0.5 for a free plane by its normal.
    #[arg(long, value_name = "AXIS=POS", value_parser = parse_slice)]
    slice: Option<SliceArg>,
    /// Open that side tab (metrics are computed for scripted runs).
    #[arg(long, value_enum)]
    tab: Option<TabArg>,
    /// Window size in points.
    #[arg(long, value_name = "WxH", default_value = "1280x800", value_parser = parse_size)]
    size: [f32; 2],
    /// Offset distance: percent of the major axis (2%) or model units; negative is inward.
    #[arg(long, value_name = "D", allow_hyphen_values = true)]
    distance: Option<String>,
    /// Kernel width relative to the major axis.
    #[arg(long, value_name = "S")]
    sigma: Option<f64>,
    /// With --screenshot: first split the mesh into patches at its feature edges.
    #[arg(long)]
    auto_segment: bool,
    /// With --screenshot: first paint a brush stroke into a new patch there
    /// (fractions of the viewport's width and height, like 0.5,0.4); shows the patches tab.
    #[arg(long, value_name = "X,Y", value_parser = parse_point)]
    paint: Option<[f32; 2]>,
    /// Offset an input unsuitable for the field as it is (Run prepares it first by default, as
    /// `wnoffset offset` does).
    #[arg(long)]
    no_prepare: bool,
    /// Colour the offset by a measured value (the metrics are computed for it).
    #[arg(long, value_enum, value_name = "VALUE")]
    color_by: Option<ColorByArg>,
    /// With --screenshot: show the vertex probe at that point of the viewport, as a hover
    /// would (fractions of its width and height, like 0.5,0.5).
    #[arg(long, value_name = "X,Y", value_parser = parse_point)]
    probe: Option<[f32; 2]>,
    /// Cut the meshes at the slice plane.
    #[arg(long)]
    cut: bool,
    /// Open the Help window (keyboard shortcuts).
    #[arg(long)]
    show_help: bool,
}

/// The values `--color-by` names.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ColorByArg {
    /// Distance to the input over the target.
    Distance,
    /// The dihedral change at feature vertices.
    Dihedral,
    /// W of the input.
    Field,
}

/// The side tabs `--tab` names.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum TabArg {
    Slice,
    Metrics,
    Patches,
}

/// Where a `--slice` plane lies.
#[derive(Clone, Debug)]
enum SliceArg {
    /// Axis 0..3 and position.
    Axis(usize, f64),
    /// Free plane normal and position.
    Free([f64; 3], f64),
}

fn parse_slice(text: &str) -> Result<SliceArg> {
    let (axis, at) = text
        .split_once('=')
        .ok_or_else(|| anyhow!("wants AXIS=POS like z=0.5, not `{text}`"))?;
    let at: f64 = at
        .trim()
        .parse()
        .map_err(|_| anyhow!("position `{at}` is not a number in [0, 1]"))?;
    if !(0.0..=1.0).contains(&at) {
        bail!("position {at} is outside [0, 1]");
    }
    if axis.contains(',') {
        let n: Vec<f64> = axis
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow!("normal `{axis}` is not three numbers NX,NY,NZ"))?;
        return match n[..] {
            [x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) && [x, y, z] != [0.0; 3] => {
                Ok(SliceArg::Free([x, y, z], at))
            }
            _ => bail!("normal `{axis}` is not three numbers, not all zero"),
        };
    }
    let axis = match axis.trim() {
        "x" | "X" => 0,
        "y" | "Y" => 1,
        "z" | "Z" => 2,
        other => bail!("axis `{other}` is not x, y, z or a normal NX,NY,NZ"),
    };
    Ok(SliceArg::Axis(axis, at))
}

fn parse_point(text: &str) -> Result<[f32; 2]> {
    let bad = || anyhow!("wants X,Y fractions of the viewport like 0.5,0.4, not `{text}`");
    let (x, y) = text.split_once(',').ok_or_else(bad)?;
    let x: f32 = x.trim().parse().map_err(|_| bad())?;
    let y: f32 = y.trim().parse().map_err(|_| bad())?;
    if !((0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y)) {
        return Err(bad());
    }
    Ok([x, y])
}

fn parse_size(text: &str) -> Result<[f32; 2]> {
    let bad = || anyhow!("wants WIDTHxHEIGHT like 1280x800, not `{text}`");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: f32 = w.trim().parse().map_err(|_| bad())?;
    let h: f32 = h.trim().parse().map_err(|_| bad())?;
    if !(w >= 200.0 && h >= 150.0 && w.is_finite() && h.is_finite()) {
        bail!("{text} is too small (at least 200x150)");
    }
    Ok([w, h])
}

/// The start options and window size the arguments ask for.
fn start_options(args: Args) -> Result<(StartOptions, [f32; 2])> {
    let mut options = StartOptions {
        open: args.open,
        run_steps: args.run_steps,
        screenshot: args.screenshot,
        report: args.report,
        auto_segment: args.auto_segment,
        paint: args.paint,
        probe: args.probe,
        cut: args.cut,
        show_help: args.show_help,
        color_by: args.color_by.map(|c| match c {
            ColorByArg::Distance => ColorBy::DistanceOverTarget,
            ColorByArg::Dihedral => ColorBy::DihedralDeviation,
            ColorByArg::Field => ColorBy::InputField,
        }),
        tab: args.tab.map(|t| match t {
            TabArg::Slice => SideTab::Slice,
            TabArg::Metrics => SideTab::Metrics,
            TabArg::Patches => SideTab::Patches,
        }),
        ..StartOptions::default()
    };
    if options.paint.is_some() {
        options.tab.get_or_insert(SideTab::Patches);
    }
    match args.slice {
        Some(SliceArg::Axis(axis, at)) => options.slice = Some((axis, at)),
        Some(SliceArg::Free(n, at)) => {
            options.slice = Some((2, at));
            options.slice_normal = Some(n);
        }
        None => {}
    }
    let mut params: Option<ParamsUi> = None;
    if let Some(v) = &args.distance {
        let p = params.get_or_insert_with(ParamsUi::default);
        let (num, percent) = match v.trim().strip_suffix('%') {
            Some(n) => (n, true),
            None => (v.as_str(), false),
        };
        let d: f64 = num
            .trim()
            .parse()
            .map_err(|_| anyhow!("--distance `{v}` is not a distance"))?;
        p.distance = d.abs();
        p.outward = d >= 0.0;
        p.percent = percent;
    }
    if let Some(s) = args.sigma {
        params.get_or_insert_with(ParamsUi::default).sigma = s;
    }
    if args.no_prepare {
        params
            .get_or_insert_with(ParamsUi::default)
            .prepare_unsuitable = false;
    }
    options.params = params;
    // Scripted runs must be repeatable, so they ignore saved settings.
    options.fresh =
        options.screenshot.is_some() || options.run_steps.is_some() || options.report.is_some();
    Ok((options, args.size))
}

fn main() -> Result<()> {
    // wgpu's, eframe's and rfd's warnings on stderr; RUST_LOG=info and finer for more.
    // winit's complaints about a virtual X display (Xvfb) are noise there.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn,winit=error"))
        .init();
    let (options, size) = start_options(Args::parse())?;
    let path_for_message = options.open.clone().unwrap_or_else(default_model_path);
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        eprintln!(
            "wnoffset-editor: no display found (neither DISPLAY nor WAYLAND_DISPLAY is set).\n\
             The editor needs a desktop session; on a headless machine run it under Xvfb\n\
             (`xvfb-run cargo run --release`, also for --screenshot) or use the CLI, e.g.\n\
             `cargo run --release --bin wnoffset -- info {}`",
            path_for_message.display()
        );
        std::process::exit(2);
    }
    let native = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("wnoffset")
            .with_inner_size(size)
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        // The viewport renders its own depth; egui's pass needs none.
        depth_buffer: 0,
        ..Default::default()
    };
    let failed: Arc<Mutex<Option<Arc<std::sync::atomic::AtomicBool>>>> = Arc::new(Mutex::new(None));
    let failed_slot = failed.clone();
    eframe::run_native(
        "wnoffset",
        native,
        Box::new(move |cc| {
            let app = EditorApp::new(cc, options);
            if let Ok(mut slot) = failed_slot.lock() {
                *slot = Some(app.failure_flag());
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow!("could not start the editor window: {e}"))?;
    let failed = failed
        .lock()
        .ok()
        .and_then(|f| f.as_ref().map(|f| f.load(Ordering::Relaxed)))
        .unwrap_or(false);
    if failed {
        bail!("the scripted run reported errors (see above)");
    }
    Ok(())
}
