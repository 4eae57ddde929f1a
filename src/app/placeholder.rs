//! First editor window: shows the loaded model's summary. The full editor
//! (viewport, offset controls, slices) replaces it.

use crate::mesh::{LoadOptions, Topology, load_mesh};
use eframe::egui;
use std::path::{Path, PathBuf};

/// The model opened when no file is given.
pub fn default_model_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/NH-Rep__00000006.obj")
}

/// What the window shows about the open model.
enum Model {
    Loaded {
        path: PathBuf,
        lines: Vec<(String, String)>,
    },
    Failed {
        path: PathBuf,
        error: String,
    },
}

/// The editor application state.
pub struct EditorApp {
    model: Model,
}

impl EditorApp {
    /// Opens `path` (its load errors are shown in the window, never a crash).
    pub fn new(path: &Path) -> Self {
        let model = match load_mesh(path, &LoadOptions::default()) {
            Ok(loaded) => {
                let topo = Topology::new(&loaded.mesh);
                let m = &loaded.mesh;
                let mut lines = vec![
                    ("vertices".to_string(), m.num_vertices().to_string()),
                    ("faces".to_string(), m.num_faces().to_string()),
                    ("components".to_string(), topo.num_components().to_string()),
                    (
                        "boundary loops".to_string(),
                        topo.boundary_loops().len().to_string(),
                    ),
                    ("major axis".to_string(), format!("{:.6}", m.major_axis())),
                ];
                for w in &loaded.warnings {
                    lines.push(("warning".to_string(), w.to_string()));
                }
                Model::Loaded {
                    path: path.to_path_buf(),
                    lines,
                }
            }
            Err(e) => Model::Failed {
                path: path.to_path_buf(),
                error: e.to_string(),
            },
        };
        Self { model }
    }
}

impl eframe::App for EditorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::default().show(ui, |ui| {
            ui.heading("wnoffset editor");
            ui.label("The interactive viewport and offset controls are being built; use the `wnoffset` CLI meanwhile.");
            ui.separator();
            match &self.model {
                Model::Loaded { path, lines } => {
                    ui.label(format!("Model: {}", path.display()));
                    egui::Grid::new("model-info").striped(true).show(ui, |ui| {
                        for (k, v) in lines {
                            ui.label(k);
                            ui.label(v);
                            ui.end_row();
                        }
                    });
                }
                Model::Failed { path, error } => {
                    ui.colored_label(egui::Color32::RED, format!("Could not open {}:", path.display()));
                    ui.label(error);
                }
            }
        });
    }
}
