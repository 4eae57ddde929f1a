//! `wnoffset layer`: the padding layer between a surface and its offset (paper VI-D2).

use crate::{LoadArgs, load};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;
use wnoffset::layer::{build_layer, offset_surfaces_with};
use wnoffset::mesh::io::parse_obj_with_polygons;
use wnoffset::mesh::{MeshFormat, suitability};
use wnoffset::offset::{Distance, OffsetParams, ProgressEvent};

/// Arguments of `wnoffset layer`.
#[derive(Args)]
pub(crate) struct LayerArgs {
    /// Input surface (OBJ with triangles and/or quads, PLY, STL, OFF).
    input: PathBuf,
    /// Output: legacy VTK unstructured grid (prisms from triangles, hexahedra from quads).
    #[arg(short, long)]
    output: PathBuf,
    /// Signed total thickness, > 0 outward: model units or `2%` of the major axis.
    #[arg(long, allow_hyphen_values = true)]
    distance: String,
    /// Number of cell layers (offset sub-steps, no tangential relaxation).
    #[arg(long, default_value_t = 2)]
    layers: usize,
    /// Gaussian width of the field, relative to the major axis.
    #[arg(long, default_value_t = 0.005)]
    sigma: f64,
    /// Also write the layer's figures (cells, quality, per-layer offset reports) as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// No progress bar or summary line.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    load: LoadArgs,
}

/// Runs `wnoffset layer`.
pub(crate) fn layer(a: &LayerArgs) -> Result<()> {
    let distance = Distance::parse(&a.distance).map_err(anyhow::Error::msg)?;
    let loaded = load(&a.input, &a.load.options())?;
    let mesh = loaded.mesh;
    // Cells follow the file's polygons, so the loaded mesh must be the file as written.
    let identity = loaded
        .source_faces
        .iter()
        .enumerate()
        .all(|(i, &f)| i as u32 == f)
        && loaded.file_faces == mesh.num_faces();
    if !identity {
        bail!(
            "{}: the layer needs the file's faces unchanged, but loading repaired them (drop the repair options or fix the file)",
            a.input.display()
        );
    }
    let polygons: Vec<Vec<u32>> = if MeshFormat::from_path(&a.input) == Some(MeshFormat::Obj) {
        let text = std::fs::read_to_string(&a.input)
            .with_context(|| format!("reading {}", a.input.display()))?;
        let (_, _, polygons) = parse_obj_with_polygons(&text, &a.input)?;
        polygons
    } else {
        mesh.faces.iter().map(|f| f.to_vec()).collect()
    };
    let fit = suitability(&mesh, a.sigma * mesh.major_axis());
    if !fit.suitable {
        eprintln!(
            "warning: the input is unsuitable for the field ({}); `wnoffset prepare` would remesh it, but the layer keeps the input's cells",
            fit.reasons.join("; ")
        );
    }
    let d = distance.absolute(mesh.major_axis());
    let params = OffsetParams {
        sigma: a.sigma,
        ..OffsetParams::default()
    };
    let bar = crate::progress::bar(a.quiet, a.layers as u64, "layer {pos}/{len} {msg}");
    let cancel = crate::interrupt::token();
    let (surfaces, reports) = offset_surfaces_with(
        &mesh,
        d,
        a.layers,
        &params,
        &mut |k, e| match *e {
            ProgressEvent::StepStarted { step, planned, .. } => {
                bar.set_position(k as u64 - 1);
                bar.set_message(format!("offset step {step}/{planned}"));
            }
            ProgressEvent::Iteration { iteration, .. } => {
                bar.set_message(format!("offset LM {iteration}"));
            }
            ProgressEvent::StepFinished { .. } => {}
        },
        &cancel,
    )?;
    bar.finish_and_clear();
    if cancel.is_cancelled() {
        return Err(crate::exit::Stop::Interrupted(format!(
            "interrupted after {} of {} layers; nothing written",
            surfaces.len() - 1,
            a.layers
        ))
        .into());
    }
    let layer = build_layer(&surfaces, &polygons, d >= 0.0)?;
    layer.write_vtk(&a.output)?;
    let q = layer.quality();
    let quads = polygons.iter().filter(|p| p.len() == 4).count();
    if let Some(path) = &a.json {
        let json = serde_json::to_string_pretty(&serde_json::json!({
            "polygons": polygons.len(),
            "quads": quads,
            "layers": a.layers,
            "cells": layer.cells.len(),
            "scaled_jacobian_min": q.min,
            "scaled_jacobian_mean": q.mean,
            "inverted_cells": q.inverted,
            "offsets": reports,
        }))?;
        wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, json.as_bytes()))?;
    }
    if a.quiet {
        return Ok(());
    }
    eprintln!(
        "layer {} -> {}: {} polygons ({quads} quads) x {} layers = {} cells; corner scaled Jacobian min {:.4}, mean {:.4}, {} cells with a corner <= 0",
        a.input.display(),
        a.output.display(),
        polygons.len(),
        a.layers,
        layer.cells.len(),
        q.min,
        q.mean,
        q.inverted
    );
    Ok(())
}
