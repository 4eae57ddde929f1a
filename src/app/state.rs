//! The editor's document (what is open, what the worker produced) and the
//! settings that persist between sessions.

use super::colormap::{ColorBy, ColorMap};
use super::worker::{LoadRepair, MetricsResult, SlicePlane, SliceResult, SliceSource};
use crate::field::Axis;
use crate::mesh::TriMesh;
use crate::mesh::patches::PatchInfo;
use crate::offset::{
    Distance, GuardOptions, OffsetParams, OffsetReport, ProgressEvent, QuadricPatches,
    RelaxOptions, RepairOptions, Scheme, SolveOptions, Start, StartOptions,
};
use crate::spatial::RayCaster;
use eframe::egui;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;

/// The brush radius's range, points.
pub const BRUSH_RADIUS_RANGE: (f32, f32) = (2.0, 200.0);

/// Offset parameters as the panel edits them (serde, so they persist).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ParamsUi {
    /// Distance magnitude: model units, or percent of the major axis.
    pub distance: f64,
    /// Whether `distance` is a percentage of the bounding box's major axis.
    pub percent: bool,
    /// Outward (true) or inward offset.
    pub outward: bool,
    /// Kernel width relative to the major axis.
    pub sigma: f64,
    /// Expected offset per step.
    pub o_hat: f64,
    /// Sharp-feature preservation on/off.
    pub sharp: bool,
    /// Weight of the sharp-feature term.
    pub sharp_weight: f64,
    /// Dihedral angle (degrees) above which an edge is a feature.
    pub feature_angle: f64,
    /// Tangential relaxation after each step.
    pub relax: bool,
    /// Forward instead of backward scheme.
    pub forward: bool,
    /// Each step's solve starts from the step's sharp offset, not the
    /// previous mesh (`StartOptions::kind`).
    pub miter_start: bool,
    /// Creases mitered where the patches' fitted surfaces meet, not the
    /// facets' planes (`StartOptions::surface_miter`).
    pub surface_miter: bool,
    /// Run prepares an input unsuitable for the field first, as `wnoffset
    /// offset` does (`Command::SetAutoPrepare`).
    pub prepare_unsuitable: bool,
    /// The engine's expert options (the Advanced section; `wnoffset offset
    /// --help-all`'s expert flags).
    pub expert: ExpertParams,
}

/// The engine's expert options, as the Advanced section edits them; the
/// defaults are the engine's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExpertParams {
    /// Hold every curved patch that is a quadric already on its fit
    /// (`--quadric auto`), besides the patches marked in the Patches tab.
    pub quadric_auto: bool,
    /// Weight of the quadric rows (`SolveOptions::quadric_weight`).
    pub quadric_weight: f64,
    /// Relaxation passes per step (`RelaxOptions::passes`).
    pub relax_passes: usize,
    /// A compensating step when the measured distance misses the target.
    pub compensate: bool,
    /// The untangle guard after each step.
    pub untangle: bool,
    /// Crease rows aim at the mitered sheets' targets (`SolveOptions::crease_targets`).
    pub crease_targets: bool,
    /// Extra relaxation passes around held vertices (`RepairOptions::held_relax_passes`).
    pub held_relax_passes: usize,
    /// Shape-solve iterations around held vertices (`RepairOptions::held_shape_iterations`).
    pub held_shape_iterations: usize,
    /// Faces with a smaller angle are repaired, degrees (`RepairOptions::sliver_angle`).
    pub sliver_angle: f64,
}

impl Default for ExpertParams {
    fn default() -> Self {
        let d = OffsetParams::default();
        Self {
            quadric_auto: d.solve.quadric == QuadricPatches::Auto,
            quadric_weight: d.solve.quadric_weight,
            relax_passes: d.relax.passes,
            compensate: d.compensate,
            untangle: d.guard.untangle,
            crease_targets: d.solve.crease_targets,
            held_relax_passes: d.repair.held_relax_passes,
            held_shape_iterations: d.repair.held_shape_iterations,
            sliver_angle: d.repair.sliver_angle,
        }
    }
}

impl Default for ParamsUi {
    fn default() -> Self {
        let d = OffsetParams::default();
        Self {
            distance: 2.0,
            percent: true,
            outward: true,
            sigma: d.sigma,
            o_hat: d.o_hat,
            sharp: d.solve.sharp,
            sharp_weight: d.solve.sharp_weight,
            feature_angle: d.feature_angle,
            relax: d.relax.enabled,
            forward: d.solve.scheme == Scheme::Forward,
            miter_start: d.start.kind == Start::Miter,
            surface_miter: d.start.surface_miter,
            prepare_unsuitable: true,
            expert: ExpertParams::default(),
        }
    }
}

impl ParamsUi {
    /// The engine's parameters for these settings.
    pub fn to_params(&self) -> OffsetParams {
        let sign = if self.outward { 1.0 } else { -1.0 };
        let distance = if self.percent {
            Distance::Relative(sign * self.distance / 100.0)
        } else {
            Distance::Absolute(sign * self.distance)
        };
        let d = OffsetParams::default();
        let e = &self.expert;
        OffsetParams {
            distance,
            sigma: self.sigma,
            o_hat: self.o_hat,
            feature_angle: self.feature_angle,
            start: StartOptions {
                kind: if self.miter_start {
                    Start::Miter
                } else {
                    Start::None
                },
                surface_miter: self.surface_miter,
            },
            solve: SolveOptions {
                sharp: self.sharp,
                sharp_weight: self.sharp_weight,
                scheme: if self.forward {
                    Scheme::Forward
                } else {
                    Scheme::Backward
                },
                quadric: if e.quadric_auto {
                    QuadricPatches::Auto
                } else {
                    QuadricPatches::None
                },
                quadric_weight: e.quadric_weight,
                crease_targets: e.crease_targets,
                ..d.solve
            },
            relax: RelaxOptions {
                enabled: self.relax,
                passes: e.relax_passes,
            },
            compensate: e.compensate,
            guard: GuardOptions {
                untangle: e.untangle,
            },
            repair: RepairOptions {
                held_relax_passes: e.held_relax_passes,
                held_shape_iterations: e.held_shape_iterations,
                sliver_angle: e.sliver_angle,
            },
        }
    }
}

/// How one mesh is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshStyle {
    /// Drawn at all.
    pub visible: bool,
    /// Alpha-blended instead of opaque.
    pub translucent: bool,
    /// Triangle edges drawn on top.
    pub wireframe: bool,
}

/// What the 3D viewport shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ViewSettings {
    /// The input mesh (red).
    pub input: MeshStyle,
    /// The current offset mesh (blue).
    pub offset: MeshStyle,
    /// Feature edges of the input as lines.
    pub feature_edges: bool,
    /// Faces coloured by patch id instead of red/blue.
    pub patch_colors: bool,
    /// Self-intersecting faces (from the last metrics) in yellow.
    pub highlight_intersections: bool,
    /// The slice plane drawn in the scene.
    pub show_plane: bool,
    /// Light instead of dark widgets.
    pub light_theme: bool,
    /// The status bar shows the UI's frame times (a debugging aid).
    pub frame_times: bool,
    /// The value the offset's vertices are coloured by (once measured).
    pub color_by: ColorBy,
    /// The colour map of that value.
    pub color_map: ColorMap,
}

impl Default for ViewSettings {
    fn default() -> Self {
        Self {
            // An outward offset encloses the input: the input opaque and the
            // offset translucent show both at once.
            input: MeshStyle {
                visible: true,
                translucent: false,
                wireframe: false,
            },
            offset: MeshStyle {
                visible: true,
                translucent: true,
                wireframe: false,
            },
            feature_edges: true,
            patch_colors: false,
            highlight_intersections: true,
            show_plane: true,
            light_theme: false,
            frame_times: false,
            color_by: ColorBy::Mesh,
            color_map: ColorMap::Viridis,
        }
    }
}

/// The slice the side panel asks for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SliceSettings {
    /// Plane normal axis: 0 = x, 1 = y, 2 = z (when not `free`).
    pub axis: usize,
    /// A free plane with normal `normal` instead of an axis-aligned one.
    pub free: bool,
    /// Normal of the free plane (any length).
    pub normal: [f64; 3],
    /// Plane position as a fraction of the bounding box along the normal.
    pub at: f64,
    /// W of the current offset mesh (true) or of the input.
    pub of_current: bool,
    /// Samples along the longer side (at least 256).
    pub resolution: usize,
    /// W levels traced as contours besides the target's.
    pub levels: Vec<f64>,
    /// The slice's colour map.
    pub color_map: ColorMap,
    /// Cut the meshes away on the normal's side of the plane.
    pub cut: bool,
}

impl Default for SliceSettings {
    fn default() -> Self {
        Self {
            axis: 2,
            free: false,
            normal: [1.0, 1.0, 1.0],
            at: 0.5,
            of_current: false,
            resolution: 256,
            levels: vec![0.5],
            color_map: ColorMap::RedBlue,
            cut: false,
        }
    }
}

impl SliceSettings {
    /// The library's axis for `axis`.
    pub fn field_axis(&self) -> Axis {
        match self.axis {
            0 => Axis::X,
            1 => Axis::Y,
            _ => Axis::Z,
        }
    }

    /// The plane's orientation as the worker takes it.
    pub fn plane(&self) -> SlicePlane {
        if self.free {
            SlicePlane::Free(self.normal)
        } else {
            SlicePlane::Axis(self.field_axis())
        }
    }

    /// Which mesh the slice samples.
    pub fn source(&self) -> SliceSource {
        if self.of_current {
            SliceSource::Current
        } else {
            SliceSource::Input
        }
    }
}

/// Which side-panel tab is open.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SideTab {
    /// The field slice.
    Slice,
    /// Metrics and the distance histogram.
    Metrics,
    /// Patch table.
    Patches,
}

/// What a primary click or drag in the viewport does to patches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PatchTool {
    /// A click selects the patch under the cursor; a drag orbits.
    Select,
    /// A drag paints faces under the brush into the selected patch (a new
    /// one when none is selected); the right button orbits.
    Brush,
}

/// Patch tools (persisted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PatchSettings {
    /// The viewport's patch tool.
    pub tool: PatchTool,
    /// Brush radius in screen points.
    pub brush_radius: f32,
    /// Dihedral angle (degrees) above which auto-segmentation splits patches.
    pub segment_angle: f64,
}

impl Default for PatchSettings {
    fn default() -> Self {
        Self {
            tool: PatchTool::Select,
            brush_radius: 18.0,
            segment_angle: 30.0,
        }
    }
}

/// Everything that persists between sessions (eframe storage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Offset parameters.
    pub params: ParamsUi,
    /// Viewport display options.
    pub view: ViewSettings,
    /// Slice request.
    pub slice: SliceSettings,
    /// Most recently opened files, newest first.
    pub recent: Vec<PathBuf>,
    /// The open side-panel tab.
    pub tab: SideTab,
    /// Patch picking and painting.
    pub patch: PatchSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            params: ParamsUi::default(),
            view: ViewSettings::default(),
            slice: SliceSettings::default(),
            recent: Vec::new(),
            tab: SideTab::Slice,
            patch: PatchSettings::default(),
        }
    }
}

/// How many recent files are remembered.
const MAX_RECENT: usize = 8;

impl Settings {
    /// Puts `path` first in the recent-file list.
    pub fn push_recent(&mut self, path: PathBuf) {
        self.recent.retain(|p| p != &path);
        self.recent.insert(0, path);
        self.recent.truncate(MAX_RECENT);
    }
}

/// Live progress of the running step.
#[derive(Clone, Debug, Default)]
pub struct ProgressState {
    /// Step being computed (from 1), 0 before the first.
    pub step: usize,
    /// Steps planned.
    pub planned: usize,
    /// LM iteration within the step.
    pub iteration: usize,
    /// Last reported energy.
    pub energy: f64,
    /// (index, energy) of every LM iteration and step end, for the plot.
    pub energies: Vec<[f64; 2]>,
    /// Index of the first iteration of each step in `energies`.
    pub step_starts: Vec<f64>,
}

impl ProgressState {
    /// Folds one engine event into the state.
    pub fn apply(&mut self, event: &ProgressEvent) {
        match *event {
            ProgressEvent::StepStarted { step, planned, .. } => {
                self.step = step;
                self.planned = planned;
                self.iteration = 0;
                self.step_starts.push(self.energies.len() as f64);
            }
            ProgressEvent::Iteration {
                step,
                iteration,
                energy,
                accepted,
                ..
            } => {
                self.step = step;
                self.iteration = iteration;
                // Rejected trials are plotted too: they show where LM had to damp.
                if energy.is_finite() {
                    if accepted {
                        self.energy = energy;
                    }
                    self.energies.push([self.energies.len() as f64, energy]);
                }
            }
            ProgressEvent::StepFinished { step, energy, .. } => {
                self.step = step;
                if energy.is_finite() {
                    self.energy = energy;
                    self.energies.push([self.energies.len() as f64, energy]);
                }
            }
        }
    }
}

/// One part's controls (an assembly's per-part distance and fix).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PartControl {
    /// Its own distance, percent of the major axis; `None`: the run's.
    pub distance_percent: Option<f64>,
    /// It keeps its input position.
    pub fixed: bool,
}

/// The offset vertex under the cursor and what was measured of it.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexProbe {
    /// The history step it belongs to.
    pub step: usize,
    /// Vertex index (the input's and the offset's: they share connectivity).
    pub vertex: usize,
    /// Its position, model units.
    pub position: DVec3,
    /// Its distance to the input as `wnoffset check --distance-csv` gives
    /// it (to the mitered offset in the miter zone), model units.
    pub distance: f64,
    /// `distance` over the target distance.
    pub relative: f64,
    /// The input's smoothed winding number there.
    pub input_field: f64,
}

/// A failed load's offer to repair the file (`Message::Repairable`).
#[derive(Clone, Debug)]
pub struct RepairOffer {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: String,
    /// The repairs that would open it.
    pub repair: LoadRepair,
    /// The button's text.
    pub action: &'static str,
}

/// A slice ready to show: the grid and its texture.
pub struct SliceView {
    /// What the worker computed.
    pub result: SliceResult,
    /// The colour-mapped grid, contours included.
    pub texture: egui::TextureHandle,
}

/// The open document.
#[derive(Default)]
pub struct Document {
    /// File the input came from.
    pub path: Option<PathBuf>,
    /// The input mesh (model units).
    pub input: Option<Arc<TriMesh>>,
    /// Input feature edges as vertex pairs.
    pub feature_edges: Arc<Vec<[u32; 2]>>,
    /// Load warnings of the input.
    pub warnings: Vec<String>,
    /// Why the input is unsuitable for the field at the sigma it was loaded with
    /// (empty: suitable); the offset panel then offers to prepare it.
    pub unsuitable: Vec<String>,
    /// The preparation's summary when the input is a preparation.
    pub prepared: Option<String>,
    /// A file that failed to open and the repair that would open it.
    pub repair: Option<RepairOffer>,
    /// The offset vertex under the cursor (after the metrics of its step).
    pub probe: Option<VertexProbe>,
    /// Part id of every input face (an assembly's `.partid`).
    pub parts: Option<Arc<Vec<u32>>>,
    /// Per part: its own distance (percent of the major axis, the run's
    /// direction) and whether it stays fixed.
    pub part_controls: BTreeMap<u32, PartControl>,
    /// The direction the part distances were last sent with.
    pub parts_outward: Option<bool>,
    /// When Cancel was last sent to the worker.
    pub cancel_sent: Option<std::time::Instant>,
    /// When the worker last stopped running (its own timestamp).
    pub stopped_at: Option<std::time::Instant>,
    /// Positions after each completed step; entry 0 is the input.
    pub history: Vec<Arc<Vec<DVec3>>>,
    /// The step the viewport shows (index into `history`).
    pub shown_step: usize,
    /// Report of the run so far.
    pub report: Option<OffsetReport>,
    /// Whether the worker is running steps.
    pub running: bool,
    /// Whether the run has finished every planned step.
    pub done: bool,
    /// Progress of the current or last step.
    pub progress: ProgressState,
    /// The last slice.
    pub slice: Option<SliceView>,
    /// Whether a slice is being computed.
    pub slice_pending: bool,
    /// The last metrics.
    pub metrics: Option<MetricsResult>,
    /// Whether metrics are being computed.
    pub metrics_pending: bool,
    /// Errors to show (newest last).
    pub errors: Vec<String>,
    /// Bumped whenever the input mesh changes (GPU buffers follow it).
    pub input_version: u64,
    /// The selected patch, if any.
    pub selected_patch: Option<u32>,
    /// Patch id of every input face (loaded, auto-segmented or painted);
    /// `None` when the mesh has none yet.
    pub patches: Option<Vec<u32>>,
    /// Bumped whenever `patches` changes.
    pub patches_version: u64,
    /// Surface fits of the patches (worker), ascending id; empty until they arrive.
    pub patch_fits: Arc<Vec<PatchInfo>>,
    /// The `patches_version` the worker last received.
    pub patches_sent: u64,
    /// Bumped whenever `feature_edges` changes.
    pub features_version: u64,
    /// Patches marked for quadric regularization (kept here until the engine
    /// takes them).
    pub quadric_patches: BTreeSet<u32>,
    /// Ray casts against the input (built on the worker).
    pub caster: Option<Arc<RayCaster>>,
    /// Area of every input face.
    pub face_areas: Arc<Vec<f64>>,
    /// Whether an auto-segmentation is being computed.
    pub segment_pending: bool,
}

impl Document {
    /// The mesh at step `step` of the history, with the input's faces.
    pub fn mesh_at(&self, step: usize) -> Option<TriMesh> {
        let input = self.input.as_ref()?;
        let positions = self.history.get(step)?;
        Some(TriMesh {
            positions: positions.as_ref().clone(),
            faces: input.faces.clone(),
            patches: self.patches.clone(),
        })
    }

    /// Gives face `face` patch `id`; returns whether it changed.
    pub fn paint_face(&mut self, face: usize, id: u32) -> bool {
        let Some(p) = self.patches.as_mut().and_then(|p| p.get_mut(face)) else {
            return false;
        };
        let changed = *p != id;
        *p = id;
        changed
    }

    /// One row per patch, ascending id: faces and area, and the median signed
    /// distance of its vertices when metrics of the shown step exist.
    pub fn patch_rows(&self) -> Vec<PatchRow> {
        let Some(patches) = &self.patches else {
            return Vec::new();
        };
        let input = self.input.as_deref();
        let distances = self
            .metrics
            .as_ref()
            .filter(|m| m.step == self.shown_step)
            .map(|m| m.signed_distances.clone());
        let mut rows = BTreeMap::<u32, (PatchRow, Vec<u32>)>::new();
        for (f, &id) in patches.iter().enumerate() {
            let (row, verts) = rows.entry(id).or_insert_with(|| {
                (
                    PatchRow {
                        id,
                        faces: 0,
                        area: 0.0,
                        distance: None,
                        kind: None,
                        residual: None,
                    },
                    Vec::new(),
                )
            });
            row.faces += 1;
            row.area += self.face_areas.get(f).copied().unwrap_or(0.0);
            if distances.is_some()
                && let Some(face) = input.and_then(|m| m.faces.get(f))
            {
                verts.extend_from_slice(face);
            }
        }
        rows.into_values()
            .map(|(mut row, mut verts)| {
                if let Some(fit) = self.patch_fits.iter().find(|p| p.id == row.id) {
                    row.kind = fit.fit.map(|f| f.shape.kind().name());
                    row.residual = fit.relative_rms;
                }
                if let Some(d) = &distances {
                    verts.sort_unstable();
                    verts.dedup();
                    let mut v: Vec<f64> = verts
                        .iter()
                        .filter_map(|&i| d.get(i as usize).copied())
                        .filter(|x| x.is_finite())
                        .collect();
                    if !v.is_empty() {
                        v.sort_by(f64::total_cmp);
                        row.distance = Some(v[v.len() / 2]);
                    }
                }
                row
            })
            .collect()
    }
}

/// One line of the patch table.
#[derive(Clone, Debug, PartialEq)]
pub struct PatchRow {
    /// Patch id.
    pub id: u32,
    /// Faces in the patch.
    pub faces: usize,
    /// Total face area, model units squared.
    pub area: f64,
    /// Median signed distance of the patch's offset vertices to the input
    /// (from the metrics of the shown step), model units.
    pub distance: Option<f64>,
    /// Simplest surface kind that fits the patch (from the library's fits).
    pub kind: Option<&'static str>,
    /// RMS residual of that fit, relative to the major axis.
    pub residual: Option<f64>,
}

impl Document {
    /// Number of completed steps.
    pub fn steps_done(&self) -> usize {
        self.history.len().saturating_sub(1)
    }

    /// Whether an offset (at least one step) exists to show or save.
    pub fn has_offset(&self) -> bool {
        self.history.len() > 1
    }

    /// The history step the metrics are for: the one shown, or the first
    /// step while the input is shown.
    pub fn metrics_step(&self) -> usize {
        self.shown_step.max(1).min(self.steps_done())
    }

    /// The report File > Save report and `--report` write: the shape of
    /// `wnoffset offset --json` (`offset`, `prepared`, `metrics`), the
    /// metrics `null` until they are computed for the step shown. `None`
    /// before the first step.
    pub fn report_json(&self) -> Option<Result<String, serde_json::Error>> {
        let report = self.report.as_ref()?;
        let metrics = self
            .metrics
            .as_ref()
            .filter(|m| m.step == self.metrics_step())
            .map(|m| m.report.as_ref());
        Some(serde_json::to_string_pretty(&serde_json::json!({
            "input": self.path,
            "offset": report,
            "prepared": self.prepared,
            "metrics": metrics,
            "metrics_step": metrics.map(|_| self.metrics_step()),
        })))
    }
}

#[cfg(test)]
mod params_tests {
    use super::*;

    /// The panel's defaults are the engine's (what `wnoffset offset
    /// --distance 2%` runs with), expert options included.
    #[test]
    fn the_panel_defaults_are_the_engines() {
        let editor = ParamsUi::default().to_params();
        let engine = OffsetParams {
            distance: Distance::Relative(0.02),
            ..OffsetParams::default()
        };
        assert_eq!(editor, engine);
    }
}
