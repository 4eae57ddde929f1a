//! The worker thread: owns the offset run and computes slices and metrics,
//! so the UI thread never calls the solver or the field.
//!
//! Commands go in over an mpsc channel; results come back as snapshots over
//! another, and every message is followed by `ctx.request_repaint()` so the UI
//! wakes up to show it.

use super::colormap::ColorBy;
use crate::field::{
    Axis, FieldOptions, SliceGrid, SmoothedWindingNumber, slice_axis_aligned, slice_plane,
};
use crate::mesh::{
    LoadOptions, MeshError, PrepareOptions, Topology, TriMesh, feature_edges, load_mesh,
    patches::{PatchInfo, classify_patches},
    prepare, segment_by_features, suitability,
};
use crate::metrics::{MetricsOptions, MetricsReport, angle_quality, compute_report};
use crate::offset::{
    CancelToken, Controls, Distance, OffsetParams, OffsetReport, Offsetter, ProgressEvent,
    o_hat_for,
};
use crate::spatial::RayCaster;
use eframe::egui;
use glam::DVec3;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// RMS residual, relative to the major axis, within which a patch counts as its
/// fitted kind in the patch table (the CLI's `info` default).
const PATCH_FIT_TOLERANCE: f64 = 1e-4;

/// Which mesh a slice samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SliceSource {
    /// The input mesh.
    Input,
    /// The mesh with the given positions (an offset step).
    Current,
}

/// Orientation of a slice plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SlicePlane {
    /// Perpendicular to a coordinate axis.
    Axis(Axis),
    /// Perpendicular to this normal (any length).
    Free([f64; 3]),
}

/// A slice request.
#[derive(Clone, Debug)]
pub struct SliceRequest {
    /// Plane orientation.
    pub plane: SlicePlane,
    /// Plane position, fraction of the input's bounding box along the normal.
    pub at: f64,
    /// Samples along the longer side (raised to 256 if lower).
    pub resolution: usize,
    /// Which mesh.
    pub source: SliceSource,
    /// Positions of the mesh when `source` is `Current` (the input's faces).
    pub positions: Option<Arc<Vec<DVec3>>>,
    /// Offset parameters (sigma and the target contour come from them).
    pub params: OffsetParams,
    /// W levels to trace besides the target's (the surface's 0.5, say).
    pub levels: Vec<f64>,
}

/// A computed slice.
#[derive(Clone, Debug)]
pub struct SliceResult {
    /// The samples.
    pub grid: SliceGrid,
    /// Which mesh was sampled.
    pub source: SliceSource,
    /// W level of the target offset surface (plane approximation).
    pub target_level: f64,
    /// The plane it was asked for.
    pub plane: SlicePlane,
    /// Fraction of the box along the normal it was asked for.
    pub at: f64,
    /// The traced contours: the asked levels, then the target's.
    pub contours: Vec<ContourLine>,
}

/// One W level traced on a slice (marching squares, the `contour` crate).
#[derive(Clone, Debug)]
pub struct ContourLine {
    /// The level.
    pub level: f64,
    /// Whether it is the target's level.
    pub target: bool,
    /// Its segments: in the plane, model units.
    pub segments: Vec<[DVec3; 2]>,
    /// The same in the grid's sample coordinates `(col, row)`, for the 2D view.
    pub grid_segments: Vec<[[f64; 2]; 2]>,
}

/// Traces `levels` on `grid` (the target's flagged), dropping levels within
/// 1e-3 of 0 or 1, which only trace the field's rounding noise.
fn trace_contours(grid: &SliceGrid, levels: &[(f64, bool)]) -> Result<Vec<ContourLine>, String> {
    let kept: Vec<(f64, bool)> = levels
        .iter()
        .copied()
        .filter(|(l, _)| (1e-3..=1.0 - 1e-3).contains(l))
        .collect();
    let thresholds: Vec<f64> = kept.iter().map(|(l, _)| *l).collect();
    let lines = contour::ContourBuilder::new(grid.width, grid.height, false)
        .lines(&grid.values, &thresholds)
        .map_err(|e| format!("Could not trace the slice's contours: {e:?}"))?;
    // The builder puts sample (col, row) at the centre of cell [col, col + 1].
    let at = |c: f64, r: f64| grid.origin + (c - 0.5) * grid.step_u + (r - 0.5) * grid.step_v;
    Ok(lines
        .iter()
        .zip(&kept)
        .map(|(line, &(level, target))| {
            let mut segments = Vec::new();
            let mut grid_segments = Vec::new();
            for string in &line.geometry().0 {
                for pair in string.0.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    segments.push([at(a.x, a.y), at(b.x, b.y)]);
                    grid_segments.push([[a.x - 0.5, a.y - 0.5], [b.x - 0.5, b.y - 0.5]]);
                }
            }
            ContourLine {
                level,
                target,
                segments,
                grid_segments,
            }
        })
        .collect())
}

/// Metrics of one (input, offset) pair, reduced to what the panel shows.
#[derive(Clone, Debug)]
pub struct MetricsResult {
    /// History step measured.
    pub step: usize,
    /// Target distance, model units (signed).
    pub target: f64,
    /// Signed distance of every offset vertex to the input (NaN where unused).
    pub signed_distances: Arc<Vec<f64>>,
    /// The whole report, as `wnoffset check` writes it (its per-vertex
    /// distances are in `signed_distances`).
    pub report: Arc<MetricsReport>,
    /// Per offset vertex, the largest dihedral change of its feature edges,
    /// degrees (NaN off the feature lines).
    pub vertex_dihedral: Arc<Vec<f64>>,
    /// The input's smoothed winding number at every offset vertex.
    pub input_field: Arc<Vec<f64>>,
    /// Ray casts against the measured offset (the viewport's vertex probe).
    pub caster: Arc<RayCaster>,
}

impl MetricsResult {
    /// The distance of vertex `v` as `wnoffset check --distance-csv` gives
    /// it: to the mitered offset in the miter zone, else to the input.
    pub fn check_distance(&self, v: usize) -> f64 {
        let mitered = self.report.distance.mitered.get(v).copied().flatten();
        mitered.unwrap_or_else(|| self.signed_distances.get(v).copied().unwrap_or(f64::NAN))
    }

    /// The value every offset vertex is coloured by (NaN where it has none);
    /// `None` for [`ColorBy::Mesh`].
    pub fn vertex_values(&self, by: ColorBy) -> Option<Vec<f64>> {
        let n = self.signed_distances.len();
        match by {
            ColorBy::Mesh => None,
            ColorBy::DistanceOverTarget => Some(
                (0..n)
                    .map(|v| self.check_distance(v) / self.target)
                    .collect(),
            ),
            ColorBy::DihedralDeviation => Some(self.vertex_dihedral.as_ref().clone()),
            ColorBy::InputField => Some(self.input_field.as_ref().clone()),
        }
    }
}

/// Something the UI asks the worker to do.
#[derive(Clone, Debug)]
pub enum Command {
    /// Open a mesh file (resets the run).
    Load(PathBuf),
    /// Open a mesh file with repairs a failed [`Command::Load`] offered
    /// ([`Message::Repairable`]).
    LoadRepaired {
        /// The file.
        path: PathBuf,
        /// The repairs.
        repair: LoadRepair,
    },
    /// Parameters for the next run (applied at the next Reset or Load, or
    /// at once when no step has been done yet).
    SetParams(OffsetParams),
    /// Run steps until done, paused or cancelled.
    Run,
    /// Run exactly one more step.
    Step,
    /// Stop after the current step.
    Pause,
    /// Stop the current step as soon as possible.
    Cancel,
    /// Throw the run away and start again from the input.
    Reset,
    /// Go back to the run as it was after this many steps, forgetting the
    /// later ones (`Offsetter::rewind`); the next Run or Step continues from
    /// there.
    ContinueFrom(usize),
    /// Sample the field on a plane.
    ComputeSlice(Box<SliceRequest>),
    /// Measure the offset at history step `step` with the given positions.
    ComputeMetrics {
        /// History step (for the display).
        step: usize,
        /// Positions of that step.
        positions: Arc<Vec<DVec3>>,
    },
    /// Use these patch ids (one per input face) from now on: for the feature
    /// edges at once, for the offset at the next Reset (or at once before the
    /// first step).
    SetPatches {
        /// Patch id of every input face; `None`: no patches (feature edges
        /// by the feature angle, as for a file without them).
        ids: Option<Arc<Vec<u32>>>,
        /// The UI's version of them, echoed in [`Message::FeatureEdges`].
        version: u64,
    },
    /// Split the input into patches at edges sharper than `angle_deg` and use them.
    AutoSegment {
        /// Dihedral angle threshold, degrees.
        angle_deg: f64,
    },
    /// Replace the input by its preparation (weld, orient, feature-preserving
    /// remeshing to edges of a few sigma; `mesh::prepare`), resetting the run.
    Prepare,
    /// Per-part distances and fixed parts of an assembly (the parts' ids
    /// are the loaded `.partid`'s); applied at the next Reset, or at once
    /// before the first step. Empty: one distance for all.
    SetPartControls {
        /// Distance per part; parts not listed take the run's.
        distances: BTreeMap<u32, Distance>,
        /// Parts that keep their input positions.
        fixed: BTreeSet<u32>,
    },
    /// Whether a run on an input unsuitable for the field prepares it first,
    /// as `wnoffset offset` does (default on; off offsets it as it is, like
    /// `--no-prepare`).
    SetAutoPrepare(bool),
    /// Leave the thread.
    Shutdown,
}

/// What the worker sends back.
#[derive(Clone, Debug)]
pub enum Message {
    /// A mesh was opened.
    Loaded {
        /// Its file.
        path: PathBuf,
        /// The mesh.
        mesh: Arc<TriMesh>,
        /// Feature edges (vertex pairs) at the current feature angle.
        feature_edges: Arc<Vec<[u32; 2]>>,
        /// Load warnings.
        warnings: Vec<String>,
        /// Ray casts against the mesh (picking, the brush).
        caster: Arc<RayCaster>,
        /// Area of every face.
        face_areas: Arc<Vec<f64>>,
        /// Why the mesh is unsuitable for the field at the current sigma (empty
        /// when it is fine): the editor then offers [`Command::Prepare`].
        unsuitable: Vec<String>,
        /// The preparation's summary when the mesh is a preparation (what
        /// `wnoffset offset --json` writes as "prepared").
        prepared: Option<String>,
    },
    /// Feature edges after a [`Command::SetPatches`].
    FeatureEdges {
        /// The version of the patches they follow.
        version: u64,
        /// Feature edges (vertex pairs).
        edges: Arc<Vec<[u32; 2]>>,
    },
    /// An auto-segmentation finished; the worker uses its patches already.
    Segmented {
        /// Patch id of every input face.
        ids: Arc<Vec<u32>>,
        /// Feature edges (the new patch boundaries).
        edges: Arc<Vec<[u32; 2]>>,
    },
    /// Per-patch surface fits of the input's current patches (type and residual
    /// for the patch table), computed after every load or patch change.
    PatchFits {
        /// The patch ids fitted (the UI drops fits of patches it no longer has).
        ids: Arc<Vec<u32>>,
        /// One entry per patch, ascending id.
        fits: Arc<Vec<PatchInfo>>,
    },
    /// The run was reset to the input.
    Reset,
    /// The run went back to `step` completed steps ([`Command::ContinueFrom`]).
    Rewound {
        /// Steps now done.
        step: usize,
        /// The report of those steps.
        report: Box<OffsetReport>,
    },
    /// An engine progress event.
    Progress(ProgressEvent),
    /// A step finished.
    StepDone {
        /// Steps now done.
        step: usize,
        /// Steps planned.
        planned: usize,
        /// Positions after the step (model units).
        positions: Arc<Vec<DVec3>>,
        /// The run's report so far.
        report: Box<OffsetReport>,
    },
    /// Running stopped (paused, cancelled, done or failed).
    Stopped {
        /// Whether every planned step is done.
        done: bool,
        /// When the worker stopped (Cancel's latency is measured from it).
        at: std::time::Instant,
    },
    /// A slice is ready.
    Slice(Box<SliceResult>),
    /// Metrics are ready.
    Metrics(Box<MetricsResult>),
    /// The part ids of the mesh just loaded (after its [`Message::Loaded`]).
    Parts(Option<Arc<Vec<u32>>>),
    /// A file could not be opened as it is, but a repair would open it.
    Repairable {
        /// The file.
        path: PathBuf,
        /// What is wrong, in the editor's words.
        problem: String,
        /// The repairs to load it with (those already tried and the new one).
        repair: LoadRepair,
        /// The button that applies them.
        action: &'static str,
    },
    /// Something the user should know that is no failure (the status bar).
    Note(String),
    /// Something failed; the text says what.
    Error(String),
}

/// Repairs a load may apply (`ValidateOptions`' weld and orientation fix).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoadRepair {
    /// Merge vertices closer than this (model units): closes cracks.
    pub weld: Option<f64>,
    /// Re-orient each connected part consistently (outward when closed).
    pub fix_orientation: bool,
}

/// What a failed load's error offers to repair, on top of `tried`: the weld
/// `wnoffset offset` applies to a cracked file by default, or the
/// orientation fix; `None` when no repair applies.
fn repair_for(error: &MeshError, tried: LoadRepair) -> Option<(String, LoadRepair, &'static str)> {
    match *error {
        MeshError::Cracks {
            count,
            suggested_eps,
            ..
        } => Some((
            format!(
                "{count} boundary vertices nearly coincide with another: the faces are not \
                 welded (cracks). Welding vertices closer than {suggested_eps:.3e} closes them."
            ),
            LoadRepair {
                weld: Some(suggested_eps),
                ..tried
            },
            "Weld and open",
        )),
        MeshError::InconsistentOrientation { count, .. } if !tried.fix_orientation => Some((
            format!(
                "{count} interior edges are run the same way by both their faces: the faces \
                 are not consistently oriented. Re-orienting each part (outward when \
                 closed) fixes it."
            ),
            LoadRepair {
                fix_orientation: true,
                ..tried
            },
            "Re-orient and open",
        )),
        _ => None,
    }
}

/// The UI's handle on the worker thread.
pub struct Worker {
    commands: Sender<Command>,
    messages: Receiver<Message>,
    /// Token of the step in flight, shared so Cancel acts even while the
    /// worker is busy inside a step (it does not read commands then).
    cancel: Arc<Mutex<CancelToken>>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the thread; `ctx` is woken after every message.
    pub fn spawn(ctx: egui::Context) -> Self {
        let (commands, command_rx) = channel();
        let (message_tx, messages) = channel();
        let cancel = Arc::new(Mutex::new(CancelToken::new()));
        let shared = cancel.clone();
        let thread = std::thread::Builder::new()
            .name("wnoffset-worker".into())
            .spawn(move || {
                let mut state = WorkerState {
                    commands: command_rx,
                    out: Outbox {
                        tx: message_tx,
                        ctx,
                    },
                    cancel: shared,
                    input: None,
                    topo: None,
                    path: None,
                    params: OffsetParams::default(),
                    offsetter: None,
                    running: false,
                    steps_wanted: 0,
                    auto_prepare: true,
                    input_prepared: false,
                    parts: None,
                    part_controls: (BTreeMap::new(), BTreeSet::new()),
                };
                state.main_loop();
            })
            .ok();
        Self {
            commands,
            messages,
            cancel,
            thread,
        }
    }

    /// Sends a command (Cancel also trips the token of the step in flight).
    pub fn send(&self, command: Command) {
        if matches!(command, Command::Cancel | Command::Reset | Command::Load(_))
            && let Ok(token) = self.cancel.lock()
        {
            token.cancel();
        }
        // A closed channel means the thread died; the UI reports that via `alive`.
        let _ = self.commands.send(command);
    }

    /// A sender other threads (file dialogs) can use.
    pub fn sender(&self) -> Sender<Command> {
        self.commands.clone()
    }

    /// Messages received since the last call.
    pub fn poll(&self) -> Vec<Message> {
        self.messages.try_iter().collect()
    }

    /// Whether the thread is still running.
    pub fn alive(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.send(Command::Shutdown);
        // Not joined: a long step would block closing the window; the thread
        // ends at its next command read and dies with the process otherwise.
    }
}

/// Sends messages and wakes the UI.
struct Outbox {
    tx: Sender<Message>,
    ctx: egui::Context,
}

impl Outbox {
    fn send(&self, m: Message) {
        let _ = self.tx.send(m);
        self.ctx.request_repaint();
    }
}

impl Clone for Outbox {
    fn clone(&self) -> Self {
        Self {
            tx: self.tx.clone(),
            ctx: self.ctx.clone(),
        }
    }
}

struct WorkerState {
    commands: Receiver<Command>,
    out: Outbox,
    cancel: Arc<Mutex<CancelToken>>,
    input: Option<Arc<TriMesh>>,
    /// Connectivity of `input` (patch changes keep it).
    topo: Option<Arc<Topology>>,
    /// The file `input` came from.
    path: Option<PathBuf>,
    params: OffsetParams,
    offsetter: Option<Offsetter>,
    running: bool,
    /// Single steps still asked for (Step commands not yet served).
    steps_wanted: usize,
    /// See [`Command::SetAutoPrepare`].
    auto_prepare: bool,
    /// Whether `input` is a preparation already (it is not prepared again).
    input_prepared: bool,
    /// Part id of every input face, from the file's `.partid`.
    parts: Option<Vec<u32>>,
    /// See [`Command::SetPartControls`].
    part_controls: (BTreeMap<u32, Distance>, BTreeSet<u32>),
}

impl WorkerState {
    fn main_loop(&mut self) {
        loop {
            let busy = self.running || self.steps_wanted > 0;
            let command = if busy {
                match self.commands.try_recv() {
                    Ok(c) => Some(c),
                    Err(TryRecvError::Empty) => None,
                    Err(TryRecvError::Disconnected) => return,
                }
            } else {
                match self.commands.recv() {
                    Ok(c) => Some(c),
                    Err(_) => return,
                }
            };
            match command {
                Some(Command::Shutdown) => return,
                Some(c) => self.handle(c),
                None => self.advance(),
            }
        }
    }

    fn handle(&mut self, command: Command) {
        match command {
            Command::Load(path) => self.load(path, LoadRepair::default()),
            Command::LoadRepaired { path, repair } => self.load(path, repair),
            Command::SetParams(p) => {
                self.params = p;
                if self.offsetter.as_ref().is_some_and(|o| o.steps_done() == 0) {
                    self.offsetter = None;
                }
            }
            Command::Run => self.running = true,
            Command::Step => self.steps_wanted += 1,
            Command::Pause | Command::Cancel => self.stop(),
            Command::Reset => {
                self.stop();
                self.offsetter = None;
                self.out.send(Message::Reset);
            }
            Command::ContinueFrom(step) => self.rewind(step),
            Command::ComputeSlice(req) => self.spawn_slice(*req),
            Command::ComputeMetrics { step, positions } => self.spawn_metrics(step, positions),
            Command::SetPatches { ids, version } => {
                let ids = ids.map(|ids| ids.as_ref().clone());
                if let Some(edges) = self.set_patches(ids) {
                    self.out.send(Message::FeatureEdges { version, edges });
                }
            }
            Command::AutoSegment { angle_deg } => {
                let (Some(input), Some(topo)) = (&self.input, &self.topo) else {
                    self.out
                        .send(Message::Error("No mesh is open to segment.".into()));
                    return;
                };
                let ids = segment_by_features(input, topo, angle_deg);
                if let Some(edges) = self.set_patches(Some(ids.clone())) {
                    self.out.send(Message::Segmented {
                        ids: Arc::new(ids),
                        edges,
                    });
                }
            }
            Command::Prepare => {
                self.stop();
                self.prepare_input(None);
            }
            Command::SetAutoPrepare(on) => self.auto_prepare = on,
            Command::SetPartControls { distances, fixed } => {
                self.part_controls = (distances, fixed);
                if self.offsetter.as_ref().is_some_and(|o| o.steps_done() == 0) {
                    self.offsetter = None;
                }
            }
            Command::Shutdown => {}
        }
    }

    fn stop(&mut self) {
        let was = self.running || self.steps_wanted > 0;
        self.running = false;
        self.steps_wanted = 0;
        if was {
            let done = self.offsetter.as_ref().is_some_and(|o| o.is_done());
            self.out.send(Message::Stopped {
                done,
                at: std::time::Instant::now(),
            });
        }
    }

    /// See [`Command::ContinueFrom`].
    fn rewind(&mut self, step: usize) {
        self.stop();
        let Some(offsetter) = self.offsetter.as_mut() else {
            self.out.send(Message::Error(
                "No run to continue: press Run first.".into(),
            ));
            return;
        };
        match offsetter.rewind(step) {
            Ok(()) => self.out.send(Message::Rewound {
                step,
                report: Box::new(offsetter.report().clone()),
            }),
            Err(e) => self.out.send(Message::Error(e.to_string())),
        }
    }

    /// Replaces the input's patch ids; returns the new feature edges, or
    /// `None` (after reporting why) when they do not fit the input.
    fn set_patches(&mut self, ids: Option<Vec<u32>>) -> Option<Arc<Vec<[u32; 2]>>> {
        let (Some(input), Some(topo)) = (&self.input, &self.topo) else {
            self.out
                .send(Message::Error("No mesh is open for patches.".into()));
            return None;
        };
        if let Some(ids) = ids.as_ref().filter(|ids| ids.len() != input.num_faces()) {
            self.out.send(Message::Error(format!(
                "Patch ids for {} faces do not fit the mesh's {} faces.",
                ids.len(),
                input.num_faces()
            )));
            return None;
        }
        let mesh = TriMesh {
            positions: input.positions.clone(),
            faces: input.faces.clone(),
            patches: ids,
        };
        let edges = feature_vertex_pairs(&mesh, topo, self.params.feature_angle);
        self.input = Some(Arc::new(mesh));
        if self.offsetter.as_ref().is_some_and(|o| o.steps_done() == 0) {
            self.offsetter = None;
        }
        self.send_patch_fits();
        Some(edges)
    }

    /// Fits every patch of the input (if it has patches) and reports the fits.
    fn send_patch_fits(&self) {
        let Some(input) = &self.input else { return };
        let Some(ids) = &input.patches else { return };
        let fits = classify_patches(input, ids, PATCH_FIT_TOLERANCE);
        self.out.send(Message::PatchFits {
            ids: Arc::new(ids.clone()),
            fits: Arc::new(fits),
        });
    }

    fn load(&mut self, path: PathBuf, repair: LoadRepair) {
        self.stop();
        let mut options = LoadOptions::default();
        options.validate.weld = repair.weld;
        options.validate.fix_orientation = repair.fix_orientation;
        match load_mesh(&path, &options) {
            Ok(loaded) => {
                let warnings = loaded.warnings.iter().map(|w| w.to_string()).collect();
                self.publish(path, loaded.mesh, warnings, None);
                self.parts = loaded.parts;
                self.out
                    .send(Message::Parts(self.parts.clone().map(Arc::new)));
            }
            Err(e) => match repair_for(&e, repair) {
                Some((problem, repair, action)) => self.out.send(Message::Repairable {
                    path,
                    problem,
                    repair,
                    action,
                }),
                None => self.out.send(Message::Error(format!(
                    "Could not open {}: {e}",
                    path.display()
                ))),
            },
        }
    }

    /// Makes `mesh` the input (a fresh run) and tells the UI; `prepared`:
    /// the preparation's summary when it is one.
    fn publish(
        &mut self,
        path: PathBuf,
        mesh: TriMesh,
        warnings: Vec<String>,
        prepared: Option<String>,
    ) {
        let topo = Topology::new(&mesh);
        let edges = feature_vertex_pairs(&mesh, &topo, self.params.feature_angle);
        let caster = Arc::new(RayCaster::new(&mesh));
        let face_areas = Arc::new((0..mesh.num_faces()).map(|f| mesh.face_area(f)).collect());
        let fit = suitability(&mesh, self.params.sigma * mesh.major_axis());
        let mesh = Arc::new(mesh);
        self.input = Some(mesh.clone());
        self.topo = Some(Arc::new(topo));
        self.offsetter = None;
        self.input_prepared = prepared.is_some();
        // Part ids follow the loaded faces; a preparation's faces are others.
        self.parts = None;
        self.path = Some(path.clone());
        self.out.send(Message::Loaded {
            path,
            mesh,
            feature_edges: edges,
            warnings,
            caster,
            face_areas,
            unsuitable: fit.reasons,
            prepared,
        });
        self.send_patch_fits();
    }

    /// Replaces the input by its preparation (see [`Command::Prepare`]);
    /// `before_run`: why a run prepares it (said in the load notes). Returns
    /// whether it did.
    fn prepare_input(&mut self, before_run: Option<&[String]>) -> bool {
        let (Some(input), Some(path)) = (self.input.clone(), self.path.clone()) else {
            self.out
                .send(Message::Error("No mesh is open to prepare.".into()));
            return false;
        };
        // The options `wnoffset offset` prepares with, so that both give the
        // same mesh and the same offset.
        let options = PrepareOptions {
            sigma: self.params.sigma,
            feature_angle: self.params.feature_angle,
            source: path.clone(),
            ..PrepareOptions::default()
        };
        match prepare(&input, &options) {
            Ok(prepared) => {
                let mut notes = Vec::new();
                if let Some(reasons) = before_run {
                    notes.push(format!(
                        "Run prepared the input first, as `wnoffset offset` does ({}); \
                         untick \"prepare unsuitable input\" to offset it as it is",
                        reasons.join("; ")
                    ));
                }
                notes.push(format!(
                    "prepared for sigma {}: {} -> {} faces, min angle {:.1} deg",
                    self.params.sigma,
                    input.num_faces(),
                    prepared.mesh.num_faces(),
                    angle_quality(&prepared.mesh).map_or(f64::NAN, |q| q.min_angle_deg)
                ));
                let summary = prepared.report.to_string();
                self.publish(path, prepared.mesh, notes, Some(summary));
                true
            }
            Err(e) => {
                self.out
                    .send(Message::Error(format!("Could not prepare the mesh: {e}")));
                false
            }
        }
    }

    /// The per-part controls of the next run (none without part ids).
    fn controls(&self) -> Controls {
        let (distances, fixed) = &self.part_controls;
        match &self.parts {
            Some(parts) if !distances.is_empty() || !fixed.is_empty() => Controls {
                groups: Some(parts.clone()),
                distances: distances.clone(),
                fixed: fixed.clone(),
            },
            _ => Controls::default(),
        }
    }

    /// Before the first step of a run: prepares an input unsuitable for the
    /// field (see [`Command::SetAutoPrepare`]); `false` when that failed.
    fn prepare_for_run(&mut self) -> bool {
        let Some(input) = self.input.clone() else {
            return true;
        };
        if !self.auto_prepare || self.input_prepared {
            return true;
        }
        if self.controls().is_active() {
            // Part ids do not survive a preparation (the CLI refuses it too).
            self.out.send(Message::Note(
                "The input is unsuitable for the field, but per-part distances and fixed parts \
                 need the file's own faces: offsetting it as it is (Prepare drops them)."
                    .into(),
            ));
            return true;
        }
        let fit = suitability(&input, self.params.sigma * input.major_axis());
        fit.suitable || self.prepare_input(Some(&fit.reasons))
    }

    /// Runs one step (creating the run first if needed).
    fn advance(&mut self) {
        if self.offsetter.is_none() {
            if !self.prepare_for_run() {
                self.fail("The run stopped: the input could not be prepared.".into());
                return;
            }
            let Some(input) = self.input.clone() else {
                self.fail("No mesh is open.".into());
                return;
            };
            match Offsetter::with_controls(&input, &self.params, &self.controls()) {
                Ok(o) => self.offsetter = Some(o),
                Err(e) => {
                    self.fail(format!("Cannot start the offset: {e}"));
                    return;
                }
            }
        }
        let token = CancelToken::new();
        if let Ok(mut shared) = self.cancel.lock() {
            *shared = token.clone();
        }
        let Some(offsetter) = self.offsetter.as_mut() else {
            return;
        };
        let out = self.out.clone();
        let (result, announced) = step_answering_cancel(offsetter, &token, &out);
        match result {
            Ok(Some(_)) => {
                let step = offsetter.steps_done();
                let planned = offsetter.planned_steps();
                let positions = Arc::new(offsetter.mesh().positions);
                let report = Box::new(offsetter.report().clone());
                let done = offsetter.is_done();
                self.out.send(Message::StepDone {
                    step,
                    planned,
                    positions,
                    report,
                });
                self.steps_wanted = self.steps_wanted.saturating_sub(1);
                // The UI hears "stopped" exactly once per run, also when the
                // step just served was both the last one asked for and the
                // last one planned.
                if token.is_cancelled() || done || (!self.running && self.steps_wanted == 0) {
                    self.running = false;
                    self.steps_wanted = 0;
                    if !announced {
                        self.out.send(Message::Stopped {
                            done,
                            at: std::time::Instant::now(),
                        });
                    }
                }
            }
            Ok(None) => {
                self.running = false;
                self.steps_wanted = 0;
                // A cancelled solve also ends here, short of the plan.
                let done = offsetter.is_done();
                if !announced {
                    self.out.send(Message::Stopped {
                        done,
                        at: std::time::Instant::now(),
                    });
                }
            }
            Err(e) => self.fail(format!("Offset step failed: {e}")),
        }
    }

    fn fail(&mut self, text: String) {
        self.running = false;
        self.steps_wanted = 0;
        self.out.send(Message::Error(text));
        let done = self.offsetter.as_ref().is_some_and(|o| o.is_done());
        self.out.send(Message::Stopped {
            done,
            at: std::time::Instant::now(),
        });
    }

    fn spawn_slice(&self, req: SliceRequest) {
        let Some(input) = self.input.clone() else {
            self.out
                .send(Message::Error("No mesh is open to slice.".into()));
            return;
        };
        let out = self.out.clone();
        // Its own thread: slices stay interactive while a step runs.
        let spawned = std::thread::Builder::new()
            .name("wnoffset-slice".into())
            .spawn(move || match compute_slice(&input, &req) {
                Ok(r) => out.send(Message::Slice(Box::new(r))),
                Err(e) => out.send(Message::Error(e)),
            });
        if let Err(e) = spawned {
            self.out.send(Message::Error(format!(
                "Could not start the slice thread: {e}"
            )));
        }
    }

    fn spawn_metrics(&self, step: usize, positions: Arc<Vec<DVec3>>) {
        let Some(input) = self.input.clone() else {
            self.out
                .send(Message::Error("No mesh is open to measure.".into()));
            return;
        };
        let params = self.params.clone();
        let out = self.out.clone();
        let spawned = std::thread::Builder::new()
            .name("wnoffset-metrics".into())
            .spawn(
                move || match compute_metrics(&input, step, &positions, &params) {
                    Ok(r) => out.send(Message::Metrics(Box::new(r))),
                    Err(e) => out.send(Message::Error(e)),
                },
            );
        if let Err(e) = spawned {
            self.out.send(Message::Error(format!(
                "Could not start the metrics thread: {e}"
            )));
        }
    }
}

/// How often the worker looks at the cancel token while a step runs.
const CANCEL_POLL: std::time::Duration = std::time::Duration::from_millis(5);

/// Runs one step of `offsetter` on a helper thread, and when `token` is
/// cancelled meanwhile says "stopped" at once (the last finished step is the
/// state: the engine drops the cancelled step) instead of when the engine
/// next looks at the token, which a large part's field evaluation can keep
/// it from for a third of a second. Returns the step's result and whether
/// "stopped" was said.
fn step_answering_cancel(
    offsetter: &mut Offsetter,
    token: &CancelToken,
    out: &Outbox,
) -> (
    Result<Option<crate::offset::StepReport>, crate::offset::OffsetError>,
    bool,
) {
    let (finished_tx, finished) = channel();
    let progress_out = out.clone();
    std::thread::scope(|scope| {
        let engine_token = token.clone();
        scope.spawn(move || {
            let mut progress = |e: &ProgressEvent| progress_out.send(Message::Progress(e.clone()));
            let _ = finished_tx.send(offsetter.step(&mut progress, &engine_token));
        });
        let mut announced = false;
        loop {
            match finished.recv_timeout(CANCEL_POLL) {
                Ok(result) => return (result, announced),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if token.is_cancelled() && !announced {
                        announced = true;
                        out.send(Message::Stopped {
                            done: false,
                            at: std::time::Instant::now(),
                        });
                    }
                }
                // Only a panicking step drops its sender unsent; the scope
                // re-raises that panic as it ends, so this value is never seen.
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return (
                        Err(crate::offset::OffsetError::InvalidParams(
                            "the offset step's thread ended without a result".into(),
                        )),
                        announced,
                    );
                }
            }
        }
    })
}

/// Feature edges of `mesh` (patch boundaries, or sharp edges without patches) as vertex pairs.
fn feature_vertex_pairs(mesh: &TriMesh, topo: &Topology, angle_deg: f64) -> Arc<Vec<[u32; 2]>> {
    Arc::new(
        feature_edges(mesh, topo, angle_deg)
            .into_iter()
            .map(|e| topo.edge(e as usize))
            .collect(),
    )
}

/// The smallest slice resolution the editor computes.
pub const MIN_SLICE_RESOLUTION: usize = 256;

fn compute_slice(input: &TriMesh, req: &SliceRequest) -> Result<SliceResult, String> {
    let mesh = match (&req.source, &req.positions) {
        (SliceSource::Current, Some(p)) if p.len() == input.num_vertices() => TriMesh {
            positions: p.as_ref().clone(),
            faces: input.faces.clone(),
            patches: None,
        },
        _ => input.clone(),
    };
    let major = input.major_axis();
    let sigma = req.params.sigma * major;
    let field = SmoothedWindingNumber::new(&mesh, sigma, FieldOptions::default())
        .map_err(|e| format!("Cannot evaluate the field: {e}"))?;
    // The plane goes through the input's box so it stays put while the offset grows.
    let (lo, hi) = input
        .bounding_box()
        .ok_or_else(|| "The mesh has no vertices to slice.".to_string())?;
    let pad =
        (req.params.distance.absolute(major).abs() / major.max(f64::MIN_POSITIVE)).max(0.0) + 0.1;
    let (at, res) = (
        req.at.clamp(0.0, 1.0),
        req.resolution.max(MIN_SLICE_RESOLUTION),
    );
    let grid = match req.plane {
        SlicePlane::Axis(axis) => slice_axis_aligned(&field, lo, hi, axis, at, res, pad),
        SlicePlane::Free(n) => slice_plane(&field, lo, hi, DVec3::from_array(n), at, res, pad)
            .ok_or_else(|| {
                format!(
                    "The slice plane's normal ({}, {}, {}) has no direction.",
                    n[0], n[1], n[2]
                )
            })?,
    };
    // Plane approximation: at signed distance d outside, W = 1/2 - erf(d/(sqrt2 s))/2.
    let target = req.params.distance.absolute(major);
    let target_level = match req.source {
        SliceSource::Input => 0.5 - o_hat_for(sigma, target),
        // The offset's own field has its surface at 1/2; the input should sit
        // `target` inside it, at 1/2 + erf(d/(sqrt2 s))/2.
        SliceSource::Current => 0.5 + o_hat_for(sigma, target),
    };
    let levels: Vec<(f64, bool)> = req
        .levels
        .iter()
        .map(|&l| (l, false))
        .chain([(target_level, true)])
        .collect();
    let contours = trace_contours(&grid, &levels)?;
    Ok(SliceResult {
        grid,
        source: req.source,
        target_level,
        plane: req.plane,
        at: req.at,
        contours,
    })
}

/// The metrics of `wnoffset check` (`metrics::compute_report`), so the
/// editor's figures and saved report are the CLI's, and what the panel shows
/// of them.
fn compute_metrics(
    input: &TriMesh,
    step: usize,
    positions: &[DVec3],
    params: &OffsetParams,
) -> Result<MetricsResult, String> {
    let output = TriMesh {
        positions: positions.to_vec(),
        faces: input.faces.clone(),
        patches: input.patches.clone(),
    };
    let target = params.distance.absolute(input.major_axis());
    let options = MetricsOptions {
        feature_angle_deg: params.feature_angle,
        target: Some(target),
        ..MetricsOptions::default()
    };
    let mut report =
        compute_report(input, &output, &options).map_err(|e| format!("Metrics failed: {e}"))?;
    let signed_distances = Arc::new(std::mem::take(&mut report.distance.signed));
    let topo = Topology::new(input);
    let mut vertex_dihedral = vec![f64::NAN; output.num_vertices()];
    for &(e, deviation) in &report.dihedral.per_edge {
        for v in topo.edge(e as usize) {
            let slot = &mut vertex_dihedral[v as usize];
            *slot = if slot.is_nan() {
                deviation
            } else {
                slot.max(deviation)
            };
        }
    }
    let field = SmoothedWindingNumber::new(
        input,
        params.sigma * input.major_axis(),
        FieldOptions::default(),
    )
    .map_err(|e| format!("Cannot evaluate the input's field: {e}"))?;
    let input_field = Arc::new(field.values(&output.positions));
    let caster = Arc::new(RayCaster::new(&output));
    Ok(MetricsResult {
        step,
        target,
        signed_distances,
        report: Arc::new(report),
        vertex_dihedral: Arc::new(vertex_dihedral),
        input_field,
        caster,
    })
}
