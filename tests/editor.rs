//! The editor driven by egui_kittest with the wgpu renderer (lavapipe on CI):
//! open a gallery model, run two offset steps on the worker, change the
//! slice, and check the state and the rendered pixels.

use eframe::egui;
use eframe::egui_wgpu;
use egui_kittest::Harness;
use egui_kittest::wgpu::{WgpuTestRenderer, create_render_state, default_wgpu_setup};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wnoffset::app::state::{ParamsUi, SideTab};
use wnoffset::app::worker::{Command, SliceSource};
use wnoffset::app::{EditorApp, StartOptions};
use wnoffset::field::Axis;

fn gallery(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/gallery")
        .join(name)
}

/// Steps the harness until `done` holds, failing after `limit`.
fn wait_for(
    harness: &mut Harness<'_, EditorApp>,
    limit: Duration,
    what: &str,
    done: impl Fn(&EditorApp) -> bool,
) {
    let start = Instant::now();
    while !done(harness.state()) {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}; errors: {:?}",
            harness.state().document().errors
        );
        harness.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    // One more frame so the latest state is drawn.
    harness.step();
}

/// A rendered frame, RGBA8 rows top first.
struct Pixels {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

/// Pixels inside `rect` (points; the harness renders at 1 pixel per point) matching `pred`.
fn count(pixels: &Pixels, rect: egui::Rect, pred: impl Fn([u8; 4]) -> bool) -> usize {
    let Pixels {
        width: w,
        height: h,
        rgba,
    } = pixels;
    let (w, h) = (*w, *h);
    let x0 = rect.min.x.max(0.0) as u32;
    let y0 = rect.min.y.max(0.0) as u32;
    let x1 = (rect.max.x as u32).min(w);
    let y1 = (rect.max.y as u32).min(h);
    let mut n = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 4 * (y * w + x) as usize;
            if pred([rgba[i], rgba[i + 1], rgba[i + 2], rgba[i + 3]]) {
                n += 1;
            }
        }
    }
    n
}

fn reddish(p: [u8; 4]) -> bool {
    p[0] as i32 > p[1] as i32 + 40 && p[0] as i32 > p[2] as i32 + 40
}

fn bluish(p: [u8; 4]) -> bool {
    p[2] as i32 > p[0] as i32 + 30 && p[2] >= p[1]
}

#[test]
fn two_steps_slice_and_pixels() {
    let render_state = create_render_state(
        default_wgpu_setup(),
        egui_wgpu::RendererOptions::PREDICTABLE,
    );
    let options = StartOptions {
        open: Some(gallery("trimesh__groups.obj")),
        // A wide kernel and big steps keep the solve short.
        params: Some(ParamsUi {
            distance: 3.0,
            sigma: 0.02,
            o_hat: 0.3,
            ..ParamsUi::default()
        }),
        tab: Some(SideTab::Slice),
        fresh: true,
        ..StartOptions::default()
    };
    let app = EditorApp::with_context(
        &egui::Context::default(),
        Some(&render_state),
        None,
        options,
    );
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1200.0, 760.0))
        .renderer(WgpuTestRenderer::from_render_state(render_state))
        .build_ui_state(|ui, app: &mut EditorApp| app.frame(ui), app);

    let t = Instant::now();
    wait_for(
        &mut harness,
        Duration::from_secs(20),
        "the model to load",
        |a| a.document().input.is_some(),
    );
    let faces = harness
        .state()
        .document()
        .input
        .as_ref()
        .map_or(0, |m| m.num_faces());
    assert_eq!(faces, 2308);
    // The patch ids of the OBJ groups came along.
    assert!(
        harness
            .state()
            .document()
            .input
            .as_ref()
            .is_some_and(|m| m.patches.is_some())
    );

    harness.state_mut().send(Command::Step);
    harness.state_mut().send(Command::Step);
    wait_for(
        &mut harness,
        Duration::from_secs(50),
        "two offset steps",
        |a| a.document().steps_done() >= 2 && !a.document().running,
    );
    let doc = harness.state().document();
    assert_eq!(doc.shown_step, 2, "the viewport follows the latest step");
    let report = doc.report.as_ref().expect("a report after two steps");
    assert_eq!(report.steps.len(), 2);
    assert!(
        !doc.progress.energies.is_empty(),
        "the energy plot has points"
    );
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
    println!("two steps after {:.1} s", t.elapsed().as_secs_f64());

    harness.state_mut().set_slice(0, 0.4, true);
    wait_for(
        &mut harness,
        Duration::from_secs(30),
        "the x slice of the offset",
        |a| {
            let d = a.document();
            !d.slice_pending
                && d.slice.as_ref().is_some_and(|s| {
                    s.result.grid.axis == Axis::X && s.result.source == SliceSource::Current
                })
        },
    );
    let doc = harness.state().document();
    let grid = &doc.slice.as_ref().expect("a slice").result.grid;
    assert!(
        grid.width.max(grid.height) >= 256,
        "slice is {}x{}",
        grid.width,
        grid.height
    );
    assert!(grid.values.iter().any(|&w| w > 0.9) && grid.values.iter().any(|&w| w < 0.1));

    let image = harness
        .render()
        .expect("the wgpu renderer draws the window");
    let (width, height) = image.dimensions();
    let pixels = Pixels {
        width,
        height,
        rgba: image.as_raw().clone(),
    };
    let viewport = harness
        .state()
        .viewport_rect()
        .expect("a viewport was drawn");
    let area = (viewport.width() * viewport.height()) as usize;
    let red = count(&pixels, viewport, reddish);
    let blue = count(&pixels, viewport, bluish);
    assert!(
        red > area / 200,
        "input (red) pixels in the viewport: {red} of {area}"
    );
    assert!(
        blue > area / 200,
        "offset (blue) pixels in the viewport: {blue} of {area}"
    );
    // The slice image (blue–white–red map) sits right of the viewport.
    let side = egui::Rect::from_min_max(
        egui::pos2(viewport.max.x + 1.0, viewport.min.y),
        egui::pos2(1200.0, viewport.max.y),
    );
    let slice_red = count(&pixels, side, reddish);
    let slice_blue = count(&pixels, side, bluish);
    assert!(
        slice_red > 500 && slice_blue > 500,
        "slice pixels: red {slice_red}, blue {slice_blue}"
    );
    if let Ok(dir) = std::env::var("WNOFFSET_EDITOR_SNAPSHOT") {
        let _ = image.save(Path::new(&dir).join("editor_test.png"));
    }
    println!("test done after {:.1} s", t.elapsed().as_secs_f64());
}

#[test]
fn bad_file_is_an_error_in_the_window() {
    let missing = gallery("does-not-exist.obj");
    let app = EditorApp::with_context(
        &egui::Context::default(),
        None,
        None,
        StartOptions {
            open: Some(missing),
            fresh: true,
            ..StartOptions::default()
        },
    );
    let mut harness = Harness::builder()
        .with_size(egui::vec2(900.0, 600.0))
        .build_ui_state(|ui, app: &mut EditorApp| app.frame(ui), app);
    wait_for(
        &mut harness,
        Duration::from_secs(10),
        "the load error",
        |a| !a.document().errors.is_empty(),
    );
    let doc = harness.state().document();
    assert!(doc.input.is_none());
    assert!(
        doc.errors[0].contains("does-not-exist.obj"),
        "{}",
        doc.errors[0]
    );
    // Run without a mesh is refused with an error, not a panic.
    harness.state_mut().send(Command::Step);
    wait_for(
        &mut harness,
        Duration::from_secs(10),
        "the no-mesh error",
        |a| a.document().errors.len() >= 2,
    );
}
