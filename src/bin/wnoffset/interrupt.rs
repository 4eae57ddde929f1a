//! Ctrl-C: the first asks every running offset to stop at its next safe
//! point (between Levenberg-Marquardt iterations), the second quits at once.

use std::sync::OnceLock;
use wnoffset::offset::CancelToken;

/// The process-wide token that Ctrl-C cancels; the handler is installed on
/// first use. Where it cannot be installed (no signal support), the token
/// simply never fires.
pub fn token() -> CancelToken {
    static TOKEN: OnceLock<CancelToken> = OnceLock::new();
    TOKEN
        .get_or_init(|| {
            let token = CancelToken::new();
            let handler = token.clone();
            let installed = ctrlc::set_handler(move || {
                if handler.is_cancelled() {
                    std::process::exit(i32::from(crate::exit::INTERRUPTED));
                }
                handler.cancel();
                eprintln!(
                    "\ninterrupted: stopping at the next safe point and saving what is finished (Ctrl-C again quits at once)"
                );
            });
            if let Err(e) = installed {
                eprintln!("warning: Ctrl-C cannot be caught ({e}); an interrupt loses the run");
            }
            token
        })
        .clone()
}
