//! The editor's own record of frame times (UI build time and frame interval),
//! kept so a scripted run can report them and a debug view can show them.

use std::collections::VecDeque;
use std::time::Instant;

/// One frame's timing.
#[derive(Clone, Copy, Debug)]
pub struct FrameTime {
    /// Time spent building the UI, milliseconds.
    pub ui_ms: f32,
    /// Time since the previous frame started, milliseconds.
    pub interval_ms: f32,
    /// Whether an offset step was running.
    pub running: bool,
}

/// Ring buffer of recent frame times.
#[derive(Default)]
pub struct FrameHistory {
    frames: VecDeque<FrameTime>,
    last_start: Option<Instant>,
}

/// Frames kept in [`FrameHistory`].
const FRAME_HISTORY: usize = 1024;

impl FrameHistory {
    pub(crate) fn record(&mut self, start: Instant, end: Instant, running: bool) {
        let interval_ms = self
            .last_start
            .map_or(0.0, |l| start.duration_since(l).as_secs_f32() * 1e3);
        self.last_start = Some(start);
        if self.frames.len() == FRAME_HISTORY {
            self.frames.pop_front();
        }
        self.frames.push_back(FrameTime {
            ui_ms: end.duration_since(start).as_secs_f32() * 1e3,
            interval_ms,
            running,
        });
    }

    /// The recorded frames, oldest first.
    pub fn frames(&self) -> impl Iterator<Item = &FrameTime> {
        self.frames.iter()
    }

    /// Median UI-build time and median frame interval (ms) over frames with
    /// `running` as given; `None` without such frames.
    pub fn median_ms(&self, running: bool) -> Option<(f32, f32)> {
        let pick = |f: fn(&FrameTime) -> f32| {
            let mut v: Vec<f32> = self
                .frames
                .iter()
                .filter(|x| x.running == running)
                .map(f)
                .collect();
            if v.is_empty() {
                return None;
            }
            v.sort_by(f32::total_cmp);
            Some(v[v.len() / 2])
        };
        Some((pick(|f| f.ui_ms)?, pick(|f| f.interval_ms)?))
    }
}
