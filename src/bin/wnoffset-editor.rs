//! `wnoffset-editor`: starts the desktop editor.

use anyhow::{Result, anyhow};
use std::path::PathBuf;
use wnoffset::app::{EditorApp, default_model_path};

fn main() -> Result<()> {
    let mut args = std::env::args_os().skip(1);
    let mut path = default_model_path();
    while let Some(arg) = args.next() {
        match arg.to_str() {
            Some("--open") => {
                path = args
                    .next()
                    .map(PathBuf::from)
                    .ok_or_else(|| anyhow!("--open needs a mesh file"))?;
            }
            Some("-h" | "--help") => {
                println!(
                    "wnoffset-editor [--open MESH]\n\nOpens the editor on MESH (default: the bundled model {}).",
                    default_model_path().display()
                );
                return Ok(());
            }
            _ => return Err(anyhow!("unknown argument {:?}; see --help", arg)),
        }
    }
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        eprintln!(
            "wnoffset-editor: no display found (neither DISPLAY nor WAYLAND_DISPLAY is set).\n\
             The editor needs a desktop session; on a headless machine run it under Xvfb\n\
             (`xvfb-run cargo run --release`) or use the CLI, e.g.\n\
             `cargo run --release --bin wnoffset -- info {}`",
            path.display()
        );
        std::process::exit(2);
    }
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_title("wnoffset")
            .with_inner_size([1100.0, 720.0]),
        ..Default::default()
    };
    eframe::run_native(
        "wnoffset",
        options,
        Box::new(move |_cc| Ok(Box::new(EditorApp::new(&path)))),
    )
    .map_err(|e| anyhow!("could not start the editor window: {e}"))
}
