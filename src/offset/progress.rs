//! Progress reporting and cancellation shared by the CLI and the editor.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Something that happened during an offset run.
#[derive(Clone, Debug, PartialEq)]
pub enum ProgressEvent {
    /// A step starts (`step` counts from 1; `planned` may grow when compensating).
    StepStarted {
        /// Step number, from 1.
        step: usize,
        /// Steps planned so far.
        planned: usize,
        /// Expected offset of this step in field units.
        o_hat: f64,
    },
    /// One Levenberg–Marquardt iteration finished.
    Iteration {
        /// Step number, from 1.
        step: usize,
        /// Iteration within the step, from 1.
        iteration: usize,
        /// Energy after the iteration (of the accepted iterate).
        energy: f64,
        /// Damping factor.
        lambda: f64,
        /// Whether the trial point was accepted.
        accepted: bool,
    },
    /// A step finished.
    StepFinished {
        /// Step number, from 1.
        step: usize,
        /// Iterations used.
        iterations: usize,
        /// Final energy.
        energy: f64,
    },
}

/// Receives progress; implemented by the CLI's progress bar and the editor's worker.
pub trait Progress {
    /// Called on the worker thread for every event.
    fn event(&mut self, event: &ProgressEvent);
}

/// Ignores every event.
pub struct NoProgress;

impl Progress for NoProgress {
    fn event(&mut self, _event: &ProgressEvent) {}
}

impl<F: FnMut(&ProgressEvent)> Progress for F {
    fn event(&mut self, event: &ProgressEvent) {
        self(event)
    }
}

/// A shared flag to stop a run early; cheap to clone and check.
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token that is not cancelled.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop at the next check (between LM iterations).
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether cancellation was asked for.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
