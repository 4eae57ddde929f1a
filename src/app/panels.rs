//! The editor's panels. Each `*_ui` function draws one part of the window
//! and pushes what the user asked for onto `actions`; nothing here computes.

use super::colormap::{ColorBy, ColorMap};
use super::shortcuts::{SHORTCUTS, Shortcut};
use super::state::{
    BRUSH_RADIUS_RANGE, Document, MeshStyle, ParamsUi, PatchRow, PatchTool, Settings, SideTab,
    SliceSettings, ViewSettings,
};
use super::worker::{Command, MIN_SLICE_RESOLUTION};
use crate::offset::{Distance, plan_steps, plane_step};
use eframe::egui;
use egui_plot::{Bar, BarChart, Line, Plot, PlotPoints, VLine};
use glam::DVec3;
use std::path::PathBuf;

/// Something a panel asks the app to do.
#[derive(Debug)]
pub enum Action {
    /// Forward a command to the worker.
    Worker(Command),
    /// Show the Open dialog.
    OpenDialog,
    /// Open this file.
    Open(PathBuf),
    /// Show the dialog to save the offset mesh.
    SaveMesh,
    /// Show the dialog to save the input (prepared, painted).
    SaveInput,
    /// Show the dialog to save the patch ids as a `.faceid` sidecar.
    SavePatches,
    /// Show the dialog to save the run's report as JSON.
    SaveReport,
    /// Save the padding layer between the input and the shown step (VTK).
    SaveLayer,
    /// Show the dialog to save a screenshot.
    SaveScreenshot,
    /// Frame the scene.
    FitView,
    /// Recompute the slice now.
    RefreshSlice,
    /// Measure the shown step.
    ComputeMetrics,
    /// Select the patch under the viewing ray `origin + t * direction`
    /// (none when it hits nothing).
    SelectAt {
        /// Ray origin (the eye).
        origin: DVec3,
        /// Ray direction, unit component along the view axis.
        direction: DVec3,
    },
    /// Paint the faces under the brush into the stroke's patch: those within
    /// `radius_per_depth * depth` of where the ray hits.
    PaintAt {
        /// Ray origin (the eye).
        origin: DVec3,
        /// Ray direction, unit component along the view axis.
        direction: DVec3,
        /// Brush radius in model units per unit of depth.
        radius_per_depth: f64,
    },
    /// The brush was released: hand the painted patches to the worker.
    EndStroke,
    /// Split the input into patches at its feature edges.
    AutoSegment,
    /// Make the free slice plane face the camera.
    PlaneFromView,
    /// Close the window.
    Quit,
    /// Edit > Undo.
    Undo,
    /// Edit > Redo.
    Redo,
    /// Open the Help window.
    ShowHelp,
    /// Pick a patch tool.
    SetTool(PatchTool),
    /// Scale the brush radius by this factor.
    ScaleBrush(f32),
}

/// The File, Edit, View and Help menus; `undo`: whether there is something
/// to undo and to redo.
pub fn menu_bar_ui(
    ui: &mut egui::Ui,
    settings: &mut Settings,
    doc: &Document,
    undo: (bool, bool),
    actions: &mut Vec<Action>,
) {
    egui::MenuBar::new().ui(ui, |ui| {
        ui.menu_button("File", |ui| {
            if ui.button("Open…").clicked() {
                actions.push(Action::OpenDialog);
            }
            ui.menu_button("Open recent", |ui| {
                if settings.recent.is_empty() {
                    ui.label("(none yet)");
                }
                for path in &settings.recent {
                    if ui.button(path.display().to_string()).clicked() {
                        actions.push(Action::Open(path.clone()));
                    }
                }
            });
            ui.separator();
            if ui
                .add_enabled(doc.has_offset(), egui::Button::new("Save offset mesh…"))
                .on_hover_text(
                    "OBJ (with the patches as groups), PLY, STL or OFF, by the extension",
                )
                .clicked()
            {
                actions.push(Action::SaveMesh);
            }
            if ui
                .add_enabled(doc.input.is_some(), egui::Button::new("Save input mesh…"))
                .on_hover_text(
                    "the input as the editor holds it: prepared, with the painted patches \
                     (as OBJ groups)",
                )
                .clicked()
            {
                actions.push(Action::SaveInput);
            }
            if ui
                .add_enabled(
                    doc.patches.is_some(),
                    egui::Button::new("Save patches .faceid…"),
                )
                .on_hover_text(
                    "one patch id per line, in face order, beside a mesh of the same stem",
                )
                .clicked()
            {
                actions.push(Action::SavePatches);
            }
            if ui
                .add_enabled(
                    doc.has_offset(),
                    egui::Button::new("Save padding layer VTK…"),
                )
                .on_hover_text(
                    "prisms between consecutive steps, input to the shown step \
                     (one cell layer per step; hexahedra need a quad input)",
                )
                .clicked()
            {
                actions.push(Action::SaveLayer);
            }
            if ui
                .add_enabled(doc.report.is_some(), egui::Button::new("Save report JSON…"))
                .clicked()
            {
                actions.push(Action::SaveReport);
            }
            if ui.button("Save screenshot PNG…").clicked() {
                actions.push(Action::SaveScreenshot);
            }
            ui.separator();
            if ui.button("Quit").clicked() {
                actions.push(Action::Quit);
            }
        });
        ui.menu_button("Edit", |ui| {
            let shortcut = |s: Shortcut| {
                SHORTCUTS
                    .iter()
                    .find(|(w, _, _)| *w == s)
                    .map(|(_, keys, _)| ui.ctx().format_shortcut(keys))
                    .unwrap_or_default()
            };
            let (undo_text, redo_text) = (shortcut(Shortcut::Undo), shortcut(Shortcut::Redo));
            if ui
                .add_enabled(undo.0, egui::Button::new("Undo").shortcut_text(undo_text))
                .clicked()
            {
                actions.push(Action::Undo);
            }
            if ui
                .add_enabled(undo.1, egui::Button::new("Redo").shortcut_text(redo_text))
                .clicked()
            {
                actions.push(Action::Redo);
            }
        });
        ui.menu_button("View", |ui| {
            view_options_ui(ui, &mut settings.view);
            if ui.button("Fit view").clicked() {
                actions.push(Action::FitView);
            }
        });
        ui.menu_button("Help", |ui| {
            if ui.button("Keyboard shortcuts and mouse").clicked() {
                actions.push(Action::ShowHelp);
            }
        });
        ui.separator();
        match &doc.path {
            Some(p) => ui.label(p.display().to_string()),
            None => ui.label("no file open"),
        };
    });
}

fn mesh_style_ui(ui: &mut egui::Ui, name: &str, style: &mut MeshStyle) {
    ui.horizontal(|ui| {
        ui.checkbox(&mut style.visible, name);
        ui.checkbox(&mut style.translucent, "translucent");
        ui.checkbox(&mut style.wireframe, "wireframe");
    });
}

/// Display toggles of the viewport.
pub fn view_options_ui(ui: &mut egui::Ui, view: &mut ViewSettings) {
    mesh_style_ui(ui, "input (red)", &mut view.input);
    mesh_style_ui(ui, "offset (blue)", &mut view.offset);
    ui.checkbox(&mut view.feature_edges, "feature edges");
    ui.checkbox(&mut view.patch_colors, "patch colours");
    ui.checkbox(
        &mut view.highlight_intersections,
        "highlight self-intersections",
    );
    ui.checkbox(&mut view.show_plane, "slice plane");
    ui.horizontal(|ui| {
        egui::ComboBox::new("color-by", "colour by")
            .selected_text(view.color_by.name())
            .show_ui(ui, |ui| {
                for by in ColorBy::ALL {
                    ui.selectable_value(&mut view.color_by, by, by.name());
                }
            })
            .response
            .on_hover_text("colours the offset's vertices once its step is measured (Metrics tab)");
    });
    ui.horizontal(|ui| {
        egui::ComboBox::new("color-map", "colour map")
            .selected_text(view.color_map.name())
            .show_ui(ui, |ui| {
                for map in ColorMap::ALL {
                    ui.selectable_value(&mut view.color_map, map, map.name());
                }
            });
    });
    ui.separator();
    ui.horizontal(|ui| {
        ui.label("theme");
        ui.selectable_value(&mut view.light_theme, false, "dark");
        ui.selectable_value(&mut view.light_theme, true, "light");
    });
    ui.checkbox(&mut view.frame_times, "debug: frame times")
        .on_hover_text("the UI's build time and the interval between frames, in the status bar");
}

/// What the parameters mean in a mesh with major axis `major` (model units):
/// the hover texts' figures.
struct ParamFigures {
    /// Sigma in model units.
    sigma: f64,
    /// The distance, model units (unsigned).
    distance: f64,
    /// How far one full step moves a plane, model units.
    step: f64,
    /// Steps planned for the distance.
    steps: usize,
}

impl ParamFigures {
    fn of(p: &ParamsUi, major: f64) -> Self {
        let distance = if p.percent {
            p.distance / 100.0 * major
        } else {
            p.distance
        };
        let relative = distance / major.max(f64::MIN_POSITIVE);
        Self {
            sigma: p.sigma * major,
            distance,
            step: plane_step(p.sigma, p.o_hat).abs() * major,
            steps: plan_steps(relative, p.sigma, p.o_hat).len(),
        }
    }
}

/// Offset parameters, with hover texts in the open mesh's units (`major`:
/// its major axis); returns whether any changed.
pub fn parameters_ui(ui: &mut egui::Ui, p: &mut ParamsUi, major: Option<f64>) -> bool {
    let before = p.clone();
    let figures = major.map(|m| ParamFigures::of(p, m));
    let in_units = |text: &str, figure: &dyn Fn(&ParamFigures) -> String| match &figures {
        Some(f) => format!("{text}\n\n{}", figure(f)),
        None => text.to_string(),
    };
    let distance_help = in_units(
        "How far the offset surface lies from the input: a percentage of the bounding \
         box's longest side, or model units (abs).",
        &|f| format!("Here: {:.6} model units.", f.distance),
    );
    let sigma_help = in_units(
        "Width of the Gaussian that smooths the winding number, relative to the major \
         axis: the scale below which the offset rounds nothing off. Smaller keeps finer \
         detail but needs finer triangles (about 3 sigma long) and more steps.",
        &|f| format!("Here: sigma = {:.6} model units.", f.sigma),
    );
    let o_hat_help = in_units(
        "Expected offset per step: the field value one step moves the surface by (the \
         paper's o-hat; at most 0.45). Larger means fewer, longer steps.",
        &|f| {
            format!(
                "Here one step moves a plane {:.6} model units; the distance takes {} steps.",
                f.step, f.steps
            )
        },
    );
    egui::Grid::new("params").num_columns(2).show(ui, |ui| {
        // Every control is labelled by its row name (screen readers, kittest queries).
        let label = |ui: &mut egui::Ui, text: &str| ui.label(text).id;
        let id = label(ui, "distance");
        ui.horizontal(|ui| {
            let speed = if p.percent { 0.05 } else { 0.001 };
            ui.add(
                egui::DragValue::new(&mut p.distance)
                    .speed(speed)
                    .range(0.0..=f64::MAX),
            )
            .labelled_by(id)
            .on_hover_text(&distance_help);
            ui.selectable_value(&mut p.percent, true, "%")
                .on_hover_text("percent of the major axis");
            ui.selectable_value(&mut p.percent, false, "abs")
                .on_hover_text("model units");
        });
        ui.end_row();
        label(ui, "direction");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut p.outward, true, "outward")
                .on_hover_text("along the face normals (grows a closed part)");
            ui.selectable_value(&mut p.outward, false, "inward")
                .on_hover_text("against the face normals (shrinks a closed part)");
        });
        ui.end_row();
        let id = label(ui, "sigma (rel.)");
        ui.add(
            egui::DragValue::new(&mut p.sigma)
                .speed(0.0005)
                .range(1e-4..=0.2),
        )
        .labelled_by(id)
        .on_hover_text(&sigma_help);
        ui.end_row();
        let id = label(ui, "o_hat");
        ui.add(egui::Slider::new(&mut p.o_hat, 0.01..=0.45))
            .labelled_by(id)
            .on_hover_text(&o_hat_help);
        ui.end_row();
        label(ui, "sharp features");
        ui.horizontal(|ui| {
            ui.checkbox(&mut p.sharp, "on").on_hover_text(
                "Keep the input's dihedral angles at feature edges (the paper's sharp term)",
            );
            ui.add_enabled(
                p.sharp,
                egui::DragValue::new(&mut p.sharp_weight)
                    .speed(0.05)
                    .range(0.0..=100.0)
                    .prefix("weight "),
            )
            .on_hover_text(
                "Weight of the sharp-feature rows against the field rows (no unit: both \
                 are lengths); 1 is the default of `wnoffset offset`",
            );
        });
        ui.end_row();
        let id = label(ui, "feature angle");
        ui.add(egui::Slider::new(&mut p.feature_angle, 0.0..=180.0).suffix("°"))
            .labelled_by(id)
            .on_hover_text(
                "Edges whose faces meet at a dihedral angle sharper than this are feature \
                 edges (when the mesh has no patches; otherwise patch boundaries are), degrees",
            );
        ui.end_row();
        label(ui, "relaxation");
        ui.checkbox(&mut p.relax, "on").on_hover_text(
            "After each solve, slide vertices along the surface to even out the triangles \
             (feature lines and corners stay)",
        );
        ui.end_row();
        label(ui, "scheme");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut p.forward, false, "backward")
                .on_hover_text(
                    "The field of the new surface at the old one (the paper's default): \
                     each step moves the surface by the expected offset",
                );
            ui.selectable_value(&mut p.forward, true, "forward")
                .on_hover_text("The old surface's field at the new surface (paper IV-B)");
        });
        ui.end_row();
        label(ui, "start");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut p.miter_start, false, "previous mesh")
                .on_hover_text(
                    "Each step's solve starts from the previous step's mesh (the paper's)",
                );
            ui.selectable_value(&mut p.miter_start, true, "miter")
                .on_hover_text(
                    "Each step's solve starts from its sharp offset where that is embedded",
                );
        });
        ui.end_row();
        label(ui, "creases");
        ui.horizontal(|ui| {
            ui.selectable_value(&mut p.surface_miter, false, "facets")
                .on_hover_text("Miter where the facets' planes meet: keeps their dihedral angles");
            ui.selectable_value(&mut p.surface_miter, true, "surfaces")
                .on_hover_text(
                    "Miter where the patches' fitted planes, cylinders, cones and spheres meet: \
                 the exact offset of a CAD part, but the facets at a crease turn",
                );
        });
        ui.end_row();
        label(ui, "advanced");
        advanced_ui(ui, &mut p.expert);
        ui.end_row();
        label(ui, "prepare");
        ui.checkbox(&mut p.prepare_unsuitable, "unsuitable input")
            .on_hover_text(
                "Run first prepares an input the field cannot resolve (needles, part-long \
                 edges: see the banner above), as `wnoffset offset` does; off offsets it as it \
                 is, like `--no-prepare`",
            );
        ui.end_row();
    });
    *p != before
}

/// An assembly's parts (from its `.partid`): each part's own distance and
/// whether it stays fixed; changes go to the worker for the next Reset.
pub fn parts_ui(ui: &mut egui::Ui, doc: &mut Document, outward: bool, actions: &mut Vec<Action>) {
    let Some(parts) = doc.parts.clone() else {
        return;
    };
    let mut faces: std::collections::BTreeMap<u32, usize> = Default::default();
    for &p in parts.iter() {
        *faces.entry(p).or_default() += 1;
    }
    let before = doc.part_controls.clone();
    egui::CollapsingHeader::new(format!("parts ({})", faces.len()))
        .id_salt("parts")
        .show(ui, |ui| {
            ui.small("own distance (% of the major axis) and fix, per part; applied at Reset");
            egui::Grid::new("parts-grid").num_columns(4).show(ui, |ui| {
                for (&id, &n) in &faces {
                    let c = doc.part_controls.entry(id).or_default();
                    ui.label(format!("part {id}"));
                    ui.small(format!("{n} faces"));
                    let mut own = c.distance_percent.is_some();
                    ui.horizontal(|ui| {
                        ui.checkbox(&mut own, "own");
                        let mut d = c.distance_percent.unwrap_or(1.0);
                        ui.add_enabled(
                            own,
                            egui::DragValue::new(&mut d)
                                .speed(0.05)
                                .range(0.0..=f64::MAX)
                                .suffix(" %"),
                        );
                        c.distance_percent = own.then_some(d);
                    });
                    ui.checkbox(&mut c.fixed, "fixed")
                        .on_hover_text("the part keeps its input position (`--fix`)");
                    ui.end_row();
                }
            });
        });
    if doc.part_controls != before || doc.parts_outward != Some(outward) {
        doc.parts_outward = Some(outward);
        let sign = if outward { 1.0 } else { -1.0 };
        let distances = doc
            .part_controls
            .iter()
            .filter_map(|(&id, c)| {
                Some((id, Distance::Relative(sign * c.distance_percent? / 100.0)))
            })
            .collect();
        let fixed = doc
            .part_controls
            .iter()
            .filter(|(_, c)| c.fixed)
            .map(|(&id, _)| id)
            .collect();
        actions.push(Action::Worker(Command::SetPartControls {
            distances,
            fixed,
        }));
    }
}

/// The engine's expert options, collapsed by default.
fn advanced_ui(ui: &mut egui::Ui, e: &mut crate::app::state::ExpertParams) {
    ui.collapsing("expert options", |ui| {
        ui.checkbox(&mut e.quadric_auto, "quadric: every quadric patch")
            .on_hover_text(
                "hold each curved patch that is a sphere, cylinder, cone or quadric already on \
                 its fit (`--quadric auto`); patches marked in the Patches tab replace this",
            );
        ui.add(
            egui::DragValue::new(&mut e.quadric_weight)
                .speed(0.05)
                .range(0.0..=1e3)
                .prefix("quadric weight "),
        )
        .on_hover_text("weight of the quadric rows against the field rows (`--quadric-weight`)");
        ui.add(
            egui::DragValue::new(&mut e.relax_passes)
                .range(0..=100)
                .prefix("relax passes "),
        )
        .on_hover_text("tangential relaxation passes after each solve (`--relax-passes`)");
        ui.checkbox(&mut e.compensate, "compensating step")
            .on_hover_text(format!(
                "up to two more steps when the measured distance (where the exact offset has \
                 surface) misses the target by over {}%",
                100.0 * crate::offset::COMPENSATE_ABOVE
            ));
        ui.checkbox(&mut e.untangle, "untangle guard")
            .on_hover_text("shorten each step around any self-intersection or fold it made");
        ui.checkbox(&mut e.crease_targets, "crease targets")
            .on_hover_text("field rows aim at the field of the step's sharp (mitered) offset");
        ui.add(
            egui::DragValue::new(&mut e.held_relax_passes)
                .range(0..=100)
                .prefix("held relax passes "),
        )
        .on_hover_text(
            "extra relaxation around the vertices the guard held (`--held-relax-passes`)",
        );
        ui.add(
            egui::DragValue::new(&mut e.held_shape_iterations)
                .range(0..=200)
                .prefix("held shape iterations "),
        )
        .on_hover_text("shape-solve iterations around held vertices (`--held-shape-iterations`)");
        ui.add(
            egui::DragValue::new(&mut e.sliver_angle)
                .speed(0.5)
                .range(0.0..=30.0)
                .suffix("°")
                .prefix("sliver angle "),
        )
        .on_hover_text(
            "faces with a smaller angle are repaired after each step (`--sliver-angle`), degrees",
        );
        if ui.button("engine defaults").clicked() {
            *e = crate::app::state::ExpertParams::default();
        }
    });
}

/// The banner of a file that failed to open, with the repair that opens it.
pub fn repair_ui(ui: &mut egui::Ui, doc: &mut Document, actions: &mut Vec<Action>) {
    let Some(offer) = doc.repair.clone() else {
        return;
    };
    ui.group(|ui| {
        let name = offer.path.file_name().map_or_else(
            || offer.path.display().to_string(),
            |n| n.to_string_lossy().into(),
        );
        ui.colored_label(
            egui::Color32::from_rgb(230, 160, 40),
            format!("{name} could not be opened as it is:"),
        );
        ui.label(&offer.problem);
        ui.horizontal(|ui| {
            if ui
                .button(offer.action)
                .on_hover_text(
                    "the repair `wnoffset offset` applies by default (--weld with the \
                     suggested distance, --fix-orientation)",
                )
                .clicked()
            {
                actions.push(Action::Worker(Command::LoadRepaired {
                    path: offer.path.clone(),
                    repair: offer.repair,
                }));
                doc.repair = None;
            }
            if ui.button("Dismiss").clicked() {
                doc.repair = None;
            }
        });
    });
}

/// The banner offering `mesh::prepare` when the input is unsuitable, with why.
pub fn suitability_ui(ui: &mut egui::Ui, doc: &Document, actions: &mut Vec<Action>) {
    if doc.input.is_none() || doc.unsuitable.is_empty() {
        return;
    }
    ui.group(|ui| {
        let (title, note) = if doc.prepared.is_some() {
            (
                "The prepared mesh is still flagged:",
                "Run offsets it as it is (it is not prepared twice).",
            )
        } else {
            (
                "This mesh is unsuitable for the field:",
                "Run prepares it first unless \"prepare unsuitable input\" is off.",
            )
        };
        ui.colored_label(egui::Color32::from_rgb(230, 160, 40), title);
        for reason in &doc.unsuitable {
            ui.label(format!("• {reason}"));
        }
        ui.label(note);
        if ui
            .add_enabled(!doc.running, egui::Button::new("Prepare"))
            .on_hover_text(
                "weld, orient, and remesh to edges of 3 sigma keeping feature edges and \
                 corners (as `wnoffset prepare`); resets the run",
            )
            .clicked()
        {
            actions.push(Action::Worker(Command::Prepare));
        }
    });
}

/// Run / Step / Pause / Cancel / Reset.
pub fn run_controls_ui(ui: &mut egui::Ui, doc: &Document, actions: &mut Vec<Action>) {
    let has_mesh = doc.input.is_some();
    ui.horizontal(|ui| {
        let idle = has_mesh && !doc.running;
        if ui
            .add_enabled(idle && !doc.done, egui::Button::new("Run"))
            .clicked()
        {
            actions.push(Action::Worker(Command::Run));
        }
        if ui
            .add_enabled(idle && !doc.done, egui::Button::new("Step"))
            .clicked()
        {
            actions.push(Action::Worker(Command::Step));
        }
        if ui
            .add_enabled(doc.running, egui::Button::new("Pause"))
            .clicked()
        {
            actions.push(Action::Worker(Command::Pause));
        }
        if ui
            .add_enabled(doc.running, egui::Button::new("Cancel"))
            .clicked()
        {
            actions.push(Action::Worker(Command::Cancel));
        }
        if ui
            .add_enabled(has_mesh, egui::Button::new("Reset"))
            .clicked()
        {
            actions.push(Action::Worker(Command::Reset));
        }
    });
    if doc.steps_done() > 0 {
        ui.small("Parameter changes apply after Reset.");
    }
}

/// Progress bar (step k of n, LM iteration, energy) and the energy plot.
pub fn progress_ui(ui: &mut egui::Ui, doc: &Document) {
    let p = &doc.progress;
    let planned = p.planned.max(doc.steps_done()).max(1);
    let fraction = doc.steps_done() as f32 / planned as f32;
    let text = if doc.running {
        format!(
            "step {} of {} · LM iteration {} · energy {:.4e}",
            p.step, planned, p.iteration, p.energy
        )
    } else if doc.done && doc.report.as_ref().is_some_and(|r| r.stalled) {
        // The engine gave up: say so, or "done" reads as "reached the target".
        format!(
            "stopped after {} steps: the surface could not move on without self-intersections",
            doc.steps_done()
        )
    } else if doc.done {
        format!("done: {} steps · energy {:.4e}", doc.steps_done(), p.energy)
    } else {
        format!("{} of {} steps done", doc.steps_done(), p.planned)
    };
    ui.add(
        egui::ProgressBar::new(fraction)
            .text(text)
            .animate(doc.running),
    );
    ui.label("energy per LM iteration, over its step's first (log10)")
        .on_hover_text(
            "Each step starts from a new target, so its energy starts high and falls: \
             the curve of a step that converges ends well below 0. Rejected trials \
             (the solver damping) show as points above the curve.",
        );
    Plot::new("energy-plot")
        .height(140.0)
        .allow_scroll(false)
        .allow_zoom(false)
        .allow_drag(false)
        .show(ui, |plot| {
            for (i, points) in relative_energies(p).into_iter().enumerate() {
                plot.line(
                    Line::new(format!("step {}", i + 1), PlotPoints::from(points))
                        .color(egui::Color32::LIGHT_BLUE),
                );
            }
            for (i, &s) in p.step_starts.iter().enumerate().skip(1) {
                plot.vline(
                    VLine::new(format!("step {}", i + 1), s).color(egui::Color32::from_gray(120)),
                );
            }
        });
}

/// Per step, its iterations' `log10(energy / the step's first energy)`.
/// Why relative: the steps' energies differ by orders of magnitude (each
/// measures the distance to its own target), so on one absolute axis every
/// step but the largest reads as flat, and the run as climbing.
fn relative_energies(p: &crate::app::state::ProgressState) -> Vec<Vec<[f64; 2]>> {
    let mut bounds: Vec<usize> = p.step_starts.iter().map(|&s| s as usize).collect();
    bounds.push(p.energies.len());
    bounds
        .windows(2)
        .filter_map(|w| {
            let run = p.energies.get(w[0]..w[1])?;
            let first = run.first()?[1];
            (first > 0.0).then(|| {
                run.iter()
                    .filter(|e| e[1] > 0.0)
                    .map(|e| [e[0], (e[1] / first).log10()])
                    .collect()
            })
        })
        .collect()
}

/// Slider to scrub through the step history; returns whether the shown step changed.
pub fn history_ui(
    ui: &mut egui::Ui,
    doc: &mut Document,
    follow: &mut bool,
    actions: &mut Vec<Action>,
) -> bool {
    let before = doc.shown_step;
    let last = doc.steps_done();
    ui.horizontal(|ui| {
        let id = ui.label("show step").id;
        ui.add_enabled(last > 0, egui::Slider::new(&mut doc.shown_step, 0..=last))
            .labelled_by(id);
        ui.checkbox(follow, "latest");
    });
    let earlier = !*follow && doc.shown_step < last && !doc.running;
    if ui
        .add_enabled(earlier, egui::Button::new("Continue from this step"))
        .on_hover_text(
            "Forget the steps after the one shown; Run or Step then goes on from it \
             (Ctrl+Z does not bring the forgotten steps back)",
        )
        .clicked()
    {
        actions.push(Action::Worker(Command::ContinueFrom(doc.shown_step)));
    }
    if *follow {
        doc.shown_step = last;
    }
    doc.shown_step = doc.shown_step.min(last);
    doc.shown_step != before
}

/// Tabs of the right-hand side panel.
pub fn side_tabs_ui(ui: &mut egui::Ui, tab: &mut SideTab) {
    ui.horizontal(|ui| {
        ui.selectable_value(tab, SideTab::Slice, "Field slice");
        ui.selectable_value(tab, SideTab::Metrics, "Metrics");
        ui.selectable_value(tab, SideTab::Patches, "Patches");
    });
    ui.separator();
}

/// Slice plane controls; returns whether the request changed.
pub fn slice_controls_ui(
    ui: &mut egui::Ui,
    s: &mut SliceSettings,
    actions: &mut Vec<Action>,
) -> bool {
    let before = s.clone();
    ui.horizontal(|ui| {
        ui.label("plane");
        for (i, name) in ["x", "y", "z"].into_iter().enumerate() {
            if ui.selectable_label(!s.free && s.axis == i, name).clicked() {
                s.axis = i;
                s.free = false;
            }
        }
        ui.selectable_value(&mut s.free, true, "free");
        let id = ui.label("position").id;
        ui.add(egui::Slider::new(&mut s.at, 0.0..=1.0))
            .labelled_by(id);
    });
    if s.free {
        ui.horizontal(|ui| {
            ui.label("normal");
            for (i, name) in ["nx", "ny", "nz"].into_iter().enumerate() {
                ui.add(
                    egui::DragValue::new(&mut s.normal[i])
                        .speed(0.01)
                        .range(-1.0..=1.0)
                        .prefix(format!("{name} ")),
                );
            }
            if ui
                .button("from view")
                .on_hover_text("the plane faces the camera")
                .clicked()
            {
                actions.push(Action::PlaneFromView);
            }
        });
        if s.normal.iter().all(|&c| c == 0.0) {
            ui.colored_label(
                egui::Color32::from_rgb(255, 90, 90),
                "the normal needs a direction",
            );
        }
    }
    ui.horizontal(|ui| {
        ui.label("W of");
        ui.selectable_value(&mut s.of_current, false, "input");
        ui.selectable_value(&mut s.of_current, true, "current mesh");
        ui.add(
            egui::DragValue::new(&mut s.resolution)
                .range(MIN_SLICE_RESOLUTION..=1024)
                .prefix("res "),
        );
        if ui
            .button("Refresh")
            .on_hover_text("recompute the slice")
            .clicked()
        {
            actions.push(Action::RefreshSlice);
        }
    });
    ui.horizontal(|ui| {
        let id = ui.label("levels").id;
        let mut text = s
            .levels
            .iter()
            .map(|l| format!("{l}"))
            .collect::<Vec<_>>()
            .join(", ");
        let edit = ui
            .add(egui::TextEdit::singleline(&mut text).desired_width(110.0))
            .labelled_by(id)
            .on_hover_text(
                "W levels traced as contours (comma-separated, in (0, 1)); the target's \
                 level is always traced, in green",
            );
        if edit.changed() {
            // Half-typed entries are skipped, not refused.
            s.levels = text
                .split(',')
                .filter_map(|t| t.trim().parse::<f64>().ok())
                .filter(|l| (0.0..=1.0).contains(l))
                .collect();
        }
        egui::ComboBox::new("slice-map", "map")
            .selected_text(s.color_map.name())
            .show_ui(ui, |ui| {
                for map in ColorMap::ALL {
                    ui.selectable_value(&mut s.color_map, map, map.name());
                }
            });
    });
    ui.checkbox(&mut s.cut, "cut the meshes at the plane")
        .on_hover_text("hides what lies on the normal's side of the plane; Shift+drag in the view moves the plane");
    *s != before && s.normal.iter().any(|&c| c != 0.0)
}

/// The slice image, its colour bar and the value under the cursor.
pub fn slice_view_ui(ui: &mut egui::Ui, doc: &Document, colorbar: &egui::TextureHandle) {
    let Some(view) = &doc.slice else {
        ui.label(if doc.slice_pending {
            "computing slice…"
        } else {
            "no slice yet"
        });
        return;
    };
    let grid = &view.result.grid;
    let width = ui.available_width().max(64.0);
    let aspect = grid.height as f32 / grid.width.max(1) as f32;
    let size = egui::vec2(
        width,
        (width * aspect).min(ui.available_height() - 90.0).max(64.0),
    );
    let size = egui::vec2(size.y / aspect.max(1e-3), size.y).min(egui::vec2(width, size.y));
    let response = ui.add(egui::Image::new((view.texture.id(), size)).sense(egui::Sense::hover()));
    // Contours as lines over the image (sample (col, row) at the centre of its pixel).
    let to_image = |[c, r]: [f64; 2]| {
        let x = (c + 0.5) / grid.width.max(1) as f64;
        let y = 1.0 - (r + 0.5) / grid.height.max(1) as f64;
        response.rect.min + egui::vec2(x as f32, y as f32) * response.rect.size()
    };
    for line in &view.result.contours {
        let color = if line.target {
            egui::Color32::from_rgb(0, 170, 0)
        } else {
            egui::Color32::BLACK
        };
        for [a, b] in &line.grid_segments {
            ui.painter()
                .line_segment([to_image(*a), to_image(*b)], egui::Stroke::new(1.5, color));
        }
    }
    let hover = response
        .hover_pos()
        .and_then(|pos| {
            let uv = (pos - response.rect.min) / response.rect.size();
            let col = (uv.x * grid.width as f32).floor() as isize;
            // Image rows run top-down, grid rows bottom-up.
            let row = grid.height as isize - 1 - (uv.y * grid.height as f32).floor() as isize;
            let inside =
                (0..grid.width as isize).contains(&col) && (0..grid.height as isize).contains(&row);
            inside.then_some((col as usize, row as usize))
        })
        .map(|(c, r)| (grid.point(c, r), grid.value(c, r)));
    ui.add(egui::Image::new((colorbar.id(), egui::vec2(size.x, 12.0))));
    ui.horizontal(|ui| {
        ui.small("0");
        ui.add_space((size.x / 2.0 - 20.0).max(0.0));
        ui.small("0.5");
        ui.add_space((size.x / 2.0 - 40.0).max(0.0));
        ui.small("1");
    });
    let levels: Vec<String> = view
        .result
        .contours
        .iter()
        .filter(|c| !c.target)
        .map(|c| format!("{}", c.level))
        .collect();
    ui.small(format!(
        "black: W = {} · green: target W = {:.4}{} · {}",
        if levels.is_empty() {
            "(none)".to_string()
        } else {
            levels.join(", ")
        },
        view.result.target_level,
        if (1e-3..=1.0 - 1e-3).contains(&view.result.target_level) {
            ""
        } else {
            " (too close to 0/1 to draw: widen sigma)"
        },
        if doc.slice_pending { "updating…" } else { "" }
    ));
    match hover {
        Some((p, w)) => ui.label(format!("W({:.4}, {:.4}, {:.4}) = {:.5}", p.x, p.y, p.z, w)),
        None => ui.label("hover the slice for W"),
    };
}

/// Metrics of the shown step and the distance histogram.
pub fn metrics_ui(ui: &mut egui::Ui, doc: &Document, actions: &mut Vec<Action>) {
    ui.horizontal(|ui| {
        if ui
            .add_enabled(
                doc.has_offset() && !doc.metrics_pending,
                egui::Button::new("Compute metrics"),
            )
            .clicked()
        {
            actions.push(Action::ComputeMetrics);
        }
        if doc.metrics_pending {
            ui.spinner();
        }
    });
    let Some(m) = &doc.metrics else {
        ui.label("no metrics yet (run a step, then compute)");
        return;
    };
    egui::Grid::new("metrics")
        .striped(true)
        .num_columns(2)
        .show(ui, |ui| {
            let mut row = |k: &str, v: String| {
                ui.label(k);
                ui.label(v);
                ui.end_row();
            };
            let r = m.report.as_ref();
            let kept = r.dihedral.kept.clone().unwrap_or_default();
            let vs_offset = r.dihedral.vs_offset_kept.clone().unwrap_or_default();
            let (unsqueezed_deg, squeezed) = r.unsqueezed_quality.as_ref().map_or(
                (r.output_quality.min_angle_deg, 0),
                |u| (u.quality.min_angle_deg, u.squeezed_faces),
            );
            row("measured step", m.step.to_string());
            row(
                "self-intersections",
                format!(
                    "{} pairs, {} faces",
                    r.self_intersections.num_pairs,
                    r.self_intersections.faces.len()
                ),
            );
            row("flipped faces", r.flipped_faces.count.to_string());
            row(
                "dihedral deviation",
                format!(
                    "mean {:.2}°, p95 {:.2}° ({} edges)",
                    r.dihedral.mean_deg, r.dihedral.p95_deg, r.dihedral.edges
                ),
            );
            row(
                "  kept creases",
                format!(
                    "mean {:.2}°, p95 {:.2}° ({} the exact offset keeps, {} it swallows)",
                    kept.mean_deg, kept.p95_deg, kept.edges, kept.left_out
                ),
            );
            row(
                "  vs the exact offset",
                format!(
                    "mean {:.2}°, p95 {:.2}° (kept creases, against the angle the exact offset has there)",
                    vs_offset.mean_deg, vs_offset.p95_deg
                ),
            );
            if let Some(c) = r.dihedral.curves.first() {
                let centre = |k: usize| 0.5 * (c.min[k] + c.max[k]);
                row(
                    "  worst curve",
                    format!(
                        "{:.2}° of the mean: {} edges ({} kept), mean {:.2}°, around ({:.3}, {:.3}, {:.3})",
                        c.share_deg,
                        c.edges,
                        c.kept.unwrap_or(0),
                        c.mean_deg,
                        centre(0),
                        centre(1),
                        centre(2)
                    ),
                );
            }
            row("min angle", format!("{:.2}°", r.output_quality.min_angle_deg));
            row(
                "  unsqueezed",
                format!(
                    "{:.2}° (without the {} faces beside swallowed creases)",
                    unsqueezed_deg, squeezed
                ),
            );
            row("target distance", format!("{:.5}", m.target));
            row(
                "smooth median",
                r.distance
                    .smooth
                    .summary
                    .as_ref()
                    .map_or("-".into(), |d| format!("{:.5}", d.median)),
            );
            if let Some(k) = &r.distance.smooth_kept {
                row(
                    "  kept surface",
                    k.stats.relative.as_ref().map_or("-".into(), |r| {
                        format!(
                            "p05 {:.3} .. p95 {:.3} of the target (without the {} smooth vertices the exact offset has no surface for)",
                            r.p05, r.p95, k.left_out
                        )
                    }),
                );
            }
        });
    // Over the target, so that 1 is the goal whatever the part's size (an
    // inward offset's negative distances read as positive shares).
    let scale = if m.target != 0.0 { 1.0 / m.target } else { 1.0 };
    ui.label("distance to the input / target (smooth: blue, feature: orange)");
    let bars = |h: &crate::metrics::Histogram, shift: f64, color: egui::Color32, name: &str| {
        let w = h.bin_width() * scale;
        let lo = h.lo * scale;
        let items: Vec<Bar> = h
            .counts
            .iter()
            .enumerate()
            .map(|(i, &c)| {
                Bar::new(lo + (i as f64 + 0.25 + shift) * w, c as f64).width(0.5 * w.abs())
            })
            .collect();
        BarChart::new(name, items).color(color)
    };
    // As wide as the panel shows, not as the widest row of the scrolled table.
    let visible = (ui.clip_rect().right() - ui.cursor().left() - 8.0).max(120.0);
    Plot::new("distance-histogram")
        .width(visible.min(ui.available_width()))
        .height(ui.available_height().clamp(120.0, 260.0))
        .allow_scroll(false)
        .show(ui, |plot| {
            plot.bar_chart(bars(
                &m.report.distance.smooth.histogram,
                0.0,
                egui::Color32::from_rgb(80, 140, 255),
                "smooth",
            ));
            plot.bar_chart(bars(
                &m.report.distance.feature.histogram,
                0.5,
                egui::Color32::from_rgb(255, 160, 60),
                "feature",
            ));
            plot.vline(
                VLine::new("target", 1.0)
                    .color(egui::Color32::RED)
                    .width(2.0),
            );
        });
}

/// Patch tools (select, brush, auto-segment), quadric marks and the patch
/// table; clicking a row selects its patch.
pub fn patches_ui(
    ui: &mut egui::Ui,
    doc: &mut Document,
    rows: &[PatchRow],
    settings: &mut Settings,
    actions: &mut Vec<Action>,
) {
    let p = &mut settings.patch;
    ui.horizontal(|ui| {
        ui.label("tool");
        let tool_before = p.tool;
        ui.selectable_value(&mut p.tool, PatchTool::Select, "select")
            .on_hover_text("click a face to select its patch");
        ui.selectable_value(&mut p.tool, PatchTool::Brush, "brush")
            .on_hover_text("drag to paint faces into the selected patch (right drag orbits)");
        if p.tool != tool_before {
            settings.view.patch_colors = true;
        }
        let id = ui.label("radius").id;
        ui.add(
            egui::DragValue::new(&mut p.brush_radius)
                .range(BRUSH_RADIUS_RANGE.0..=BRUSH_RADIUS_RANGE.1)
                .suffix(" pt"),
        )
        .labelled_by(id);
    });
    ui.horizontal(|ui| {
        if ui
            .add_enabled(
                doc.input.is_some() && !doc.segment_pending,
                egui::Button::new("Auto-segment"),
            )
            .on_hover_text("patches = faces connected across edges flatter than the angle")
            .clicked()
        {
            actions.push(Action::AutoSegment);
        }
        let id = ui.label("at").id;
        ui.add(egui::Slider::new(&mut p.segment_angle, 1.0..=90.0).suffix("°"))
            .labelled_by(id);
        if doc.segment_pending {
            ui.spinner();
        }
    });
    ui.horizontal(|ui| {
        ui.checkbox(&mut settings.view.patch_colors, "show patch colours");
        if ui
            .button("New patch")
            .on_hover_text("the brush paints into a new patch")
            .clicked()
        {
            doc.selected_patch = None;
        }
    });
    if doc.input.is_none() {
        ui.label("no mesh open");
        return;
    }
    if doc.patches.is_none() {
        ui.label("this mesh has no patch ids yet: auto-segment, or paint with the brush");
        return;
    }
    if doc.steps_done() > 0 {
        ui.small("Patch changes reach the offset after Reset (the feature edges follow at once).");
    }
    match doc.selected_patch {
        Some(id) => {
            ui.horizontal(|ui| {
                ui.label(format!("patch {id} selected"));
                let mut marked = doc.quadric_patches.contains(&id);
                if ui.checkbox(&mut marked, "quadric regularization").changed() {
                    set_quadric(doc, id, marked);
                }
            });
        }
        None => {
            ui.label("no patch selected: the brush starts a new one");
        }
    }
    ui.horizontal(|ui| {
        ui.label(format!(
            "{} patches, {} marked for quadric regularization",
            rows.len(),
            doc.quadric_patches.len()
        ));
        if ui
            .add_enabled(
                doc.has_offset() && !doc.metrics_pending,
                egui::Button::new("measure"),
            )
            .on_hover_text("distances of the shown step (metrics)")
            .clicked()
        {
            actions.push(Action::ComputeMetrics);
        }
    });
    ui.small(
        "Type: the simplest of plane / sphere / cylinder / cone / quadric within 1e-4 of \
         the major axis (residual: RMS / major axis). Marked patches are held on their \
         quadric (E_qpos, E_qreg) from the next Reset. Distance: median of the patch's \
         offset vertices, from the metrics.",
    );
    egui::ScrollArea::vertical().show(ui, |ui| {
        egui::Grid::new("patches")
            .striped(true)
            .num_columns(7)
            .show(ui, |ui| {
                // The quadric mark comes second, so it stays in view when
                // the panel is narrower than the table.
                for h in [
                    "patch", "quadric", "faces", "area", "type", "residual", "distance",
                ] {
                    ui.strong(h);
                }
                ui.end_row();
                for row in rows {
                    let id = row.id;
                    let selected = doc.selected_patch == Some(id);
                    let color = super::palette::patch_color(id);
                    let label =
                        egui::RichText::new(format!("patch {id}")).color(egui::Color32::from_rgb(
                            (color[0] * 255.0) as u8,
                            (color[1] * 255.0) as u8,
                            (color[2] * 255.0) as u8,
                        ));
                    if ui.selectable_label(selected, label).clicked() {
                        doc.selected_patch = if selected { None } else { Some(id) };
                    }
                    let mut marked = doc.quadric_patches.contains(&id);
                    if ui
                        .add(egui::Checkbox::without_text(&mut marked))
                        .on_hover_text(format!("quadric regularization of patch {id}"))
                        .changed()
                    {
                        set_quadric(doc, id, marked);
                    }
                    ui.label(row.faces.to_string());
                    ui.label(format!("{:.4}", row.area));
                    ui.label(row.kind.unwrap_or("–"));
                    ui.label(row.residual.map_or("–".into(), |r| format!("{r:.1e}")));
                    ui.label(row.distance.map_or("–".into(), |d| format!("{d:.5}")));
                    ui.end_row();
                }
            });
    });
}

fn set_quadric(doc: &mut Document, id: u32, marked: bool) {
    if marked {
        doc.quadric_patches.insert(id);
    } else {
        doc.quadric_patches.remove(&id);
    }
}

/// Errors (dismissable) and the status line.
pub fn status_ui(ui: &mut egui::Ui, doc: &mut Document, status: &str) {
    let mut dismiss = None;
    for (i, e) in doc.errors.iter().enumerate() {
        ui.horizontal(|ui| {
            ui.colored_label(egui::Color32::from_rgb(255, 90, 90), format!("Error: {e}"));
            if ui.small_button("dismiss").clicked() {
                dismiss = Some(i);
            }
        });
    }
    if let Some(i) = dismiss {
        doc.errors.remove(i);
    }
    ui.horizontal(|ui| {
        ui.small(status);
        for w in doc.warnings.iter().take(3) {
            ui.small(format!("· {w}"));
        }
    });
}
