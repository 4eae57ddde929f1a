//! Scripted runs of the editor (`--run-steps`, `--screenshot`): the steps,
//! slice, metrics and strokes a command line asks for, then a capture.

use super::*;

/// Progress of a scripted start (`--run-steps`, `--screenshot`).
#[derive(Default)]
pub(super) struct Script {
    steps_sent: bool,
    slice_sent: bool,
    metrics_sent: bool,
    segment_sent: bool,
    painted: bool,
    settle_frames: usize,
    screenshot_requested: bool,
    finished: bool,
    started: Option<Instant>,
}

/// How long a scripted run may take before it gives up.
const SCRIPT_TIMEOUT: Duration = Duration::from_secs(900);

impl EditorApp {
    /// Drives `--run-steps` / `--screenshot`.
    pub(super) fn script(&mut self, ctx: &egui::Context) {
        let wants_script = self.options.run_steps.is_some()
            || self.options.screenshot.is_some()
            || self.options.report.is_some();
        if !wants_script || self.script.finished {
            return;
        }
        // A file that needs a repair has no one to press the button in a script.
        let load_failed =
            self.doc.input.is_none() && (!self.doc.errors.is_empty() || self.doc.repair.is_some());
        if self.doc.input.is_none() && !load_failed {
            return;
        }
        ctx.request_repaint();
        let started = *self.script.started.get_or_insert_with(Instant::now);
        if started.elapsed() > SCRIPT_TIMEOUT {
            eprintln!(
                "wnoffset-editor: gave up after {} s",
                SCRIPT_TIMEOUT.as_secs()
            );
            self.failed.store(true, Ordering::Relaxed);
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        let steps = self.options.run_steps.unwrap_or(0);
        if !self.script.steps_sent {
            self.script.steps_sent = true;
            for _ in 0..steps {
                self.apply_action(ctx, Action::Worker(Command::Step));
            }
        }
        let failed = !self.doc.errors.is_empty() || self.doc.repair.is_some();
        let steps_finished = self.doc.steps_done() >= steps || self.doc.done;
        let idle = steps_finished && !self.doc.running;
        if !idle && !failed {
            return;
        }
        if self.options.auto_segment && !self.script.segment_sent {
            self.script.segment_sent = true;
            self.apply_action(ctx, Action::AutoSegment);
        }
        if self.doc.segment_pending {
            return;
        }
        if let Some([fx, fy]) = self.options.paint
            && !self.script.painted
        {
            // The same actions a mouse stroke emits, across a tenth of the view.
            let Some(rect) = self.viewport_rect else {
                return;
            };
            self.script.painted = true;
            self.settings.patch.tool = PatchTool::Brush;
            self.doc.selected_patch = None;
            let k = self.brush_radius_per_depth(rect);
            for i in 0..=8 {
                let pos = rect.min
                    + egui::vec2(
                        (fx + 0.1 * (i as f32 / 8.0 - 0.5)) * rect.width(),
                        fy * rect.height(),
                    );
                if let Some((origin, direction)) = self.ray_at(pos) {
                    self.apply_action(
                        ctx,
                        Action::PaintAt {
                            origin,
                            direction,
                            radius_per_depth: k,
                        },
                    );
                }
            }
            self.apply_action(ctx, Action::EndStroke);
        }
        if (self.options.slice.is_some() || self.options.slice_normal.is_some())
            && !self.script.slice_sent
        {
            self.script.slice_sent = true;
            self.settings.slice.of_current = self.doc.has_offset();
            self.doc.slice_pending = false;
            self.request_slice();
        }
        let wants_metrics =
            self.settings.tab == SideTab::Metrics || self.options.color_by.is_some();
        if wants_metrics && !self.script.metrics_sent {
            self.script.metrics_sent = true;
            self.request_metrics();
        }
        if self.doc.slice_pending || self.doc.metrics_pending {
            return;
        }
        // A few frames for textures and layout to settle before the capture.
        self.script.settle_frames += 1;
        if self.script.settle_frames < 5 {
            return;
        }
        if failed {
            self.failed.store(true, Ordering::Relaxed);
        }
        if let Some(path) = self.options.report.take() {
            self.save_report_to(&path);
        }
        match &self.options.screenshot {
            Some(path) if !self.script.screenshot_requested => {
                self.script.screenshot_requested = true;
                take_screenshot(
                    ctx,
                    path.clone(),
                    self.screenshot_path.clone(),
                    self.notes_tx.clone(),
                    Some(self.screenshot_done.clone()),
                );
            }
            Some(_) => {
                if self.screenshot_done.load(Ordering::Relaxed) {
                    self.script.finished = true;
                    self.report_frame_times();
                    ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                }
            }
            None => {
                self.script.finished = true;
                self.report_frame_times();
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
    }

    /// Writes the report to `path` (atomically); a failure fails the run.
    fn save_report_to(&mut self, path: &Path) {
        let written = match self.doc.report_json() {
            None => Err("no step has run, so there is no report".to_string()),
            Some(Err(e)) => Err(e.to_string()),
            Some(Ok(json)) => crate::mesh::io::write_atomic(path, |w| {
                std::io::Write::write_all(w, json.as_bytes())
            })
            .map_err(|e| e.to_string()),
        };
        if let Err(e) = written {
            eprintln!(
                "wnoffset-editor: could not save the report {}: {e}",
                path.display()
            );
            self.failed.store(true, Ordering::Relaxed);
        }
    }

    fn report_frame_times(&self) {
        for (running, what) in [(true, "while a step ran"), (false, "idle")] {
            if let Some((ui, interval)) = self.frames.median_ms(running) {
                let n = self
                    .frames
                    .frames()
                    .filter(|f| f.running == running)
                    .count();
                println!(
                    "frame time {what}: median UI build {ui:.2} ms, median frame interval {interval:.2} ms ({n} frames)"
                );
            }
        }
    }
}

/// Asks for a screenshot of the next frame and saves it as PNG at `path`.
pub(super) fn take_screenshot(
    ctx: &egui::Context,
    path: PathBuf,
    slot: Arc<Mutex<Option<PathBuf>>>,
    notes: Sender<Result<String, String>>,
    done: Option<Arc<AtomicBool>>,
) {
    if let Ok(mut s) = slot.lock() {
        *s = Some(path.clone());
    }
    let wake = ctx.clone();
    ctx.request_screenshot(move |image| {
        let result = save_png(&path, &image)
            .map(|_| format!("saved {}", path.display()))
            .map_err(|e| format!("Could not save the screenshot {}: {e}", path.display()));
        if let Err(e) = &result {
            eprintln!("wnoffset-editor: {e}");
        }
        let _ = notes.send(result);
        if let Some(d) = done {
            d.store(true, Ordering::Relaxed);
        }
        wake.request_repaint();
    });
    ctx.request_repaint();
}

/// Writes an egui image as an 8-bit RGBA PNG.
pub fn save_png(path: &Path, image: &egui::ColorImage) -> Result<(), String> {
    let [w, h] = image.size;
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    let bytes: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|c| c.to_srgba_unmultiplied())
        .collect();
    writer.write_image_data(&bytes).map_err(|e| e.to_string())
}
