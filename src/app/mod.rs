//! The desktop editor (eframe/egui). Geometry comes from the library; this
//! module only holds state and draws it.

mod placeholder;

pub use placeholder::{EditorApp, default_model_path};
