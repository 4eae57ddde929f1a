//! One file's offset: load, prepare if needed, run the steps with progress
//! and Ctrl-C, save, measure and report; and the row of a file a batch skips.

use super::{
    OffsetArgs, Preparing, controls, fixed_vertices, offset_input, params, parse_quadric, same_file,
};
use crate::Say;
use crate::batch::{self, Done, Figures};
use anyhow::{Context, Result, bail};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use wnoffset::mesh::{MeshError, TriMesh, save_mesh};
use wnoffset::metrics::{Figure, MetricsOptions, Requirement, compute_report};
use wnoffset::offset::{
    CancelToken, Controls, Distance, Offsetter, ProgressEvent, QuadricPatches, check_offset_request,
};

/// The row of an input whose output is already there, with the figures of
/// its JSON report when that is there too.
pub(super) fn skipped(output: PathBuf, json: &Path, requirements: &[Requirement]) -> Done {
    let report = std::fs::read_to_string(json)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let metrics = report.as_ref().and_then(|r| r.get("metrics"));
    let get = |f: Figure| {
        metrics
            .and_then(|m| m.pointer(f.report_pointer()))
            .and_then(serde_json::Value::as_f64)
    };
    Done {
        output: Some(output),
        steps: report
            .as_ref()
            .and_then(|r| r.pointer("/offset/steps"))
            .and_then(|s| s.as_array().map(Vec::len)),
        faces: report
            .as_ref()
            .and_then(|r| r.pointer("/metrics/output/faces"))
            .and_then(serde_json::Value::as_u64)
            .map(|f| f as usize),
        figures: Figures::from_lookup(get),
        verdicts: batch::verdicts(requirements, get),
        interrupted: false,
        skipped: true,
    }
}

/// Offsets `input` into `output` (and its report into `json`), telling the
/// user through `say`; the figures are measured when a report or a
/// requirement asks for them. On Ctrl-C the last finished step is saved.
pub(super) fn offset_one(
    a: &OffsetArgs,
    input_path: &Path,
    output: &Path,
    json: Option<&Path>,
    requirements: &[Requirement],
    say: Say,
    cancel: &CancelToken,
) -> Result<Done> {
    if same_file(input_path, output) {
        bail!(
            "refusing to overwrite the input {}: choose another output",
            input_path.display()
        );
    }
    let distance = Distance::parse(&a.distance).map_err(anyhow::Error::msg)?;
    let quadric = match a.quadric.as_deref() {
        None => QuadricPatches::None,
        Some(text) => parse_quadric(text)?,
    };
    let mut loaded = match crate::load_with(input_path, &a.load.options(), say) {
        // Preparation welds cracks anyway (as `wnoffset prepare` does); with it
        // on, a cracked export is welded by just enough to close them.
        Err(e) if !a.no_prepare => {
            let Some(MeshError::Cracks {
                count,
                suggested_eps,
                ..
            }) = e.downcast_ref::<MeshError>()
            else {
                return Err(e);
            };
            say(&format!(
                "{count} boundary vertices have a near twin: welding them at {suggested_eps:e} \
                 before preparing (--no-prepare reports the cracks instead)"
            ));
            let mut options = a.load.options();
            options.validate.weld = Some(*suggested_eps);
            crate::load_with(input_path, &options, say)?
        }
        loaded => loaded?,
    };
    let segment_if_none = quadric != QuadricPatches::None;
    if segment_if_none && loaded.mesh.patches.is_none() && a.patches.patches.is_none() {
        say(&format!(
            "the input has no patch ids: segmenting it by the {} degree feature angle for --quadric",
            a.feature_angle
        ));
    }
    a.patches
        .apply(&mut loaded, a.feature_angle, segment_if_none)?;
    let params = params(a, distance, quadric);
    // Before a preparation that can take longer than the refusal; per-group
    // distances are checked by the engine.
    if a.distance_map.is_none() && a.fix.is_none() {
        check_offset_request(&loaded.mesh, &params)?;
    } else {
        params.validate().map_err(anyhow::Error::msg)?;
    }
    let how = Preparing {
        sigma: a.sigma,
        feature_angle: a.feature_angle,
        no_prepare: a.no_prepare,
        bounds: Some(a.bounds),
        spin: !a.quiet && a.out_dir.is_none(),
    };
    let (input, prepared_summary) = offset_input(&loaded, input_path, &how, say)?;
    let controls = controls(a, &loaded, &input, prepared_summary.is_some())?;
    let mut run = Offsetter::with_controls(&input, &params, &controls)?;
    if params.solve.quadric != QuadricPatches::None {
        let ids: Vec<String> = run.quadric_patch_ids().iter().map(u32::to_string).collect();
        say(&format!(
            "quadric regularization on patches: {}",
            ids.join(", ")
        ));
    }
    // A bar only for a single file; a batch shows one for its files.
    let bar = crate::progress::bar(
        a.quiet || a.out_dir.is_some(),
        run.planned_steps() as u64,
        "step {pos}/{len} {msg}",
    );
    // The last step that finished before Ctrl-C: the one saved if it comes.
    let mut finished = 0;
    // Where no bar can be drawn (a log, a batch's file), a line per step.
    let step_lines = !a.quiet && (a.out_dir.is_some() || !std::io::stderr().is_terminal());
    let started = std::time::Instant::now();
    let mut on_event = |e: &ProgressEvent| match *e {
        ProgressEvent::StepStarted { step, planned, .. } => {
            bar.set_length(planned as u64);
            bar.set_position(step as u64 - 1);
        }
        ProgressEvent::Iteration {
            iteration, energy, ..
        } => {
            bar.set_message(format!("LM {iteration}, energy {energy:.3e}"));
        }
        ProgressEvent::StepFinished {
            step,
            iterations,
            energy,
        } => {
            if !cancel.is_cancelled() {
                finished = step;
            }
            bar.set_position(step as u64);
            if step_lines {
                say(&format!(
                    "step {step}/{} finished: {iterations} LM iterations, energy {energy:.3e}, {:.1} s",
                    bar.length().unwrap_or(0),
                    started.elapsed().as_secs_f64()
                ));
            }
        }
    };
    run.run(&mut on_event, cancel)?;
    bar.finish_and_clear();
    if cancel.is_cancelled() {
        return save_partial(&run, finished, output, json, say);
    }
    let mesh = run.mesh();
    save_mesh(output, &mesh).with_context(|| format!("saving {}", output.display()))?;
    let report = run.report();
    // A batch's log always gets the closing lines.
    let routine = !a.quiet || a.out_dir.is_some();
    if report.stalled {
        say(&format!(
            "warning: stopped early: the last {} steps could not move the surface without new self-intersections or flipped faces, so each was given back whole; the output is the last mesh that moved",
            wnoffset::offset::MAX_STALLED_STEPS
        ));
    }
    if routine {
        tell_outcome(input_path, output, &run, &input, &mesh, &controls, say);
    }
    let mut done = Done {
        output: Some(output.to_path_buf()),
        steps: Some(report.steps.len()),
        faces: Some(mesh.num_faces()),
        ..Done::default()
    };
    if json.is_some() || !requirements.is_empty() {
        // The metrics of `wnoffset check`, so one file says what was asked and what came out.
        let options = MetricsOptions {
            feature_angle_deg: a.feature_angle,
            target: Some(report.target),
            // Part ids follow the input's faces; after preparation they no longer apply.
            parts: if prepared_summary.is_none() {
                loaded.parts.clone()
            } else {
                None
            },
            ..MetricsOptions::default()
        };
        let spinner = crate::progress::spinner(
            a.quiet || a.out_dir.is_some(),
            "measuring (the metrics of `wnoffset check`)",
        );
        let metrics = compute_report(&input, &mesh, &options);
        spinner.finish_and_clear();
        let metrics = metrics?;
        done.figures = Figures::of(&metrics);
        done.verdicts = batch::verdicts(requirements, |f| f.of_offset(&metrics));
        for v in done.verdicts.iter().filter(|_| routine) {
            say(&format!("  requirement {v}"));
        }
        if let Some(path) = json {
            let json = serde_json::to_string_pretty(&serde_json::json!({
                "offset": report,
                "prepared": prepared_summary,
                "metrics": metrics,
                "requirements": done.verdicts,
            }))?;
            wnoffset::mesh::io::write_atomic(path, |w| {
                std::io::Write::write_all(w, json.as_bytes())
            })?;
        }
    }
    Ok(done)
}

/// After Ctrl-C: saves the mesh of step `finished` (the input when none
/// finished) and a report marked partial, both atomically.
fn save_partial(
    run: &Offsetter,
    finished: usize,
    output: &Path,
    json: Option<&Path>,
    say: Say,
) -> Result<Done> {
    let mesh = run.mesh_at(finished).unwrap_or_else(|| run.mesh());
    save_mesh(output, &mesh).with_context(|| format!("saving {}", output.display()))?;
    say(&format!(
        "interrupted: saved step {finished} of {} to {} (partial)",
        run.planned_steps(),
        output.display()
    ));
    if let Some(path) = json {
        let json = serde_json::to_string_pretty(&serde_json::json!({
            "partial": true,
            "finished_steps": finished,
            "offset": run.report(),
        }))?;
        wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, json.as_bytes()))?;
    }
    Ok(Done {
        output: Some(output.to_path_buf()),
        steps: Some(finished),
        faces: Some(mesh.num_faces()),
        interrupted: true,
        ..Done::default()
    })
}

/// The run's closing lines: replanned and given-back steps, per-group
/// distances, fixed groups' displacement, an early stop, the summary line.
#[allow(clippy::too_many_arguments)]
fn tell_outcome(
    input_path: &Path,
    output: &Path,
    run: &Offsetter,
    input: &TriMesh,
    mesh: &TriMesh,
    controls: &Controls,
    say: Say,
) {
    let report = run.report();
    let total: f64 = report.steps.iter().map(|s| s.seconds.total).sum();
    for s in report.steps.iter().filter(|s| s.replanned) {
        say(&format!(
            "  step {}: given back whole to avoid self-intersections, replanned as two half steps",
            s.step
        ));
    }
    for s in report.steps.iter().filter(|s| s.given_back) {
        say(&format!(
            "  step {}: a compensating step that moved the distance away from the target, given back",
            s.step
        ));
    }
    if let Some(last) = report.measured_groups.last() {
        for (g, t) in &report.group_targets {
            let m = last.get(g).copied().unwrap_or(f64::NAN);
            say(&format!(
                "  group {g}: target {t:.6}, median {m:.6} ({:+.2}%)",
                100.0 * (m - t) / t.abs().max(f64::MIN_POSITIVE)
            ));
        }
    }
    if !controls.fixed.is_empty() {
        let moved = input
            .positions
            .iter()
            .zip(&mesh.positions)
            .zip(fixed_vertices(input, controls))
            .filter(|(_, f)| *f)
            .map(|((p, q), _)| p.distance(*q))
            .fold(0.0, f64::max);
        say(&format!(
            "  fixed groups: max vertex displacement {moved:e}"
        ));
    }
    say(&format!(
        "offset {} -> {}: {} steps in {:.1} s, target {:.6}, median distance where the exact offset has surface {}",
        input_path.display(),
        output.display(),
        report.steps.len(),
        total,
        report.target,
        report
            .measured
            .last()
            .map_or("not measured".to_string(), |m| format!("{m:.6}"))
    ));
}
