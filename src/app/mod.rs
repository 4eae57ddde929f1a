//! The desktop editor (eframe/egui). Geometry comes from the library; this
//! module holds state, runs the engine on a worker thread and draws.
//!
//! - `state`: the document and the persisted settings;
//! - `worker`: the thread that owns the offset run, slices and metrics;
//! - `viewport`: the wgpu renderer (WGSL) behind an egui paint callback;
//! - `camera`: orbit/pan/zoom transforms;
//! - `panels`: the `*_ui` functions, which emit actions;
//! - `editor`: the `eframe::App` tying them together (with `editor/scene`,
//!   the vertex data drawn each frame, and `editor/script`, the scripted
//!   runs behind `--run-steps` and `--screenshot`);
//! - `bundled`: the embedded default model;
//! - `palette`: the colours of meshes and patches;
//! - `colormap`: colour maps and the per-vertex values the offset is coloured by;
//! - `frame_history`: recent frame times;
//! - `undo`: undo and redo of patch edits and parameter changes;
//! - `shortcuts`: the keyboard shortcuts and their Help window.

mod bundled;
pub mod camera;
pub mod colormap;
mod editor;
mod frame_history;
mod palette;
pub mod panels;
pub mod shortcuts;
pub mod state;
pub mod undo;
pub mod viewport;
pub mod worker;

pub use bundled::{BUNDLED_MODEL_NAME, default_model_path};
pub use editor::{EditorApp, StartOptions, save_png};
pub use frame_history::{FrameHistory, FrameTime};
pub use palette::patch_color;
