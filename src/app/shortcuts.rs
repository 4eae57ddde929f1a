//! The editor's keyboard shortcuts: one table, read by the key handling and
//! by the Help window, so the two cannot disagree.

use eframe::egui::{self, Key, KeyboardShortcut, Modifiers};

/// What a shortcut does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shortcut {
    /// File > Open.
    Open,
    /// File > Save offset mesh.
    Save,
    /// Edit > Undo.
    Undo,
    /// Edit > Redo.
    Redo,
    /// Run, or Pause while running.
    RunPause,
    /// One offset step.
    Step,
    /// Cancel the step in flight.
    Cancel,
    /// Frame the model.
    FitView,
    /// The patch brush.
    Brush,
    /// The patch selection tool.
    Select,
    /// Smaller brush.
    BrushSmaller,
    /// Larger brush.
    BrushLarger,
    /// The Help window with this table.
    Help,
}

/// Every shortcut with its keys and what the Help window says of it.
/// Keys without a modifier act only while no text field has the keyboard.
pub const SHORTCUTS: &[(Shortcut, KeyboardShortcut, &str)] = &[
    (
        Shortcut::Open,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::O),
        "open a mesh",
    ),
    (
        Shortcut::Save,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::S),
        "save the offset mesh",
    ),
    (
        Shortcut::Undo,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::Z),
        "undo a patch edit or parameter change",
    ),
    (
        Shortcut::Redo,
        KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::Z),
        "redo",
    ),
    (
        Shortcut::Redo,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::Y),
        "redo",
    ),
    (
        Shortcut::RunPause,
        KeyboardShortcut::new(Modifiers::NONE, Key::Space),
        "run / pause",
    ),
    (
        Shortcut::Step,
        KeyboardShortcut::new(Modifiers::NONE, Key::N),
        "one step",
    ),
    (
        Shortcut::Cancel,
        KeyboardShortcut::new(Modifiers::NONE, Key::Escape),
        "cancel the step in flight",
    ),
    (
        Shortcut::FitView,
        KeyboardShortcut::new(Modifiers::NONE, Key::F),
        "fit the view",
    ),
    (
        Shortcut::Brush,
        KeyboardShortcut::new(Modifiers::NONE, Key::B),
        "patch brush",
    ),
    (
        Shortcut::Select,
        KeyboardShortcut::new(Modifiers::NONE, Key::V),
        "select patches",
    ),
    (
        Shortcut::BrushSmaller,
        KeyboardShortcut::new(Modifiers::NONE, Key::OpenBracket),
        "smaller brush",
    ),
    (
        Shortcut::BrushLarger,
        KeyboardShortcut::new(Modifiers::NONE, Key::CloseBracket),
        "larger brush",
    ),
    (
        Shortcut::Help,
        KeyboardShortcut::new(Modifiers::NONE, Key::F1),
        "this help",
    ),
];

/// The shortcuts pressed this frame, consumed so that no widget acts on
/// them too. Those without a modifier are left to a text field that has
/// the keyboard (typing "n" into a number is no step).
pub fn pressed(ctx: &egui::Context) -> Vec<Shortcut> {
    let typing = ctx.egui_wants_keyboard_input();
    // Longer chords first: Ctrl+Shift+Z is not also Ctrl+Z.
    let mut table: Vec<_> = SHORTCUTS.iter().collect();
    table.sort_by_key(|(_, keys, _)| std::cmp::Reverse(modifier_count(keys.modifiers)));
    let mut out = Vec::new();
    ctx.input_mut(|input| {
        for (what, keys, _) in table {
            if typing && keys.modifiers.is_none() {
                continue;
            }
            if input.consume_shortcut(keys) {
                out.push(*what);
            }
        }
    });
    out
}

fn modifier_count(m: Modifiers) -> u32 {
    [m.alt, m.ctrl || m.command || m.mac_cmd, m.shift]
        .iter()
        .map(|&b| u32::from(b))
        .sum()
}

/// The Help window: every shortcut and the mouse controls.
pub fn help_window_ui(ctx: &egui::Context, open: &mut bool) {
    egui::Window::new("Help")
        .open(open)
        .resizable(false)
        .collapsible(false)
        .show(ctx, |ui| {
            ui.heading("Keyboard");
            egui::Grid::new("shortcuts").num_columns(2).show(ui, |ui| {
                for (_, keys, what) in SHORTCUTS {
                    ui.monospace(ctx.format_shortcut(keys));
                    ui.label(*what);
                    ui.end_row();
                }
            });
            ui.separator();
            ui.heading("Mouse");
            ui.label("left drag: orbit (with the brush: paint) · right drag: pan (with the brush: orbit)");
            ui.label("middle drag: pan · wheel: zoom · double-click: fit · click: select a patch");
        });
}
