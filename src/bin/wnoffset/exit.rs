//! The exit status of every subcommand, and which errors map to which.
//!
//! | status | meaning |
//! |---|---|
//! | 0 | success (every requirement met, every file of a batch done) |
//! | 1 | a `--require` bound was missed (by at least one file of a batch) |
//! | 2 | bad input or usage: unreadable or invalid mesh, bad flag or value |
//! | 3 | internal error: the engine failed on input it accepted |
//! | 101 | a panic (a bug; please report it with the input) |
//! | 130 | interrupted (Ctrl-C); what was finished is saved, marked partial |

use std::process::ExitCode;
use wnoffset::field::FieldError;
use wnoffset::mesh::{MeshError, PrepareError};
use wnoffset::offset::OffsetError;

/// Success.
pub const SUCCESS: u8 = 0;
/// A requirement was missed.
pub const MISSED: u8 = 1;
/// Bad input or usage.
pub const BAD_INPUT: u8 = 2;
/// The engine failed on accepted input.
pub const INTERNAL: u8 = 3;
/// Interrupted by the user.
pub const INTERRUPTED: u8 = 130;

/// An outcome that is not an error of the input: a missed requirement or an
/// interrupt, with what to tell the user.
#[derive(Debug, thiserror::Error)]
pub enum Stop {
    /// A `--require` bound was missed.
    #[error("{0}")]
    Missed(String),
    /// The user interrupted the run.
    #[error("{0}")]
    Interrupted(String),
    /// Some files of a batch failed; `code` is the most severe of their statuses.
    #[error("{line}")]
    Failed {
        /// What to tell the user.
        line: String,
        /// The batch's exit status.
        code: u8,
    },
}

/// The exit status an error ends the process with.
pub fn code_of(error: &anyhow::Error) -> u8 {
    for cause in error.chain() {
        if let Some(stop) = cause.downcast_ref::<Stop>() {
            return match stop {
                Stop::Missed(_) => MISSED,
                Stop::Interrupted(_) => INTERRUPTED,
                Stop::Failed { code, .. } => *code,
            };
        }
        if let Some(e) = cause.downcast_ref::<OffsetError>() {
            return match e {
                OffsetError::InvalidParams(_)
                | OffsetError::EmptyMesh
                | OffsetError::NothingLeft { .. }
                | OffsetError::NoSuchStep { .. }
                | OffsetError::Field(_) => BAD_INPUT,
                OffsetError::Solve(_) | OffsetError::Metrics(_) | OffsetError::NonFinite { .. } => {
                    INTERNAL
                }
            };
        }
        if cause.is::<MeshError>()
            || cause.is::<PrepareError>()
            || cause.is::<FieldError>()
            || cause.is::<std::io::Error>()
        {
            return BAD_INPUT;
        }
    }
    // Messages the commands themselves raise (`bail!`) are about their
    // arguments: a usage error.
    BAD_INPUT
}

/// The process's exit code for a command's result.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::from(SUCCESS),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(code_of(&e))
        }
    }
}
