//! The progress bars and spinners the subcommands show on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use std::time::Duration;

/// A bar of `len` units after the elapsed time, `template` the rest of the
/// line (indicatif's `{pos}`, `{len}`, `{msg}`); hidden when `quiet`.
pub(crate) fn bar(quiet: bool, len: u64, template: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!("{{elapsed_precise}} [{{bar:30}}] {template}"))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// A spinner with the elapsed time and `stage`, ticking by itself while a
/// stage without steps of its own runs (preparation, measuring); hidden when
/// `quiet`.
pub(crate) fn spinner(quiet: bool, stage: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let spinner = ProgressBar::new_spinner();
    spinner.set_style(
        ProgressStyle::with_template("{elapsed_precise} {spinner} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    spinner.set_message(stage.to_string());
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner
}
