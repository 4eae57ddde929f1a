//! The editor driven by egui_kittest with the wgpu renderer (lavapipe on CI):
//! open a gallery model, run two offset steps on the worker, change the
//! slice, pick and paint patches, and check the state and the rendered pixels.

mod common;

use eframe::egui;
use eframe::egui_wgpu;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use egui_kittest::wgpu::{WgpuTestRenderer, create_render_state, default_wgpu_setup};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wnoffset::app::colormap::{ColorBy, ColorMap};
use wnoffset::app::state::{ParamsUi, PatchTool, Settings, SideTab};
use wnoffset::app::worker::{Command, SlicePlane, SliceSource};
use wnoffset::app::{EditorApp, StartOptions, patch_color};
use wnoffset::field::Axis;
use wnoffset::mesh::patches::classify_patches;
use wnoffset::mesh::{Topology, segment_by_features};

/// A model of the repository's own data (`assets/`), or a path there that
/// does not exist (for the tests of a failed load).
fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

/// An editor started with `options` in a window of `width` x `height`
/// points; drawn by the wgpu renderer (lavapipe on CI) when `rendered`, for
/// tests that look at pixels, else state only.
fn editor(
    options: StartOptions,
    width: f32,
    height: f32,
    rendered: bool,
) -> Harness<'static, EditorApp> {
    let render_state = rendered.then(|| {
        create_render_state(
            default_wgpu_setup(),
            egui_wgpu::RendererOptions::PREDICTABLE,
        )
    });
    let app = EditorApp::with_context(
        &egui::Context::default(),
        render_state.as_ref(),
        None,
        options,
    );
    let builder = Harness::builder().with_size(egui::vec2(width, height));
    let builder = match render_state {
        Some(rs) => builder.renderer(WgpuTestRenderer::from_render_state(rs)),
        None => builder,
    };
    builder.build_ui_state(|ui, app: &mut EditorApp| app.frame(ui), app)
}

/// Start options of a fresh editor (no stored settings) on `open`.
fn fresh_on(open: PathBuf) -> StartOptions {
    StartOptions {
        open: Some(open),
        fresh: true,
        ..StartOptions::default()
    }
}

/// A fresh editor on `open`, without a renderer: for tests that check state.
fn scripted_without_renderer(
    open: PathBuf,
    width: f32,
    height: f32,
) -> Harness<'static, EditorApp> {
    editor(fresh_on(open), width, height, false)
}

/// A fresh editor on `open` drawn by the wgpu renderer.
fn scripted_with_renderer(open: PathBuf, width: f32, height: f32) -> Harness<'static, EditorApp> {
    editor(fresh_on(open), width, height, true)
}

/// Waits until the worker has loaded the file the editor was opened on.
fn wait_for_input(harness: &mut Harness<'_, EditorApp>) {
    wait_for(harness, Duration::from_secs(20), "the mesh", |a| {
        a.document().input.is_some()
    });
}

/// Steps the harness until `done` holds, failing after `limit`.
fn wait_for(
    harness: &mut Harness<'_, EditorApp>,
    limit: Duration,
    what: &str,
    done: impl Fn(&EditorApp) -> bool,
) {
    // The limits are guards against a hung worker, not performance checks:
    // a loaded 2-core runner with software rendering takes several times
    // longer than an idle one.
    let limit = limit * 4;
    let start = Instant::now();
    while !done(harness.state()) {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}: {} steps done, running {}, done {}; errors: {:?}",
            harness.state().document().steps_done(),
            harness.state().document().running,
            harness.state().document().done,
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
    let options = StartOptions {
        open: Some(asset("trimesh__groups.obj")),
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
    let mut harness = editor(options, 1200.0, 760.0, true);

    let t = Instant::now();
    wait_for_input(&mut harness);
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

    // The metrics tab's button measures the shown step on the worker.
    harness.state_mut().settings_mut().tab = SideTab::Metrics;
    harness.step();
    harness.get_by_label("Compute metrics").click();
    wait_for(
        &mut harness,
        Duration::from_secs(30),
        "the metrics of step 2",
        |a| a.document().metrics.is_some(),
    );
    let m = harness
        .state()
        .document()
        .metrics
        .as_ref()
        .expect("metrics");
    assert_eq!(m.step, 2);
    let r = &m.report;
    assert_eq!(
        (r.self_intersections.num_pairs, r.flipped_faces.count),
        (0, 0)
    );
    // Two big steps reach the 3% (median 1.008 of it); the groups part is
    // thick enough that the exact offset keeps all its smooth surface.
    let kept = r
        .distance
        .smooth_kept
        .as_ref()
        .expect("kept-surface distances");
    let rel = kept.stats.relative.expect("kept smooth vertices");
    assert!((rel.median - 1.0).abs() < 0.05, "{rel:?}");
    assert_eq!(kept.left_out, 0, "{kept:?}");
    assert!(harness.query_by_label_contains("kept surface").is_some());
    // The curve that accounts for most of the dihedral mean, with its share.
    let worst = r.dihedral.curves.first().expect("a worst feature curve");
    assert!(
        worst.edges > 0 && worst.share_deg <= r.dihedral.mean_deg + 1e-12,
        "{worst:?}"
    );
    assert!(harness.query_by_label_contains("worst curve").is_some());
    println!("test done after {:.1} s", t.elapsed().as_secs_f64());
}

#[test]
fn bad_file_is_an_error_in_the_window() {
    let mut harness = scripted_without_renderer(asset("does-not-exist.obj"), 900.0, 600.0);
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

/// Renders the window into [`Pixels`].
fn render(harness: &mut Harness<'_, EditorApp>) -> Pixels {
    let image = harness
        .render()
        .expect("the wgpu renderer draws the window");
    let (width, height) = image.dimensions();
    Pixels {
        width,
        height,
        rgba: image.as_raw().clone(),
    }
}

/// Pixels inside `rect` that differ (by more than a rounding step) between two frames,
/// and the same count over the rest of `outer`.
fn changed(a: &Pixels, b: &Pixels, rect: egui::Rect, outer: egui::Rect) -> (usize, usize) {
    let (mut inside, mut outside) = (0, 0);
    for y in outer.min.y as u32..(outer.max.y as u32).min(a.height) {
        for x in outer.min.x as u32..(outer.max.x as u32).min(a.width) {
            let i = 4 * (y * a.width + x) as usize;
            let d = (0..3).any(|k| (a.rgba[i + k] as i32 - b.rgba[i + k] as i32).abs() > 3);
            if d {
                if rect.contains(egui::pos2(x as f32, y as f32)) {
                    inside += 1;
                } else {
                    outside += 1;
                }
            }
        }
    }
    (inside, outside)
}

/// Press and release the primary button at `pos`, one frame each.
fn click_at(harness: &mut Harness<'_, EditorApp>, pos: egui::Pos2) {
    harness.hover_at(pos);
    harness.step();
    for pressed in [true, false] {
        harness.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
        harness.step();
    }
    // Actions apply after the panels are drawn: one more frame shows their result.
    harness.step();
}

fn faces_per_patch(patches: &[u32]) -> HashMap<u32, usize> {
    let mut n = HashMap::new();
    for &p in patches {
        *n.entry(p).or_default() += 1;
    }
    n
}

#[test]
fn pick_paint_segment_and_free_slice() {
    let options = StartOptions {
        open: Some(asset("trimesh__groups.obj")),
        tab: Some(SideTab::Patches),
        fresh: true,
        ..StartOptions::default()
    };
    let mut harness = editor(options, 1400.0, 800.0, true);
    wait_for(
        &mut harness,
        Duration::from_secs(20),
        "the model and its patch fits to load",
        // The fits arrive after the mesh and fill the patch table, whose width
        // moves the viewport: pixels compared later must not see that.
        |a| a.document().caster.is_some() && !a.document().patch_fits.is_empty(),
    );
    assert!(harness.state().settings().view.patch_colors);
    let viewport = harness.state().viewport_rect().expect("a viewport");
    let centre = viewport.center();
    let patch_of = |app: &EditorApp, pos: egui::Pos2| {
        let f = app.face_at(pos)?;
        app.document().patches.as_ref().map(|p| p[f])
    };

    // Select: a click on the model selects the patch under it, one on the background none.
    let a = patch_of(harness.state(), centre).expect("the model fills the viewport centre");
    click_at(&mut harness, centre);
    assert_eq!(harness.state().document().selected_patch, Some(a));
    let corner = viewport.min + egui::vec2(5.0, 5.0);
    assert!(harness.state().face_at(corner).is_none());
    click_at(&mut harness, corner);
    assert_eq!(harness.state().document().selected_patch, None);
    click_at(&mut harness, centre);
    assert_eq!(harness.state().document().selected_patch, Some(a));

    // Mark it for quadric regularization.
    harness.get_by_label("quadric regularization").click();
    harness.step();
    assert!(harness.state().document().quadric_patches.contains(&a));
    // The table's own checkbox unmarks and marks it again.
    let row = format!("quadric regularization of patch {a}");
    harness.get_by_label(&row).click();
    harness.step();
    assert!(harness.state().document().quadric_patches.is_empty());
    harness.get_by_label(&row).click();
    harness.step();
    assert_eq!(harness.state().document().quadric_patches.len(), 1);

    // Paint: a brush stroke over another patch moves faces into the selected one.
    harness.get_by_label("brush").click();
    harness.step();
    assert_eq!(harness.state().settings().patch.tool, PatchTool::Brush);
    let radius = harness.state().settings().patch.brush_radius;
    let start = (1..12)
        .flat_map(|i| (1..12).map(move |j| (i, j)))
        .map(|(i, j)| {
            viewport.min
                + egui::vec2(
                    viewport.width() * i as f32 / 12.0,
                    viewport.height() * j as f32 / 12.0,
                )
        })
        .find(|&p| {
            let app = harness.state();
            let other = |q: egui::Pos2| patch_of(app, q).is_some_and(|b| b != a);
            other(p) && other(p + egui::vec2(40.0, 0.0))
        })
        .expect("a spot of another patch in view");
    let before = harness.state().document().patches.clone().expect("patches");
    let features_before = harness.state().document().feature_edges.clone();
    let fits_before = harness.state().document().patch_fits.clone();
    harness.remove_cursor();
    harness.step();
    let pixels_before = render(&mut harness);
    harness.hover_at(start);
    harness.step();
    harness.drag_at(start);
    harness.step();
    for k in 1..=10 {
        harness.hover_at(start + egui::vec2(4.0 * k as f32, 0.0));
        harness.step();
    }
    let end = start + egui::vec2(40.0, 0.0);
    harness.drop_at(end);
    harness.step();
    let doc = harness.state().document();
    let after = doc.patches.clone().expect("patches");
    let moved: Vec<usize> = (0..after.len())
        .filter(|&f| after[f] != before[f])
        .collect();
    assert!(moved.len() >= 3, "faces painted: {}", moved.len());
    assert!(moved.iter().all(|&f| after[f] == a && before[f] != a));
    assert_eq!(
        faces_per_patch(&after)[&a],
        faces_per_patch(&before)[&a] + moved.len()
    );
    assert_eq!(doc.selected_patch, Some(a));
    // The worker takes the new patches: their boundaries are the feature edges now.
    wait_for(
        &mut harness,
        Duration::from_secs(10),
        "the new feature edges and patch fits",
        |app| {
            let d = app.document();
            d.patches_sent == d.patches_version
                && d.feature_edges != features_before
                && !std::sync::Arc::ptr_eq(&d.patch_fits, &fits_before)
        },
    );
    harness.remove_cursor();
    harness.step();
    let pixels_after = render(&mut harness);
    let stroke = egui::Rect::from_min_max(start, end).expand(radius + 4.0);
    let (inside, outside) = changed(&pixels_before, &pixels_after, stroke, viewport);
    assert!(
        inside > 200,
        "pixels changed under the stroke: {inside} (outside {outside})"
    );
    assert!(
        outside < inside / 4,
        "pixels changed away from the stroke: {outside} (under it {inside})"
    );
    // Under the stroke the painted faces take the selected patch's colour (shading
    // scales all channels alike, so compare chromaticity).
    let c = patch_color(a);
    let chroma = |r: f32, g: f32, b: f32| {
        let s = (r + g + b).max(1e-6);
        (r / s, g / s)
    };
    let want = chroma(c[0], c[1], c[2]);
    let like_a = |p: [u8; 4]| {
        let got = chroma(p[0] as f32, p[1] as f32, p[2] as f32);
        (got.0 - want.0).abs() < 0.03 && (got.1 - want.1).abs() < 0.03 && p[0].max(p[1]) > 40
    };
    let a_before = count(&pixels_before, stroke, like_a);
    let a_after = count(&pixels_after, stroke, like_a);
    assert!(
        a_after > a_before + 150,
        "pixels of patch {a}'s colour under the stroke: {a_before} -> {a_after}"
    );

    // Ctrl+Z takes the stroke back exactly, Ctrl+Shift+Z does it again, and
    // the worker follows both (its feature edges are the patches' boundaries).
    harness.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    harness.step();
    assert_eq!(
        harness.state().document().patches.as_ref(),
        Some(&before),
        "undo restores every face's patch id"
    );
    wait_for(
        &mut harness,
        Duration::from_secs(10),
        "the undone feature edges",
        |app| app.document().feature_edges == features_before,
    );
    harness.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    harness.step();
    assert_eq!(
        harness.state().document().patches.as_ref(),
        Some(&after),
        "redo restores the stroke"
    );
    wait_for(
        &mut harness,
        Duration::from_secs(10),
        "the redone feature edges",
        |app| app.document().feature_edges != features_before,
    );
    assert!(harness.state().document().quadric_patches.contains(&a));

    // Auto-segment by feature edges replaces the patches (and their marks).
    harness.get_by_label("Auto-segment").click();
    harness.step();
    assert!(harness.state().document().segment_pending);
    wait_for(
        &mut harness,
        Duration::from_secs(20),
        "the segmentation",
        |app| !app.document().segment_pending,
    );
    let doc = harness.state().document();
    let input = doc.input.as_ref().expect("input");
    let angle = harness.state().settings().patch.segment_angle;
    let want = segment_by_features(input, &Topology::new(input), angle);
    assert!(
        doc.patches.as_ref() == Some(&want),
        "the editor's patches are the library's segmentation"
    );
    assert!(faces_per_patch(&want).len() > 1);
    assert!(doc.quadric_patches.is_empty() && doc.selected_patch.is_none());
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
    let input = input.clone();
    // Edit > Undo takes the segmentation back (the stroke's patches and the
    // quadric mark return), Edit > Redo brings it again.
    harness.get_by_label("Edit").click();
    harness.step();
    harness.step();
    harness.get_by_label_contains("Undo").click();
    harness.step();
    assert_eq!(harness.state().document().patches.as_ref(), Some(&after));
    assert!(harness.state().document().quadric_patches.contains(&a));
    harness.get_by_label("Edit").click();
    harness.step();
    harness.step();
    harness.get_by_label_contains("Redo").click();
    harness.step();
    assert_eq!(harness.state().document().patches.as_ref(), Some(&want));

    // The patch table shows the library's surface fits of the new patches.
    wait_for(
        &mut harness,
        Duration::from_secs(20),
        "the patch fits",
        |app| app.document().patch_rows().iter().any(|r| r.kind.is_some()),
    );
    let fits = classify_patches(&input, &want, 1e-4);
    for row in harness.state().document().patch_rows() {
        let lib = fits.iter().find(|f| f.id == row.id).and_then(|f| f.fit);
        assert_eq!(
            row.kind,
            lib.map(|f| f.shape.kind().name()),
            "patch {}",
            row.id
        );
        assert_eq!(
            row.residual,
            fits.iter()
                .find(|f| f.id == row.id)
                .and_then(|f| f.relative_rms)
        );
    }

    // A free slice plane: computed on the worker, drawn in the scene and the panel.
    harness.get_by_label("Field slice").click();
    harness.step();
    harness
        .state_mut()
        .set_free_slice([1.0, 1.0, 0.0], 0.5, false);
    wait_for(
        &mut harness,
        Duration::from_secs(30),
        "the free slice",
        |app| {
            let d = app.document();
            !d.slice_pending
                && d.slice
                    .as_ref()
                    .is_some_and(|s| s.result.plane == SlicePlane::Free([1.0, 1.0, 0.0]))
        },
    );
    let grid = &harness
        .state()
        .document()
        .slice
        .as_ref()
        .expect("slice")
        .result
        .grid;
    assert!(
        grid.width.max(grid.height) >= 256,
        "{}x{}",
        grid.width,
        grid.height
    );
    let n = glam::DVec3::new(1.0, 1.0, 0.0).normalize();
    for (c, r) in [
        (0, 0),
        (grid.width - 1, grid.height - 1),
        (grid.width / 3, 7),
    ] {
        assert!((n.dot(grid.point(c, r)) - grid.offset).abs() < 1e-9);
    }
    assert!(grid.values.iter().any(|&w| w > 0.9) && grid.values.iter().any(|&w| w < 0.1));
    harness.state_mut().settings_mut().view.show_plane = false;
    harness.step();
    let without = render(&mut harness);
    harness.state_mut().settings_mut().view.show_plane = true;
    harness.step();
    let with = render(&mut harness);
    let (plane, _) = changed(&without, &with, viewport, viewport);
    let area = (viewport.width() * viewport.height()) as usize;
    assert!(
        plane > area / 50,
        "pixels the plane changed: {plane} of {area}"
    );
    let side = egui::Rect::from_min_max(
        egui::pos2(viewport.max.x + 1.0, viewport.min.y),
        egui::pos2(1400.0, viewport.max.y),
    );
    let (red, blue) = (count(&with, side, reddish), count(&with, side, bluish));
    assert!(
        red > 500 && blue > 500,
        "slice pixels: red {red}, blue {blue}"
    );
    if let Ok(dir) = std::env::var("WNOFFSET_EDITOR_SNAPSHOT") {
        let _ = harness
            .render()
            .map(|i| i.save(Path::new(&dir).join("editor_patches_test.png")));
    }
}

/// eframe storage in memory.
#[derive(Default)]
struct MemoryStorage(HashMap<String, String>);

impl eframe::Storage for MemoryStorage {
    fn get_string(&self, key: &str) -> Option<String> {
        self.0.get(key).cloned()
    }
    fn set_string(&mut self, key: &str, value: String) {
        self.0.insert(key.to_string(), value);
    }
    fn remove_string(&mut self, key: &str) {
        self.0.remove(key);
    }
    fn flush(&mut self) {}
}

#[test]
fn settings_persist_through_eframe_storage() {
    use eframe::App;
    let mut saved = Settings::default();
    saved.patch.tool = PatchTool::Brush;
    saved.patch.brush_radius = 31.0;
    saved.slice.free = true;
    saved.slice.normal = [0.0, 1.0, 2.0];
    saved.params.sigma = 0.0123;
    saved.params.surface_miter = true;
    saved.tab = SideTab::Metrics;
    let mut storage = MemoryStorage::default();
    eframe::set_value(&mut storage, eframe::APP_KEY, &saved);
    let start = |fresh: bool, storage: &MemoryStorage| {
        EditorApp::with_context(
            &egui::Context::default(),
            None,
            Some(storage),
            StartOptions {
                open: Some(asset("does-not-exist.obj")),
                fresh,
                ..StartOptions::default()
            },
        )
    };
    // A normal start restores them; a scripted (fresh) one ignores them.
    let mut app = start(false, &storage);
    assert_eq!(app.settings(), &saved);
    // The panel's crease choice reaches the engine.
    assert!(app.settings().params.to_params().start.surface_miter);
    assert_eq!(start(true, &storage).settings(), &Settings::default());
    // What the user changes is written back on save.
    app.settings_mut().patch.brush_radius = 12.5;
    app.settings_mut().slice.at = 0.25;
    let mut out = MemoryStorage::default();
    app.save(&mut out);
    let back: Settings = eframe::get_value(&out, eframe::APP_KEY).expect("settings saved");
    assert_eq!(&back, app.settings());
    assert_eq!(back.patch.brush_radius, 12.5);
    let mut fresh = start(true, &storage);
    let mut none = MemoryStorage::default();
    fresh.save(&mut none);
    assert!(
        none.0.is_empty(),
        "a scripted run leaves the saved settings alone"
    );
}

#[test]
fn unsuitable_mesh_is_offered_preparation() {
    // At the default sigma (0.005) trimesh's groups has edges of 7.7 sigma:
    // the field cannot resolve them, and the offset panel says so.
    let mut harness = scripted_without_renderer(asset("trimesh__groups.obj"), 1100.0, 800.0);
    wait_for_input(&mut harness);
    let doc = harness.state().document();
    let before = doc.input.as_ref().map_or(0, |m| m.num_faces());
    assert!(
        doc.unsuitable.iter().any(|r| r.contains("sigma")),
        "reasons: {:?}",
        doc.unsuitable
    );
    harness.get_by_label("Prepare").click();
    wait_for(
        &mut harness,
        Duration::from_secs(60),
        "the prepared mesh",
        |a| {
            a.document()
                .input
                .as_ref()
                .is_some_and(|m| m.num_faces() != before)
        },
    );
    let doc = harness.state().document();
    let input = doc.input.as_ref().expect("prepared input");
    assert!(
        input.num_faces() > before,
        "remeshed to edges of a few sigma"
    );
    assert!(
        doc.unsuitable.is_empty(),
        "still unsuitable: {:?}",
        doc.unsuitable
    );
    assert!(doc.warnings.iter().any(|w| w.starts_with("prepared")));
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
}

/// What `wnoffset offset FILE --distance D --json` writes, as JSON.
fn cli_offset_report(input: &Path, distance: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("wnoffset-editor-vs-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (output, json) = (dir.join("offset.obj"), dir.join("offset.json"));
    common::run_ok(
        common::wnoffset_cli()
            .arg("offset")
            .arg(input)
            .arg("--output")
            .arg(&output)
            .args(["--distance", distance, "--quiet", "--json"])
            .arg(&json),
    );
    let report = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    report
}

/// The first impression: `cargo run --release`, Run with the defaults, the
/// Metrics tab. The bundled nut is unsuitable for the field as it is (needle
/// triangles), so Run prepares it first, as `wnoffset offset` does, and the
/// editor's figures and saved report are the CLI's for the same file.
#[test]
fn default_run_on_the_bundled_model_matches_the_cli() {
    let options = StartOptions {
        fresh: true,
        ..StartOptions::default()
    };
    let mut harness = editor(options, 1280.0, 800.0, false);
    wait_for_input(&mut harness);
    let path = harness.state().document().path.clone().expect("a file");
    assert!(
        !harness.state().document().unsuitable.is_empty(),
        "the bundled model is expected to need preparation"
    );
    harness.get_by_label("Run").click();
    wait_for(&mut harness, Duration::from_secs(300), "the run", |a| {
        a.document().done && !a.document().running
    });
    harness.state_mut().settings_mut().tab = SideTab::Metrics;
    harness.step();
    harness.get_by_label("Compute metrics").click();
    wait_for(&mut harness, Duration::from_secs(120), "the metrics", |a| {
        a.document()
            .metrics
            .as_ref()
            .is_some_and(|m| m.step == a.document().steps_done())
    });
    // The UI stays responsive while steps run: its own frame history.
    let (ui_ms, _) = harness
        .state()
        .frame_history()
        .median_ms(true)
        .expect("frames drawn while steps ran");
    println!("median UI build while a step ran: {ui_ms:.2} ms");
    assert!(ui_ms < 16.0, "median UI build {ui_ms} ms while a step ran");
    let doc = harness.state().document();
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
    assert!(
        doc.warnings
            .iter()
            .any(|w| w.starts_with("Run prepared the input first")),
        "the window says it prepared the input: {:?}",
        doc.warnings
    );
    let editor: serde_json::Value =
        serde_json::from_str(&doc.report_json().expect("a report").unwrap()).unwrap();
    let cli = cli_offset_report(&path, "2%");
    let faces = |r: &serde_json::Value| r["metrics"]["output"]["faces"].as_u64();
    let median = |r: &serde_json::Value| {
        r["metrics"]["distance"]["smooth"]["summary"]["median"]
            .as_f64()
            .expect("a smooth median")
    };
    assert_eq!(faces(&editor), faces(&cli), "face counts");
    assert!(
        (median(&editor) / median(&cli) - 1.0).abs() < 1e-3,
        "smooth median {} in the editor, {} from the CLI",
        median(&editor),
        median(&cli)
    );
    assert_eq!(
        editor["offset"]["steps"].as_array().map(Vec::len),
        cli["offset"]["steps"].as_array().map(Vec::len),
        "steps"
    );
    assert!(editor["prepared"].is_string() && cli["prepared"].is_string());
}

/// A key runs a step (N), and the Help window (F1) lists the shortcuts.
#[test]
fn a_key_runs_a_step_and_f1_lists_the_shortcuts() {
    let mut harness = scripted_with_renderer(asset("trimesh__groups.obj"), 1280.0, 800.0);
    wait_for_input(&mut harness);
    harness.state_mut().settings_mut().params.prepare_unsuitable = false;
    harness.step();
    harness.key_press(egui::Key::N);
    harness.step();
    assert!(harness.state().document().running, "N starts a step");
    wait_for(&mut harness, Duration::from_secs(120), "one step", |a| {
        a.document().steps_done() == 1 && !a.document().running
    });
    assert!(
        !harness.state().document().done,
        "one step of several, not the run"
    );
    harness.key_press(egui::Key::F1);
    harness.step();
    harness.step();
    harness.get_by_label("undo a patch edit or parameter change");
    harness.get_by_label("one step");
}

/// A cracked STL export (the repository's test data) fails to open as it
/// is; the window offers the weld `wnoffset offset` applies, and after the
/// button (and the orientation fix if the welded file asks for it) it opens.
#[test]
fn a_cracked_stl_opens_after_the_weld_button() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/trimesh__featuretype.STL");
    let mut harness = scripted_with_renderer(path, 1280.0, 800.0);
    wait_for(
        &mut harness,
        Duration::from_secs(20),
        "the repair offer",
        |a| a.document().repair.is_some(),
    );
    let offer = harness.state().document().repair.clone().expect("an offer");
    assert!(offer.problem.contains("cracks"), "{}", offer.problem);
    assert!(offer.repair.weld.is_some_and(|e| e > 0.0));
    assert!(harness.state().document().input.is_none());
    harness.get_by_label("Weld and open").click();
    harness.step();
    assert!(
        harness.state().document().repair.is_none(),
        "the button takes the offer"
    );
    for _ in 0..2 {
        wait_for(
            &mut harness,
            Duration::from_secs(20),
            "the file or another offer",
            |a| a.document().input.is_some() || a.document().repair.is_some(),
        );
        if harness.state().document().input.is_some() {
            break;
        }
        let next = harness.state().document().repair.clone().expect("an offer");
        assert!(next.repair.weld.is_some(), "the weld is kept: {next:?}");
        harness.step();
        harness.get_by_label(next.action).click();
        harness.step();
    }
    let doc = harness.state().document();
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
    let mesh = doc.input.as_ref().expect("the welded mesh is open");
    assert!(mesh.num_faces() > 0);
    assert!(
        wnoffset::mesh::Topology::new(mesh).is_closed(),
        "the weld closed the cracks"
    );
}

/// After "Compute metrics", the offset can be coloured by distance over
/// target (the viewport's pixels change to the map's colours), and hovering
/// the model probes the vertex under the cursor: its distance is the one
/// `wnoffset check --distance-csv` gives for that vertex.
#[test]
fn colouring_by_distance_and_the_vertex_probe_agree_with_check() {
    let options = StartOptions {
        open: Some(asset("trimesh__groups.obj")),
        tab: Some(SideTab::Metrics),
        fresh: true,
        ..StartOptions::default()
    };
    let mut harness = editor(options, 1280.0, 800.0, true);
    wait_for_input(&mut harness);
    harness.state_mut().settings_mut().params.prepare_unsuitable = false;
    harness.step();
    harness.key_press(egui::Key::N);
    harness.step();
    wait_for(&mut harness, Duration::from_secs(120), "one step", |a| {
        a.document().steps_done() == 1 && !a.document().running
    });
    harness.get_by_label("Compute metrics").click();
    harness.step();
    wait_for(&mut harness, Duration::from_secs(120), "the metrics", |a| {
        a.document().metrics.as_ref().is_some_and(|m| m.step == 1)
    });
    let viewport = harness.state().viewport_rect().expect("a viewport");
    harness.remove_cursor();
    harness.step();
    let plain = render(&mut harness);
    harness.state_mut().settings_mut().view.color_by = ColorBy::DistanceOverTarget;
    harness.state_mut().settings_mut().view.color_map = ColorMap::Turbo;
    harness.step();
    let colored = render(&mut harness);
    let (inside, _) = changed(&plain, &colored, viewport, viewport);
    assert!(inside > 5000, "pixels recoloured: {inside}");

    let centre = viewport.center();
    harness.hover_at(centre);
    harness.step();
    harness.step();
    let probe = harness
        .state()
        .document()
        .probe
        .clone()
        .expect("a vertex under the cursor");
    assert_eq!(probe.step, 1);

    // The CLI's figure for the same vertex, on the same two meshes.
    let doc = harness.state().document();
    let dir = std::env::temp_dir().join(format!("wnoffset-probe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (input, output, csv) = (dir.join("in.obj"), dir.join("out.obj"), dir.join("d.csv"));
    wnoffset::mesh::save_mesh(&input, &doc.mesh_at(0).unwrap()).unwrap();
    wnoffset::mesh::save_mesh(&output, &doc.mesh_at(1).unwrap()).unwrap();
    let target = doc.metrics.as_ref().unwrap().target;
    common::run_ok(
        common::wnoffset_cli()
            .arg("check")
            .arg(&input)
            .arg(&output)
            .args([
                "--quiet",
                "--target",
                &format!("{target}"),
                "--distance-csv",
            ])
            .arg(&csv),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let row = text
        .lines()
        .find(|l| l.split(',').next() == Some(&probe.vertex.to_string()))
        .expect("the probed vertex's row");
    let cli: f64 = row.split(',').nth(8).unwrap().parse().unwrap();
    assert!(
        (cli - probe.distance).abs() <= 1e-8 * target.abs().max(1.0),
        "vertex {}: {} in the window, {cli} from check",
        probe.vertex,
        probe.distance
    );
    assert!((probe.relative - probe.distance / target).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The slice is drawn on its plane in 3D in its colour map: the map's
/// colour of W = 0 (around the part) appears in the viewport's pixels, and
/// a Shift+drag moves the plane along its normal, and those pixels with it.
#[test]
fn the_slice_colours_the_plane_and_moves_when_dragged() {
    let options = StartOptions {
        open: Some(asset("trimesh__groups.obj")),
        slice: Some((2, 0.3)),
        fresh: true,
        ..StartOptions::default()
    };
    let mut harness = editor(options, 1280.0, 800.0, true);
    wait_for_input(&mut harness);
    harness.state_mut().settings_mut().slice.color_map = ColorMap::Viridis;
    harness.state_mut().set_slice(2, 0.3, false);
    let shown = |a: &EditorApp, at: f64| {
        !a.document().slice_pending
            && a.document()
                .slice
                .as_ref()
                .is_some_and(|s| (s.result.at - at).abs() < 1e-12)
    };
    wait_for(&mut harness, Duration::from_secs(60), "the slice", |a| {
        shown(a, 0.3)
    });
    harness.remove_cursor();
    harness.step();
    let viewport = harness.state().viewport_rect().expect("a viewport");
    // W = 0 in viridis, drawn at the slice's alpha over the dark background.
    let [r, g, b, _] = ColorMap::Viridis.rgba8(0.0);
    let like_empty = |p: [u8; 4]| {
        let near = |got: u8, want: u8| (got as i32 - (want as f32 * 0.85) as i32).abs() <= 20;
        near(p[0], r) && near(p[1], g) && near(p[2], b)
    };
    let before = render(&mut harness);
    let on_plane = count(&before, viewport, like_empty);
    assert!(
        on_plane > 10_000,
        "viewport pixels in the slice's colour: {on_plane}"
    );

    // Shift+drag upwards across the view moves the plane along +z.
    let at_before = harness.state().settings().slice.at;
    let start = viewport.center() + egui::vec2(0.0, 120.0);
    harness.event(egui::Event::ModifiersChanged(egui::Modifiers::SHIFT));
    harness.hover_at(start);
    harness.step();
    harness.drag_at(start);
    harness.step();
    for k in 1..=8 {
        harness.hover_at(start - egui::vec2(0.0, 20.0 * k as f32));
        harness.step();
    }
    harness.drop_at(start - egui::vec2(0.0, 160.0));
    harness.step();
    harness.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    harness.step();
    let at_after = harness.state().settings().slice.at;
    assert!(
        at_after > at_before + 0.05,
        "the plane moved from {at_before} to {at_after}"
    );
    wait_for(
        &mut harness,
        Duration::from_secs(60),
        "the moved slice",
        |a| shown(a, at_after),
    );
    harness.remove_cursor();
    harness.step();
    let after = render(&mut harness);
    let (moved, _) = changed(&before, &after, viewport, viewport);
    assert!(moved > 5_000, "pixels that changed with the plane: {moved}");
    assert!(
        count(&after, viewport, like_empty) > 10_000,
        "the moved plane still shows the slice's colours"
    );
}

/// Cancel (Escape) during an LM solve: the worker stops within 200 ms by
/// its own timestamps, and hands back a consistent state: the history is
/// the steps the report has, none running.
#[test]
fn cancel_during_a_solve_stops_within_200_ms() {
    let mut harness = scripted_without_renderer(asset("NH-Rep__00000006.obj"), 1280.0, 800.0);
    wait_for_input(&mut harness);
    harness.state_mut().settings_mut().params.prepare_unsuitable = false;
    harness.step();
    harness.get_by_label("Run").click();
    harness.step();
    // Into the second step's solve: its LM iterations are under way.
    wait_for(
        &mut harness,
        Duration::from_secs(120),
        "an LM iteration of step 2",
        |a| {
            let p = &a.document().progress;
            p.step == 2 && p.iteration >= 1
        },
    );
    harness.key_press(egui::Key::Escape);
    harness.step();
    let sent = harness
        .state()
        .document()
        .cancel_sent
        .expect("Cancel was sent");
    wait_for(&mut harness, Duration::from_secs(30), "the stop", |a| {
        !a.document().running && a.document().stopped_at.is_some_and(|t| t > sent)
    });
    let doc = harness.state().document();
    let latency = doc.stopped_at.unwrap().duration_since(sent);
    println!("cancel latency {latency:?}");
    assert!(
        latency <= Duration::from_millis(200),
        "stopped {latency:?} after Cancel"
    );
    let report = doc.report.as_ref().expect("a report");
    assert_eq!(
        doc.history.len(),
        report.steps.len() + 1,
        "history and report agree"
    );
    assert!(
        !doc.done && doc.errors.is_empty(),
        "errors: {:?}",
        doc.errors
    );
}

/// An assembly's parts (a `.partid` beside the file) get their own
/// controls: a fixed part keeps its input position while the other moves.
#[test]
fn a_fixed_part_of_an_assembly_stays_put() {
    use wnoffset::mesh::{TriMesh, box_mesh};
    let a = box_mesh(glam::DVec3::ZERO, glam::DVec3::new(1.0, 1.0, 1.0), 6);
    let b = box_mesh(
        glam::DVec3::new(1.5, 0.0, 0.0),
        glam::DVec3::new(2.5, 1.0, 1.0),
        6,
    );
    let offset = a.num_vertices() as u32;
    let mesh = TriMesh {
        positions: a.positions.iter().chain(&b.positions).copied().collect(),
        faces: a
            .faces
            .iter()
            .copied()
            .chain(b.faces.iter().map(|f| f.map(|v| v + offset)))
            .collect(),
        patches: None,
    };
    let dir = std::env::temp_dir().join(format!("wnoffset-parts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("pair.obj");
    wnoffset::mesh::save_mesh(&path, &mesh).unwrap();
    let ids: Vec<u32> = (0..mesh.num_faces())
        .map(|f| u32::from(f >= a.num_faces()))
        .collect();
    wnoffset::mesh::io::write_id_sidecar(&dir.join("pair.partid"), &ids).unwrap();
    let mut harness = scripted_without_renderer(path, 1280.0, 800.0);
    wait_for(&mut harness, Duration::from_secs(20), "the parts", |app| {
        app.document().parts.is_some()
    });
    harness.step();
    harness.get_by_label("parts (2)").click();
    harness.step();
    // The first "fixed" box is part 0's.
    harness
        .get_all_by_label("fixed")
        .next()
        .expect("part 0's box")
        .click();
    harness.step();
    harness.step();
    assert!(harness.state().document().part_controls[&0].fixed);
    harness.key_press(egui::Key::N);
    harness.step();
    wait_for(&mut harness, Duration::from_secs(120), "one step", |app| {
        app.document().steps_done() == 1 && !app.document().running
    });
    let doc = harness.state().document();
    assert!(doc.errors.is_empty(), "errors: {:?}", doc.errors);
    let moved = doc.mesh_at(1).unwrap();
    let still = (0..a.num_vertices()).all(|v| moved.positions[v] == mesh.positions[v]);
    let went = (a.num_vertices()..mesh.num_vertices())
        .any(|v| (moved.positions[v] - mesh.positions[v]).length() > 1e-4);
    assert!(still, "the fixed part moved");
    assert!(went, "the free part did not move");
    let _ = std::fs::remove_dir_all(&dir);
}
