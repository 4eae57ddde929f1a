//! `wnoffset slice`: the field on an axis-aligned plane as a PNG (and CSV).

use crate::{AxisArg, SliceArgs, build_field, load};
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::Path;
use wnoffset::field::{Axis, slice_axis_aligned, square_in_plane};
use wnoffset::mesh::io::write_atomic;

/// Runs `wnoffset slice`.
pub fn slice(a: &SliceArgs) -> Result<()> {
    if !(0.0..=1.0).contains(&a.at) {
        bail!(
            "--at {} is outside [0, 1]: it is a fraction of the bounding box",
            a.at
        );
    }
    if a.res < 2 || a.res > 8192 {
        bail!("--res {} is outside 2..=8192", a.res);
    }
    let loaded = load(&a.mesh, &a.load.options())?;
    let field = build_field(&loaded, &a.sigma)?;
    let (lo, hi) = loaded
        .mesh
        .bounding_box()
        .context("the mesh has no vertices")?;
    let axis = match a.axis {
        AxisArg::X => Axis::X,
        AxisArg::Y => Axis::Y,
        AxisArg::Z => Axis::Z,
    };
    let (lo, hi) = if a.square {
        square_in_plane(lo, hi, axis)
    } else {
        (lo, hi)
    };
    let grid = slice_axis_aligned(&field, lo, hi, axis, a.at, a.res, 0.05);
    let rgba = grid.to_rgba(&[(0.5, [0, 0, 0, 255])]);
    write_png(&a.output, grid.width as u32, grid.height as u32, &rgba)?;
    if let Some(csv) = &a.csv {
        write_atomic(csv, |w| {
            writeln!(w, "x,y,z,w")?;
            for row in 0..grid.height {
                for col in 0..grid.width {
                    let p = grid.point(col, row);
                    writeln!(w, "{},{},{},{}", p.x, p.y, p.z, grid.value(col, row))?;
                }
            }
            Ok(())
        })?;
    }
    if a.quiet {
        return Ok(());
    }
    eprintln!(
        "wrote {} ({}x{}, plane {:?} = {:.6}, W range {:.4}..{:.4})",
        a.output.display(),
        grid.width,
        grid.height,
        axis,
        grid.offset,
        grid.values.iter().copied().fold(f64::INFINITY, f64::min),
        grid.values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    );
    Ok(())
}

fn write_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    write_atomic(path, |w| {
        let mut enc = png::Encoder::new(w, width, height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(rgba)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)?;
        Ok(())
    })?;
    Ok(())
}
