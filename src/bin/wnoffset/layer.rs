//! `wnoffset layer`: the padding layer between a surface and its offset (paper VI-D2).

use crate::{LoadArgs, load};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;
use wnoffset::layer::{build_layer, offset_surfaces};
use wnoffset::mesh::io::parse_obj_with_polygons;
use wnoffset::mesh::{MeshFormat, suitability};
use wnoffset::offset::{Distance, OffsetParams};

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
    let (surfaces, _) = offset_surfaces(&mesh, d, a.layers, &params)?;
    let layer = build_layer(&surfaces, &polygons, d >= 0.0)?;
    layer.write_vtk(&a.output)?;
    let q = layer.quality();
    let quads = polygons.iter().filter(|p| p.len() == 4).count();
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
