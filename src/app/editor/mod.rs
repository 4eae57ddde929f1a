//! The application: wires the document, the worker, the panels and the viewport.

mod scene;
mod script;

use scene::SceneCache;
pub use script::save_png;
use script::{Script, take_screenshot};

use super::bundled::default_model_path;
use super::camera::OrbitCamera;
use super::colormap::{ColorBy, ColorMap};
use super::frame_history::FrameHistory;
use super::palette::{HIGHLIGHT, INPUT_RED, OFFSET_BLUE, patch_color};
use super::panels::{self, Action};
use super::shortcuts::{self, Shortcut};
use super::state::{
    BRUSH_RADIUS_RANGE, Document, ParamsUi, PatchRow, PatchTool, RepairOffer, Settings, SideTab,
    SliceView, VertexProbe,
};
use super::undo::{EditState, UndoHistory};
use super::viewport::{self, FrameScene, LineGeometry, MeshGeometry, ViewportCallback};
use super::worker::{Command, Message, SliceRequest, SliceResult, Worker};
use crate::layer::build_layer;
use crate::mesh::io::write_id_sidecar;
use crate::mesh::{TriMesh, save_mesh};
use crate::offset::{OffsetParams, QuadricPatches};
use eframe::egui;
use eframe::egui_wgpu;
use glam::DVec3;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The mesh formats the save dialogs offer (the library writes all four).
const MESH_FORMATS: &[&str] = &["obj", "ply", "stl", "off"];

/// Factor one `[` or `]` scales the brush by.
const BRUSH_STEP: f32 = 1.25;

/// What the editor does at start (command line or tests).
#[derive(Clone, Debug, Default)]
pub struct StartOptions {
    /// Mesh to open; `None` opens the last file or the bundled model.
    pub open: Option<PathBuf>,
    /// Run this many offset steps right away.
    pub run_steps: Option<usize>,
    /// Save a window screenshot here once the steps (and slice) are done, then close.
    pub screenshot: Option<PathBuf>,
    /// Save the report (see `Document::report_json`) here once the steps
    /// (and metrics) are done, then close.
    pub report: Option<PathBuf>,
    /// Slice plane `(axis 0..3, position 0..1)` to show.
    pub slice: Option<(usize, f64)>,
    /// Normal of a free slice plane (its position from `slice`, else 0.5).
    pub slice_normal: Option<[f64; 3]>,
    /// Auto-segment the mesh by feature edges before the screenshot.
    pub auto_segment: bool,
    /// Paint a brush stroke into a new patch before the screenshot, centred at
    /// this point of the viewport (fractions of its width and height).
    pub paint: Option<[f32; 2]>,
    /// Side-panel tab to show.
    pub tab: Option<SideTab>,
    /// Offset parameters to start with (instead of the saved ones).
    pub params: Option<super::state::ParamsUi>,
    /// Ignore saved settings (tests, screenshots: repeatable).
    pub fresh: bool,
    /// Colour the offset by this value (the metrics are computed for it).
    pub color_by: Option<ColorBy>,
    /// Probe the vertex at this point of the viewport (fractions of its
    /// width and height) as a hover would: for screenshots.
    pub probe: Option<[f32; 2]>,
    /// Cut the meshes at the slice plane.
    pub cut: bool,
    /// Open the Help window.
    pub show_help: bool,
}

/// The editor application state.
pub struct EditorApp {
    settings: Settings,
    doc: Document,
    worker: Worker,
    camera: OrbitCamera,
    has_viewport: bool,
    cache: SceneCache,
    frames: FrameHistory,
    follow_latest: bool,
    options: StartOptions,
    script: Script,
    /// Set when a scripted run failed (the binary exits non-zero).
    failed: Arc<AtomicBool>,
    /// Screenshots arrive on another thread; their paths wait here.
    screenshot_path: Arc<Mutex<Option<PathBuf>>>,
    screenshot_done: Arc<AtomicBool>,
    /// Results of file dialogs and saves (errors, infos) from helper threads.
    notes_tx: Sender<Result<String, String>>,
    notes_rx: Receiver<Result<String, String>>,
    sent_params: Option<OffsetParams>,
    /// The last [`Command::SetAutoPrepare`] sent.
    sent_auto_prepare: Option<bool>,
    fit_pending: bool,
    status: String,
    /// The slice's colour bar and the map it shows.
    colorbar: Option<(ColorMap, egui::TextureHandle)>,
    /// Bumped when a slice arrives (keys the 3D plane's geometry).
    slice_version: u64,
    metrics_version: u64,
    viewport_rect: Option<egui::Rect>,
    /// Patch id the brush stroke in progress paints into.
    stroke: Option<u32>,
    /// The patch table and the versions it was built from.
    patch_rows: Option<((u64, u64, usize), Vec<PatchRow>)>,
    /// Bumped when the worker's patch fits arrive (part of the table's cache key).
    fits_version: u64,
    /// Undo and redo of patch edits and parameter changes.
    undo: UndoHistory,
    /// What the undo history last saw: patches version, parameters, quadric marks.
    undo_seen: Option<(u64, ParamsUi, BTreeSet<u32>)>,
    /// The Help window is open.
    help_open: bool,
    /// The offset's colour values, keyed by the metrics version and the value.
    values_cache: Option<((u64, ColorBy), Option<scene::ColoredValues>)>,
}

impl EditorApp {
    /// Creates the app from eframe's creation context.
    pub fn new(cc: &eframe::CreationContext<'_>, options: StartOptions) -> Self {
        Self::with_context(
            &cc.egui_ctx,
            cc.wgpu_render_state.as_ref(),
            cc.storage,
            options,
        )
    }

    /// Creates the app on `ctx`, drawing 3D with `render_state` when given
    /// (tests pass kittest's), restoring settings from `storage`.
    pub fn with_context(
        ctx: &egui::Context,
        render_state: Option<&egui_wgpu::RenderState>,
        storage: Option<&dyn eframe::Storage>,
        options: StartOptions,
    ) -> Self {
        let mut settings: Settings = if options.fresh {
            Settings::default()
        } else {
            storage
                .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
                .unwrap_or_default()
        };
        if let Some(p) = &options.params {
            settings.params = p.clone();
        }
        if let Some((axis, at)) = options.slice {
            settings.slice.axis = axis.min(2);
            settings.slice.at = at.clamp(0.0, 1.0);
        }
        if let Some(n) = options.slice_normal {
            settings.slice.free = true;
            settings.slice.normal = n;
        }
        if let Some(by) = options.color_by {
            settings.view.color_by = by;
        }
        if options.cut {
            settings.slice.cut = true;
        }
        if let Some(tab) = options.tab {
            settings.tab = tab;
            if tab == SideTab::Patches {
                settings.view.patch_colors = true;
                // A scripted patch view needs no slice plane across the model.
                if options.fresh {
                    settings.view.show_plane = false;
                }
            }
        }
        if let Some(rs) = render_state {
            viewport::install(rs);
        }
        let worker = Worker::spawn(ctx.clone());
        let path = options
            .open
            .clone()
            .or_else(|| settings.recent.first().filter(|p| p.exists()).cloned())
            .unwrap_or_else(default_model_path);
        let params = settings.params.to_params();
        worker.send(Command::SetParams(params.clone()));
        let auto_prepare = settings.params.prepare_unsuitable;
        worker.send(Command::SetAutoPrepare(auto_prepare));
        worker.send(Command::Load(path));
        let (notes_tx, notes_rx) = channel();
        let help_open = options.show_help;
        Self {
            settings,
            doc: Document::default(),
            worker,
            camera: OrbitCamera::default(),
            has_viewport: render_state.is_some(),
            cache: SceneCache::default(),
            frames: FrameHistory::default(),
            follow_latest: true,
            options,
            script: Script::default(),
            failed: Arc::new(AtomicBool::new(false)),
            screenshot_path: Arc::new(Mutex::new(None)),
            screenshot_done: Arc::new(AtomicBool::new(false)),
            notes_tx,
            notes_rx,
            sent_params: Some(params),
            sent_auto_prepare: Some(auto_prepare),
            fit_pending: true,
            status: String::new(),
            colorbar: None,
            slice_version: 0,
            metrics_version: 0,
            viewport_rect: None,
            stroke: None,
            patch_rows: None,
            fits_version: 0,
            undo: UndoHistory::default(),
            undo_seen: None,
            help_open,
            values_cache: None,
        }
    }

    /// The open document.
    pub fn document(&self) -> &Document {
        &self.doc
    }

    /// The settings (persisted ones included).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Mutable settings (tests change the slice like a user would).
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// Sends a command to the worker, as a button would.
    pub fn send(&mut self, command: Command) {
        self.apply_action(&egui::Context::default(), Action::Worker(command));
    }

    /// Shows the slice on plane `axis` (0..3) at `at` (0..1) of `W` of the
    /// current mesh or the input, as the slice panel's controls would.
    pub fn set_slice(&mut self, axis: usize, at: f64, of_current: bool) {
        let s = &mut self.settings.slice;
        s.axis = axis.min(2);
        s.at = at.clamp(0.0, 1.0);
        s.of_current = of_current;
        self.request_slice();
    }

    /// Shows the slice on the free plane with normal `normal` at `at` (0..1
    /// along it) of `W` of the current mesh or the input.
    pub fn set_free_slice(&mut self, normal: [f64; 3], at: f64, of_current: bool) {
        let s = &mut self.settings.slice;
        s.free = true;
        s.normal = normal;
        s.at = at.clamp(0.0, 1.0);
        s.of_current = of_current;
        self.request_slice();
    }

    /// The viewing ray through `pos` (points) of the last viewport, as
    /// `(origin, direction)`; `None` before a viewport was drawn.
    pub fn ray_at(&self, pos: egui::Pos2) -> Option<(DVec3, DVec3)> {
        let rect = self.viewport_rect?;
        let x = (pos.x - rect.center().x) / (0.5 * rect.width()).max(1.0);
        let y = -(pos.y - rect.center().y) / (0.5 * rect.height()).max(1.0);
        Some(self.camera.ray(x, y, rect.width() / rect.height().max(1.0)))
    }

    /// The input face under `pos` (points) of the viewport, through the library's ray cast.
    pub fn face_at(&self, pos: egui::Pos2) -> Option<usize> {
        let (o, d) = self.ray_at(pos)?;
        self.doc.caster.as_ref()?.cast(o, d).map(|h| h.face)
    }

    /// Where the 3D viewport was drawn in the last frame (points).
    pub fn viewport_rect(&self) -> Option<egui::Rect> {
        self.viewport_rect
    }

    /// Recent frame times.
    pub fn frame_history(&self) -> &FrameHistory {
        &self.frames
    }

    /// Flag set when a scripted run failed.
    pub fn failure_flag(&self) -> Arc<AtomicBool> {
        self.failed.clone()
    }

    /// Whether the worker is busy (steps, slice or metrics in flight).
    pub fn busy(&self) -> bool {
        self.doc.running || self.doc.slice_pending || self.doc.metrics_pending
    }

    fn poll_worker(&mut self, ctx: &egui::Context) {
        for m in self.worker.poll() {
            match m {
                Message::Loaded {
                    path,
                    mesh,
                    feature_edges,
                    warnings,
                    caster,
                    face_areas,
                    unsuitable,
                    prepared,
                } => {
                    self.settings.push_recent(path.clone());
                    let version = self.doc.input_version + 1;
                    self.doc = Document {
                        path: Some(path),
                        history: vec![Arc::new(mesh.positions.clone())],
                        patches: mesh.patches.clone(),
                        input: Some(mesh),
                        feature_edges,
                        warnings,
                        input_version: version,
                        // Versions only grow, so caches keyed on them never alias.
                        patches_version: version << 32,
                        patches_sent: version << 32,
                        features_version: version << 32,
                        caster: Some(caster),
                        face_areas,
                        unsuitable,
                        prepared,
                        errors: std::mem::take(&mut self.doc.errors),
                        ..Document::default()
                    };
                    self.stroke = None;
                    self.doc.slice = None;
                    self.fit_pending = true;
                    // Patch ids of another mesh mean nothing on this one.
                    self.undo.clear();
                    self.undo_seen = None;
                    self.request_slice();
                }
                Message::Reset => {
                    self.doc.history.truncate(1);
                    self.doc.shown_step = 0;
                    self.doc.report = None;
                    self.doc.done = false;
                    self.doc.metrics = None;
                    self.doc.progress = Default::default();
                }
                Message::Rewound { step, report } => {
                    self.doc.history.truncate(step + 1);
                    self.doc.shown_step = step;
                    self.doc.report = Some(*report);
                    self.doc.done = false;
                    self.follow_latest = true;
                    if self.settings.slice.of_current {
                        self.request_slice();
                    }
                    self.status =
                        format!("continuing from step {step}: Run or Step goes on from here");
                }
                Message::Progress(e) => {
                    self.doc.running = true;
                    self.doc.progress.apply(&e);
                }
                Message::StepDone {
                    step,
                    planned,
                    positions,
                    report,
                } => {
                    self.doc.history.truncate(step);
                    self.doc.history.push(positions);
                    self.doc.progress.planned = planned;
                    self.doc.report = Some(*report);
                    if self.follow_latest {
                        self.doc.shown_step = step;
                    }
                    if self.settings.slice.of_current {
                        self.request_slice();
                    }
                    if self.settings.tab == SideTab::Metrics {
                        self.request_metrics();
                    }
                }
                Message::Stopped { done, at } => {
                    self.doc.stopped_at = Some(at);
                    self.doc.running = false;
                    self.doc.done = done;
                }
                Message::FeatureEdges { version, edges } => {
                    // Older answers are superseded by a later SetPatches.
                    if version == self.doc.patches_sent {
                        self.doc.feature_edges = edges;
                        self.doc.features_version += 1;
                    }
                }
                Message::PatchFits { ids, fits } => {
                    // Edits in quick succession (undo, redo) overtake their fits.
                    if self.doc.patches.as_ref() == Some(ids.as_ref()) {
                        self.doc.patch_fits = fits;
                        self.fits_version += 1;
                    }
                }
                Message::Segmented { ids, edges } => {
                    self.doc.segment_pending = false;
                    self.doc.patches = Some(ids.as_ref().clone());
                    self.doc.patches_version += 1;
                    self.doc.patches_sent = self.doc.patches_version;
                    self.doc.feature_edges = edges;
                    self.doc.features_version += 1;
                    // Old ids mean nothing in the new segmentation.
                    self.doc.selected_patch = None;
                    self.doc.quadric_patches.clear();
                    self.stroke = None;
                }
                Message::Slice(r) => self.show_slice(ctx, *r),
                Message::Metrics(m) => {
                    self.doc.metrics_pending = false;
                    self.metrics_version += 1;
                    // Steps that finished while these were measured leave
                    // them behind the step shown: measure that one too.
                    let behind = m.step != self.doc.metrics_step();
                    self.doc.metrics = Some(*m);
                    if behind && self.settings.tab == SideTab::Metrics {
                        self.request_metrics();
                    }
                }
                Message::Note(note) => {
                    eprintln!("wnoffset-editor: {note}");
                    self.doc.warnings.insert(0, note);
                }
                Message::Parts(parts) => {
                    self.doc.parts = parts;
                    self.doc.part_controls.clear();
                }
                Message::Repairable {
                    path,
                    problem,
                    repair,
                    action,
                } => {
                    eprintln!("wnoffset-editor: {}: {problem}", path.display());
                    self.doc.repair = Some(RepairOffer {
                        path,
                        problem,
                        repair,
                        action,
                    });
                }
                Message::Error(e) => {
                    // A failed slice or metric would otherwise stay "pending" forever.
                    self.doc.slice_pending = false;
                    self.doc.metrics_pending = false;
                    self.doc.segment_pending = false;
                    eprintln!("wnoffset-editor: {e}");
                    self.doc.errors.push(e);
                }
            }
        }
        if !self.worker.alive() && !self.doc.errors.iter().any(|e| e.starts_with("The worker")) {
            self.doc
                .errors
                .push("The worker thread stopped; restart the editor.".into());
        }
        for note in self.notes_rx.try_iter() {
            match note {
                Ok(info) => self.status = info,
                Err(e) => self.doc.errors.push(e),
            }
        }
    }

    fn show_slice(&mut self, ctx: &egui::Context, r: SliceResult) {
        self.doc.slice_pending = false;
        let g = &r.grid;
        let map = self.settings.slice.color_map;
        // Image rows run top-down, grid rows bottom-up.
        let rgba: Vec<u8> = (0..g.height)
            .rev()
            .flat_map(|row| (0..g.width).map(move |col| (col, row)))
            .flat_map(|(col, row)| map.rgba8(g.value(col, row)))
            .collect();
        let image = egui::ColorImage::from_rgba_unmultiplied([g.width, g.height], &rgba);
        let texture = ctx.load_texture("wnoffset-slice", image, egui::TextureOptions::NEAREST);
        let stale = r.plane != self.settings.slice.plane()
            || r.at != self.settings.slice.at
            || r.source != self.settings.slice.source();
        self.doc.slice = Some(SliceView { result: r, texture });
        self.slice_version += 1;
        if stale {
            self.request_slice();
        }
    }

    fn request_slice(&mut self) {
        if self.doc.input.is_none() {
            return;
        }
        if self.doc.slice_pending {
            // One slice at a time; `show_slice` asks again if the settings moved on.
            return;
        }
        let s = &self.settings.slice;
        let positions = self.doc.history.get(self.doc.shown_step).cloned();
        self.doc.slice_pending = true;
        self.worker
            .send(Command::ComputeSlice(Box::new(SliceRequest {
                plane: s.plane(),
                at: s.at,
                resolution: s.resolution,
                source: s.source(),
                positions,
                params: self.engine_params(),
                levels: s.levels.clone(),
            })));
    }

    /// The engine's parameters: the panel's settings plus the patches marked
    /// for quadric regularization.
    fn engine_params(&self) -> OffsetParams {
        let mut p = self.settings.params.to_params();
        // Marked patches win over "every quadric patch" (the CLI takes one or the other).
        if !self.doc.quadric_patches.is_empty() {
            p.solve.quadric =
                QuadricPatches::Ids(self.doc.quadric_patches.iter().copied().collect());
        }
        p
    }

    fn request_metrics(&mut self) {
        if self.doc.metrics_pending || !self.doc.has_offset() {
            return;
        }
        let step = self.doc.metrics_step();
        if let Some(p) = self.doc.history.get(step).cloned() {
            self.doc.metrics_pending = true;
            self.worker
                .send(Command::ComputeMetrics { step, positions: p });
        }
    }

    fn apply_action(&mut self, ctx: &egui::Context, action: Action) {
        match action {
            Action::Worker(c) => {
                if matches!(c, Command::Run | Command::Step) {
                    self.doc.running = true;
                }
                if matches!(c, Command::Cancel) {
                    self.doc.cancel_sent = Some(Instant::now());
                }
                self.worker.send(c)
            }
            Action::Open(p) => self.worker.send(Command::Load(p)),
            Action::OpenDialog => {
                let tx = self.worker.sender();
                let notes = self.notes_tx.clone();
                // The dialog runs on its own thread so the window keeps drawing.
                let spawned = std::thread::Builder::new()
                    .name("open-dialog".into())
                    .spawn(move || {
                        if let Some(p) = rfd::FileDialog::new()
                            .add_filter(
                                "meshes",
                                &["obj", "ply", "stl", "off", "OBJ", "PLY", "STL", "OFF"],
                            )
                            .pick_file()
                        {
                            let _ = tx.send(Command::Load(p));
                        }
                    });
                if let Err(e) = spawned {
                    let _ = notes.send(Err(format!("Could not open the file dialog: {e}")));
                }
            }
            Action::SaveMesh => self.save_mesh_dialog("offset.obj", self.doc.shown_step),
            Action::SaveInput => self.save_mesh_dialog("input.obj", 0),
            Action::SavePatches => {
                let Some(ids) = self.doc.patches.clone() else {
                    return;
                };
                self.save_dialog("patches.faceid", &["faceid"], move |path| {
                    write_id_sidecar(&path, &ids)
                        .map(|_| format!("saved {} ({} faces)", path.display(), ids.len()))
                        .map_err(|e| format!("Could not save {}: {e}", path.display()))
                });
            }
            Action::SaveLayer => {
                let (Some(input), true) = (&self.doc.input, self.doc.has_offset()) else {
                    return;
                };
                let last = self.doc.shown_step.max(1).min(self.doc.steps_done());
                let surfaces: Vec<Vec<DVec3>> = self.doc.history[..=last]
                    .iter()
                    .map(|p| p.as_ref().clone())
                    .collect();
                let polygons: Vec<Vec<u32>> = input.faces.iter().map(|f| f.to_vec()).collect();
                let outward = self.settings.params.outward;
                self.save_dialog("layer.vtk", &["vtk"], move |path| {
                    let layer = build_layer(&surfaces, &polygons, outward)
                        .map_err(|e| format!("Could not build the layer: {e}"))?;
                    let q = layer.quality();
                    layer
                        .write_vtk(&path)
                        .map(|_| {
                            format!(
                                "saved {} ({} cells; corner scaled Jacobian min {:.3}, mean {:.3}, {} inverted)",
                                path.display(),
                                layer.cells.len(),
                                q.min,
                                q.mean,
                                q.inverted
                            )
                        })
                        .map_err(|e| format!("Could not save {}: {e}", path.display()))
                });
            }
            Action::SaveReport => {
                let json = match self.doc.report_json() {
                    None => return,
                    Some(Ok(j)) => j,
                    Some(Err(e)) => {
                        self.doc
                            .errors
                            .push(format!("Could not serialize the report: {e}"));
                        return;
                    }
                };
                self.save_dialog("report.json", &["json"], move |path| {
                    crate::mesh::io::write_atomic(&path, |w| {
                        std::io::Write::write_all(w, json.as_bytes())
                    })
                    .map(|_| format!("saved {}", path.display()))
                    .map_err(|e| format!("Could not save {}: {e}", path.display()))
                });
            }
            Action::SaveScreenshot => {
                let slot = self.screenshot_path.clone();
                let notes = self.notes_tx.clone();
                let ctx = ctx.clone();
                let spawned = std::thread::Builder::new()
                    .name("save-dialog".into())
                    .spawn(move || {
                        if let Some(p) = rfd::FileDialog::new()
                            .set_file_name("screenshot.png")
                            .add_filter("PNG", &["png"])
                            .save_file()
                        {
                            take_screenshot(&ctx, p, slot, notes, None);
                        }
                    });
                if let Err(e) = spawned {
                    self.doc
                        .errors
                        .push(format!("Could not open the file dialog: {e}"));
                }
            }
            Action::FitView => self.fit_pending = true,
            Action::RefreshSlice => self.request_slice(),
            Action::ComputeMetrics => self.request_metrics(),
            Action::SelectAt { origin, direction } => {
                let hit = self
                    .doc
                    .caster
                    .as_ref()
                    .and_then(|c| c.cast(origin, direction));
                self.doc.selected_patch = hit.and_then(|h| {
                    self.doc
                        .patches
                        .as_ref()
                        .and_then(|p| p.get(h.face).copied())
                });
            }
            Action::PaintAt {
                origin,
                direction,
                radius_per_depth,
            } => self.paint(origin, direction, radius_per_depth),
            Action::EndStroke => {
                self.stroke = None;
                if self.doc.patches_version != self.doc.patches_sent
                    && let Some(p) = &self.doc.patches
                {
                    self.doc.patches_sent = self.doc.patches_version;
                    self.worker.send(Command::SetPatches {
                        ids: Some(Arc::new(p.clone())),
                        version: self.doc.patches_version,
                    });
                }
            }
            Action::AutoSegment => {
                if self.doc.input.is_some() {
                    self.doc.segment_pending = true;
                    self.worker.send(Command::AutoSegment {
                        angle_deg: self.settings.patch.segment_angle,
                    });
                }
            }
            Action::PlaneFromView => {
                let s = &mut self.settings.slice;
                s.free = true;
                s.normal = self.camera.back().as_dvec3().to_array();
                self.request_slice();
            }
            Action::Quit => ctx.send_viewport_cmd(egui::ViewportCommand::Close),
            Action::Undo => {
                if let Some(back) = self.undo.undo(self.edit_state()) {
                    self.restore(back);
                }
            }
            Action::Redo => {
                if let Some(forward) = self.undo.redo(self.edit_state()) {
                    self.restore(forward);
                }
            }
            Action::ShowHelp => self.help_open = true,
            Action::SetTool(tool) => self.settings.patch.tool = tool,
            Action::ScaleBrush(factor) => {
                let r = &mut self.settings.patch.brush_radius;
                *r = (*r * factor).clamp(BRUSH_RADIUS_RANGE.0, BRUSH_RADIUS_RANGE.1);
            }
        }
    }

    /// What undo restores, as it is now.
    fn edit_state(&self) -> EditState {
        EditState {
            patches: self.doc.patches.clone().map(Arc::new),
            quadric_patches: self.doc.quadric_patches.clone(),
            params: self.settings.params.clone(),
        }
    }

    /// Puts back an undone or redone state, and hands its patches to the worker.
    fn restore(&mut self, state: EditState) {
        self.settings.params = state.params;
        self.doc.quadric_patches = state.quadric_patches;
        let patches = state.patches.map(|p| p.as_ref().clone());
        if patches != self.doc.patches {
            self.doc.patches = patches;
            self.doc.patches_version += 1;
            self.doc.patches_sent = self.doc.patches_version;
            self.stroke = None;
            // The fits of the patches left behind describe other patches.
            self.doc.patch_fits = Arc::default();
            self.fits_version += 1;
            self.worker.send(Command::SetPatches {
                ids: self.doc.patches.clone().map(Arc::new),
                version: self.doc.patches_version,
            });
        }
        self.undo_seen = Some(self.undo_key());
    }

    fn undo_key(&self) -> (u64, ParamsUi, BTreeSet<u32>) {
        (
            self.doc.patches_version,
            self.settings.params.clone(),
            self.doc.quadric_patches.clone(),
        )
    }

    /// Between edits (no stroke, drag or segmentation in progress), tells
    /// the undo history what the state is when it changed.
    fn observe_edits(&mut self, ctx: &egui::Context) {
        let editing = self.stroke.is_some()
            || self.doc.segment_pending
            || ctx.input(|i| i.pointer.any_down());
        if editing || self.doc.input.is_none() {
            return;
        }
        let key = self.undo_key();
        if self.undo_seen.as_ref() != Some(&key) {
            self.undo_seen = Some(key);
            self.undo.observe(&self.edit_state());
        }
    }

    /// Actions for the shortcuts pressed this frame.
    fn shortcut_actions(&self, ctx: &egui::Context, actions: &mut Vec<Action>) {
        for shortcut in shortcuts::pressed(ctx) {
            actions.push(match shortcut {
                Shortcut::Open => Action::OpenDialog,
                Shortcut::Save => Action::SaveMesh,
                Shortcut::Undo => Action::Undo,
                Shortcut::Redo => Action::Redo,
                Shortcut::RunPause if self.doc.running => Action::Worker(Command::Pause),
                Shortcut::RunPause => Action::Worker(Command::Run),
                Shortcut::Step => Action::Worker(Command::Step),
                Shortcut::Cancel => Action::Worker(Command::Cancel),
                Shortcut::FitView => Action::FitView,
                Shortcut::Brush => Action::SetTool(PatchTool::Brush),
                Shortcut::Select => Action::SetTool(PatchTool::Select),
                Shortcut::BrushSmaller => Action::ScaleBrush(1.0 / BRUSH_STEP),
                Shortcut::BrushLarger => Action::ScaleBrush(BRUSH_STEP),
                Shortcut::Help => Action::ShowHelp,
            });
        }
    }

    /// One brush dab: the faces within the brush of the ray's hit go to the
    /// stroke's patch (the selected one, or a new one for a fresh stroke).
    fn paint(&mut self, origin: DVec3, direction: DVec3, radius_per_depth: f64) {
        let Some(caster) = self.doc.caster.clone() else {
            return;
        };
        let Some(hit) = caster.cast(origin, direction) else {
            return;
        };
        let faces = self.doc.input.as_ref().map_or(0, |m| m.num_faces());
        let patches = self.doc.patches.get_or_insert_with(|| vec![0; faces]);
        let target = *self.stroke.get_or_insert_with(|| {
            self.doc
                .selected_patch
                .unwrap_or_else(|| patches.iter().max().map_or(0, |m| m + 1))
        });
        self.doc.selected_patch = Some(target);
        let mut changed = false;
        for f in caster.faces_within(hit.point, radius_per_depth * hit.t) {
            changed |= self.doc.paint_face(f, target);
        }
        if changed {
            self.doc.patches_version += 1;
        }
    }

    /// The save dialog for history step `step`'s mesh (0: the input as
    /// held, prepared and painted), in a format of its extension.
    fn save_mesh_dialog(&mut self, name: &str, step: usize) {
        let Some(mesh) = self.doc.mesh_at(step) else {
            return;
        };
        self.save_dialog(name, MESH_FORMATS, move |path| {
            save_mesh(&path, &mesh)
                .map(|_| format!("saved {}", path.display()))
                .map_err(|e| format!("Could not save {}: {e}", path.display()))
        });
    }

    fn save_dialog(
        &mut self,
        name: &str,
        extensions: &'static [&'static str],
        save: impl FnOnce(PathBuf) -> Result<String, String> + Send + 'static,
    ) {
        let notes = self.notes_tx.clone();
        let name = name.to_string();
        let spawned = std::thread::Builder::new()
            .name("save-dialog".into())
            .spawn(move || {
                if let Some(p) = rfd::FileDialog::new()
                    .set_file_name(name)
                    .add_filter("file", extensions)
                    .save_file()
                {
                    let _ = notes.send(save(p));
                }
            });
        if let Err(e) = spawned {
            self.doc
                .errors
                .push(format!("Could not open the file dialog: {e}"));
        }
    }

    /// Brush radius in model units per unit of depth, in a viewport `rect`.
    fn brush_radius_per_depth(&self, rect: egui::Rect) -> f64 {
        self.settings.patch.brush_radius as f64 * self.camera.world_per_point(1.0, rect.height())
    }

    fn viewport_ui(&mut self, ui: &mut egui::Ui, actions: &mut Vec<Action>) {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        self.viewport_rect = Some(rect);
        if self.fit_pending
            && let Some((lo, hi)) = self.doc.input.as_ref().and_then(|m| m.bounding_box())
        {
            self.camera.fit(lo.as_vec3(), hi.as_vec3());
            self.fit_pending = false;
        }
        let brush = self.settings.patch.tool == PatchTool::Brush;
        let delta = response.drag_delta();
        // The brush takes the primary button; the camera moves with the others.
        let orbit_button = if brush {
            egui::PointerButton::Secondary
        } else {
            egui::PointerButton::Primary
        };
        let shift = ui.input(|i| i.modifiers.shift);
        if shift && !brush && response.dragged_by(egui::PointerButton::Primary) {
            self.drag_plane(delta, rect);
        } else if response.dragged_by(orbit_button) {
            self.camera.orbit(delta.x, delta.y);
        } else if (!brush && response.dragged_by(egui::PointerButton::Secondary))
            || response.dragged_by(egui::PointerButton::Middle)
        {
            self.camera.pan(delta.x, delta.y, rect.height());
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll);
            }
        }
        if response.double_clicked() {
            self.fit_pending = true;
        }
        let pointer = response.interact_pointer_pos().or(response.hover_pos());
        let ray = pointer.and_then(|p| self.ray_at(p));
        if brush {
            let painting = response.dragged_by(egui::PointerButton::Primary)
                || response.clicked_by(egui::PointerButton::Primary);
            if painting && let Some((origin, direction)) = ray {
                actions.push(Action::PaintAt {
                    origin,
                    direction,
                    radius_per_depth: self.brush_radius_per_depth(rect),
                });
            }
            if response.drag_stopped_by(egui::PointerButton::Primary)
                || response.clicked_by(egui::PointerButton::Primary)
            {
                actions.push(Action::EndStroke);
            }
            if let Some(p) = response.hover_pos().or(response.interact_pointer_pos()) {
                ui.painter().circle_stroke(
                    p,
                    self.settings.patch.brush_radius,
                    egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 220, 60)),
                );
            }
        } else if response.clicked_by(egui::PointerButton::Primary)
            && let Some((origin, direction)) = ray
        {
            actions.push(Action::SelectAt { origin, direction });
        }
        // A scripted probe stands for the cursor (screenshots have none).
        let scripted = self
            .options
            .probe
            .map(|[fx, fy]| rect.min + egui::vec2(fx * rect.width(), fy * rect.height()));
        let probe_at = scripted.or(response.hover_pos());
        self.doc.probe = match probe_at {
            Some(p) if !brush => self.ray_at(p).and_then(|(o, d)| self.probe(o, d)),
            _ => None,
        };

        if !self.has_viewport {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "3D viewport needs the wgpu renderer",
                egui::FontId::proportional(16.0),
                ui.visuals().text_color(),
            );
            return;
        }
        let ppp = ui.ctx().pixels_per_point();
        let size_px = [
            (rect.width() * ppp).round().max(1.0) as u32,
            (rect.height() * ppp).round().max(1.0) as u32,
        ];
        if let Some(scene) = self.scene(size_px, ui) {
            ui.painter().add(egui_wgpu::Callback::new_paint_callback(
                rect,
                ViewportCallback { scene, size_px },
            ));
        }
        ui.painter().text(
            rect.left_bottom() + egui::vec2(8.0, -8.0),
            egui::Align2::LEFT_BOTTOM,
            if brush {
                "brush: left drag paints · right drag: orbit · middle drag: pan · wheel: zoom"
            } else {
                "left drag: orbit · click: select patch · right/middle drag: pan · wheel: zoom · double-click: fit"
            },
            egui::FontId::proportional(11.0),
            ui.visuals().weak_text_color(),
        );
        // Over the scene, which the paint callback above draws.
        if let (Some(probe), Some(at)) = (&self.doc.probe, probe_at) {
            probe_label_ui(ui, probe, at);
        }
        if let Some(values) = self.vertex_values() {
            colorbar_ui(
                ui,
                rect,
                &values,
                self.settings.view.color_map,
                self.settings.view.color_by,
            );
        }
    }

    /// Moves the slice plane along its normal by the share of a drag of
    /// `delta` points that follows the normal's direction on screen.
    fn drag_plane(&mut self, delta: egui::Vec2, rect: egui::Rect) {
        let Some((lo, hi)) = self.doc.input.as_ref().and_then(|m| m.bounding_box()) else {
            return;
        };
        let s = &self.settings.slice;
        let n = if s.free {
            DVec3::from_array(s.normal).normalize_or_zero()
        } else {
            DVec3::AXES[s.axis.min(2)]
        };
        // The plane's position runs over the box's extent along the normal.
        let extent: f64 = (hi - lo).abs().dot(n.abs());
        let centre = 0.5 * (lo + hi);
        let size = [rect.width(), rect.height()];
        let (Some(a), Some(b)) = (
            self.camera.project(centre.as_vec3(), size),
            self.camera.project((centre + extent * n).as_vec3(), size),
        ) else {
            return;
        };
        let along = egui::vec2(b[0] - a[0], b[1] - a[1]);
        let length2 = along.length_sq();
        if length2 < 1.0 {
            // The normal points at the eye: a drag cannot follow it.
            return;
        }
        let step = (delta.dot(along) / length2) as f64;
        self.settings.slice.at = (self.settings.slice.at + step).clamp(0.0, 1.0);
        self.request_slice();
    }

    /// The measured offset vertex nearest to where the viewing ray
    /// `origin + t * direction` meets the shown step; `None` unless that step
    /// is measured.
    fn probe(&self, origin: DVec3, direction: DVec3) -> Option<VertexProbe> {
        let step = self.doc.shown_step;
        let m = self
            .doc
            .metrics
            .as_ref()
            .filter(|m| m.step == step && step > 0)?;
        let hit = m.caster.cast(origin, direction)?;
        let positions = self.doc.history.get(step)?;
        let face = self.doc.input.as_ref()?.faces.get(hit.face)?;
        let vertex = face.iter().map(|&v| v as usize).min_by(|&a, &b| {
            let d = |v: usize| {
                positions
                    .get(v)
                    .map_or(f64::INFINITY, |p| (*p - hit.point).length())
            };
            d(a).total_cmp(&d(b))
        })?;
        let distance = m.check_distance(vertex);
        Some(VertexProbe {
            step,
            vertex,
            position: *positions.get(vertex)?,
            distance,
            relative: distance / m.target,
            input_field: m.input_field.get(vertex).copied().unwrap_or(f64::NAN),
        })
    }

    /// Draws the whole window and handles its input (App::ui and tests call it).
    pub fn frame(&mut self, ui: &mut egui::Ui) {
        let start = Instant::now();
        let ctx = ui.ctx().clone();
        self.poll_worker(&ctx);
        let mut actions = Vec::new();
        // Files dropped on the window open like File > Open.
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            actions.push(Action::Open(p));
        }
        let undo = (self.undo.can_undo(), self.undo.can_redo());
        egui::Panel::top("menu").show(ui, |ui| {
            panels::menu_bar_ui(ui, &mut self.settings, &self.doc, undo, &mut actions);
        });
        ctx.set_theme(if self.settings.view.light_theme {
            egui::Theme::Light
        } else {
            egui::Theme::Dark
        });
        egui::Panel::bottom("status").show(ui, |ui| {
            let times = self
                .frames
                .median_ms(self.doc.running)
                .filter(|_| self.settings.view.frame_times);
            let status = match times {
                Some((ui_ms, interval)) => format!(
                    "{} · frame {ui_ms:.1} ms UI, {interval:.1} ms interval",
                    self.status
                ),
                None => self.status.clone(),
            };
            panels::status_ui(ui, &mut self.doc, &status);
        });
        // The panels are capped to shares of the window, so content that
        // fills its width (the slice image, tables) cannot widen them frame
        // after frame and squeeze the viewport, which keeps half the window.
        let window = ui.available_width();
        egui::Panel::left("controls")
            .default_size(300.0)
            .size_range(240.0..=(0.22 * window).max(240.0))
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    ui.heading("Offset");
                    panels::repair_ui(ui, &mut self.doc, &mut actions);
                    panels::suitability_ui(ui, &self.doc, &mut actions);
                    let outward = self.settings.params.outward;
                    panels::parts_ui(ui, &mut self.doc, outward, &mut actions);
                    let major = self.doc.input.as_ref().map(|m| m.major_axis());
                    panels::parameters_ui(ui, &mut self.settings.params, major);
                    // Compared every frame: the quadric marks live in the patch tab.
                    let p = self.engine_params();
                    if self.sent_params.as_ref() != Some(&p) {
                        self.sent_params = Some(p.clone());
                        actions.push(Action::Worker(Command::SetParams(p)));
                    }
                    let prepare = self.settings.params.prepare_unsuitable;
                    if self.sent_auto_prepare != Some(prepare) {
                        self.sent_auto_prepare = Some(prepare);
                        actions.push(Action::Worker(Command::SetAutoPrepare(prepare)));
                    }
                    ui.separator();
                    panels::run_controls_ui(ui, &self.doc, &mut actions);
                    panels::progress_ui(ui, &self.doc);
                    if panels::history_ui(ui, &mut self.doc, &mut self.follow_latest, &mut actions)
                        && self.settings.slice.of_current
                    {
                        self.request_slice();
                    }
                    ui.separator();
                    ui.collapsing("View", |ui| {
                        panels::view_options_ui(ui, &mut self.settings.view);
                        if ui.button("Fit view").clicked() {
                            actions.push(Action::FitView);
                        }
                    });
                });
            });
        egui::Panel::right("side")
            .default_size(340.0)
            .size_range(260.0..=(0.26 * window).max(260.0))
            .show(ui, |ui| {
                panels::side_tabs_ui(ui, &mut self.settings.tab);
                // Scrolled both ways, so a long row scrolls instead of
                // laying the panel out wider than the window gives it.
                egui::ScrollArea::both()
                    .auto_shrink([false, false])
                    .show(ui, |ui| match self.settings.tab {
                        SideTab::Slice => {
                            if panels::slice_controls_ui(ui, &mut self.settings.slice, &mut actions)
                            {
                                actions.push(Action::RefreshSlice);
                            }
                            let bar = self.colorbar(&ctx);
                            panels::slice_view_ui(ui, &self.doc, &bar);
                        }
                        SideTab::Metrics => panels::metrics_ui(ui, &self.doc, &mut actions),
                        SideTab::Patches => {
                            let key = (
                                self.doc.patches_version,
                                self.metrics_version + (self.fits_version << 32),
                                self.doc.shown_step,
                            );
                            if self.patch_rows.as_ref().is_none_or(|(k, _)| *k != key) {
                                self.patch_rows = Some((key, self.doc.patch_rows()));
                            }
                            let rows = self.patch_rows.as_ref().map_or(&[][..], |(_, r)| r);
                            panels::patches_ui(
                                ui,
                                &mut self.doc,
                                rows,
                                &mut self.settings,
                                &mut actions,
                            )
                        }
                    });
            });
        egui::CentralPanel::default().show(ui, |ui| self.viewport_ui(ui, &mut actions));
        shortcuts::help_window_ui(&ctx, &mut self.help_open);
        self.shortcut_actions(&ctx, &mut actions);
        for a in actions {
            self.apply_action(&ctx, a);
        }
        self.observe_edits(&ctx);
        self.script(&ctx);
        self.frames.record(start, Instant::now(), self.doc.running);
    }
}

/// The probed vertex's values beside the cursor.
fn probe_label_ui(ui: &egui::Ui, p: &VertexProbe, at: egui::Pos2) {
    let text = format!(
        "vertex {}\n({:.5}, {:.5}, {:.5})\ndistance {:.6}\n{:.4} of the target\nW of the input {:.4}",
        p.vertex, p.position.x, p.position.y, p.position.z, p.distance, p.relative, p.input_field
    );
    let font = egui::FontId::monospace(11.0);
    let galley = ui
        .painter()
        .layout_no_wrap(text, font, ui.visuals().text_color());
    let rect = egui::Rect::from_min_size(at + egui::vec2(14.0, 14.0), galley.size()).expand(4.0);
    ui.painter()
        .rect_filled(rect, 3.0, ui.visuals().window_fill().gamma_multiply(0.92));
    ui.painter().galley(
        rect.min + egui::vec2(4.0, 4.0),
        galley,
        ui.visuals().text_color(),
    );
}

/// The colour bar of the offset's values in the viewport's top right corner.
fn colorbar_ui(
    ui: &egui::Ui,
    viewport: egui::Rect,
    values: &scene::ColoredValues,
    map: ColorMap,
    by: ColorBy,
) {
    let bar = egui::Rect::from_min_size(
        viewport.right_top() + egui::vec2(-230.0, 12.0),
        egui::vec2(200.0, 12.0),
    );
    let steps = 64;
    for i in 0..steps {
        let t = i as f64 / (steps - 1) as f64;
        let [r, g, b, _] = map.rgba8(t);
        let x0 = bar.left() + bar.width() * i as f32 / steps as f32;
        let x1 = bar.left() + bar.width() * (i + 1) as f32 / steps as f32;
        ui.painter().rect_filled(
            egui::Rect::from_min_max(egui::pos2(x0, bar.top()), egui::pos2(x1, bar.bottom())),
            0.0,
            egui::Color32::from_rgb(r, g, b),
        );
    }
    let color = ui.visuals().text_color();
    let font = egui::FontId::proportional(11.0);
    ui.painter().text(
        bar.left_bottom() + egui::vec2(0.0, 2.0),
        egui::Align2::LEFT_TOP,
        format!("{:.4}", values.lo),
        font.clone(),
        color,
    );
    ui.painter().text(
        bar.right_bottom() + egui::vec2(0.0, 2.0),
        egui::Align2::RIGHT_TOP,
        format!("{:.4}", values.hi),
        font.clone(),
        color,
    );
    ui.painter().text(
        bar.center_top() - egui::vec2(0.0, 2.0),
        egui::Align2::CENTER_BOTTOM,
        by.name(),
        font,
        color,
    );
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if !self.options.fresh {
            eframe::set_value(storage, eframe::APP_KEY, &self.settings);
        }
    }
}
