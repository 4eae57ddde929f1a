//! `wnoffset-editor`: parses the command line and starts the desktop editor.

use anyhow::{Result, anyhow, bail};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use wnoffset::app::state::{ParamsUi, SideTab};
use wnoffset::app::{EditorApp, StartOptions, default_model_path};

const HELP: &str = "wnoffset-editor [--open MESH] [--run-steps N] [--screenshot OUT.png]
                [--slice AXIS=POS] [--tab slice|metrics|patches] [--size WxH]
                [--distance D%|D] [--sigma S] [--auto-segment] [--paint X,Y]

Opens the editor on MESH (default: the last file, or the bundled model).
  --run-steps N        run N offset steps right away
  --screenshot OUT     once the steps (and slice/metrics) are done, save a
                       window screenshot as PNG and exit (0 on success)
  --slice z=0.5        show the field slice on that plane (of the offset mesh
                       once steps ran); a free plane by its normal: 1,1,0=0.5
  --tab metrics        open that side tab (metrics are computed for screenshots)
  --size 1280x800      window size in points
  --distance 2%        offset distance (percent of the major axis, or model units)
  --sigma 0.005        kernel width relative to the major axis
  --auto-segment       with --screenshot: first split the mesh into patches
                       at its feature edges
  --paint 0.5,0.5      with --screenshot: first paint a brush stroke into a new
                       patch there (fractions of the viewport's width and
                       height); shows the patches tab";

/// Where a `--slice` plane lies.
enum SliceArg {
    /// Axis 0..3 and position.
    Axis(usize, f64),
    /// Free plane normal and position.
    Free([f64; 3], f64),
}

fn parse_slice(text: &str) -> Result<SliceArg> {
    let (axis, at) = text
        .split_once('=')
        .ok_or_else(|| anyhow!("--slice wants AXIS=POS like z=0.5, not `{text}`"))?;
    let normal = if axis.contains(',') {
        let n: Vec<f64> = axis
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow!("--slice normal `{axis}` is not three numbers NX,NY,NZ"))?;
        match n[..] {
            [x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) && [x, y, z] != [0.0; 3] => {
                Some([x, y, z])
            }
            _ => bail!("--slice normal `{axis}` is not three numbers, not all zero"),
        }
    } else {
        None
    };
    let axis = match axis.trim() {
        _ if normal.is_some() => 0,
        "x" | "X" => 0,
        "y" | "Y" => 1,
        "z" | "Z" => 2,
        other => bail!("--slice axis `{other}` is not x, y, z or a normal NX,NY,NZ"),
    };
    let at: f64 = at
        .trim()
        .parse()
        .map_err(|_| anyhow!("--slice position `{at}` is not a number in [0, 1]"))?;
    if !(0.0..=1.0).contains(&at) {
        bail!("--slice position {at} is outside [0, 1]");
    }
    Ok(match normal {
        Some(n) => SliceArg::Free(n, at),
        None => SliceArg::Axis(axis, at),
    })
}

fn parse_point(text: &str) -> Result<[f32; 2]> {
    let bad = || anyhow!("--paint wants X,Y fractions of the viewport like 0.5,0.4, not `{text}`");
    let (x, y) = text.split_once(',').ok_or_else(bad)?;
    let x: f32 = x.trim().parse().map_err(|_| bad())?;
    let y: f32 = y.trim().parse().map_err(|_| bad())?;
    if !((0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&y)) {
        return Err(bad());
    }
    Ok([x, y])
}

fn parse_size(text: &str) -> Result<[f32; 2]> {
    let bad = || anyhow!("--size wants WIDTHxHEIGHT like 1280x800, not `{text}`");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: f32 = w.trim().parse().map_err(|_| bad())?;
    let h: f32 = h.trim().parse().map_err(|_| bad())?;
    if !(w >= 200.0 && h >= 150.0 && w.is_finite() && h.is_finite()) {
        bail!("--size {text} is too small (at least 200x150)");
    }
    Ok([w, h])
}

fn main() -> Result<()> {
    let mut args = std::env::args_os().skip(1);
    let mut options = StartOptions::default();
    let mut size = [1280.0, 800.0];
    let mut params: Option<ParamsUi> = None;
    let value = |args: &mut dyn Iterator<Item = std::ffi::OsString>, flag: &str| {
        args.next()
            .and_then(|v| v.into_string().ok())
            .ok_or_else(|| anyhow!("{flag} needs a value; see --help"))
    };
    while let Some(arg) = args.next() {
        match arg.to_str() {
            Some("--open") => options.open = Some(PathBuf::from(value(&mut args, "--open")?)),
            Some("--run-steps") => {
                let v = value(&mut args, "--run-steps")?;
                options.run_steps = Some(
                    v.parse()
                        .map_err(|_| anyhow!("--run-steps `{v}` is not a count"))?,
                );
            }
            Some("--screenshot") => {
                options.screenshot = Some(PathBuf::from(value(&mut args, "--screenshot")?))
            }
            Some("--slice") => match parse_slice(&value(&mut args, "--slice")?)? {
                SliceArg::Axis(axis, at) => options.slice = Some((axis, at)),
                SliceArg::Free(n, at) => {
                    options.slice = Some((2, at));
                    options.slice_normal = Some(n);
                }
            },
            Some("--auto-segment") => options.auto_segment = true,
            Some("--paint") => {
                options.paint = Some(parse_point(&value(&mut args, "--paint")?)?);
                options.tab.get_or_insert(SideTab::Patches);
            }
            Some("--size") => size = parse_size(&value(&mut args, "--size")?)?,
            Some("--tab") => {
                options.tab = Some(match value(&mut args, "--tab")?.as_str() {
                    "slice" => SideTab::Slice,
                    "metrics" => SideTab::Metrics,
                    "patches" => SideTab::Patches,
                    other => bail!("--tab `{other}` is not slice, metrics or patches"),
                })
            }
            Some("--distance") => {
                let v = value(&mut args, "--distance")?;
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
            Some("--sigma") => {
                let v = value(&mut args, "--sigma")?;
                params.get_or_insert_with(ParamsUi::default).sigma = v
                    .parse()
                    .map_err(|_| anyhow!("--sigma `{v}` is not a number"))?;
            }
            Some("-h" | "--help") => {
                println!(
                    "{HELP}\n\nWithout --open and without a last file, the editor opens its bundled\nmodel, the ABC hex nut NH-Rep 00000006, from a copy in {}.",
                    std::env::temp_dir().display()
                );
                return Ok(());
            }
            _ => return Err(anyhow!("unknown argument {:?}; see --help", arg)),
        }
    }
    options.params = params;
    // Scripted runs must be repeatable, so they ignore saved settings.
    options.fresh = options.screenshot.is_some() || options.run_steps.is_some();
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
