//! The mesh `wnoffset offset` works on: the input as loaded, or its
//! preparation when it is unsuitable for the field.

use crate::Say;
use anyhow::Result;
use std::path::Path;
use wnoffset::mesh::{LoadedMesh, PrepareOptions, TriMesh, prepare, suitability};

/// Share of the bounding box's volume below which a negative signed volume
/// is taken for an open or flat surface's, not for inward-facing normals.
const INWARD_VOLUME_SHARE: f64 = 1e-2;

/// Says so on stderr when `mesh` encloses a clearly negative volume: its
/// normals point inward, and a positive distance, which moves along them,
/// then moves it inward (OCCT's sewn wing, a test mesh of the gallery, is
/// such a surface).
fn warn_if_facing_inward(mesh: &TriMesh, say: Say) {
    let Some((lo, hi)) = mesh.bounding_box() else {
        return;
    };
    let extent = hi - lo;
    let volume = mesh.signed_volume();
    if volume < -INWARD_VOLUME_SHARE * extent.x * extent.y * extent.z {
        say(&format!(
            "warning: the faces point inward (signed volume {volume:.4e}); a positive distance moves along their normals, into the part. Reverse the faces (e.g. --fix-orientation on a closed mesh) for an outward offset"
        ));
    }
}

/// The options `wnoffset offset` prepares an unsuitable input from `path`
/// with, at `sigma` (relative) and `feature_angle` (degrees); `wnoffset
/// check` prepares it again with the same.
pub(crate) fn offset_prepare_options(
    path: &Path,
    sigma: f64,
    feature_angle: f64,
    bounds: Option<crate::prepare::PrepareBounds>,
) -> PrepareOptions {
    let defaults = PrepareOptions::default();
    PrepareOptions {
        sigma,
        feature_angle,
        source: path.to_path_buf(),
        max_faces: bounds.map_or(defaults.max_faces, |b| b.max_faces),
        allow_torn: bounds.is_some_and(|b| b.allow_torn),
        ..defaults
    }
}

/// How `wnoffset offset` prepares an unsuitable input.
pub(crate) struct Preparing {
    /// Sigma, relative to the major axis.
    pub sigma: f64,
    /// Feature angle, degrees.
    pub feature_angle: f64,
    /// Never prepare (`--no-prepare`).
    pub no_prepare: bool,
    /// `--max-faces` and `--allow-torn`; `None`: the defaults.
    pub bounds: Option<crate::prepare::PrepareBounds>,
    /// Show a spinner while preparing.
    pub spin: bool,
}

/// The mesh `wnoffset offset` works on: `loaded` itself, or, when it is
/// unsuitable for the field at `how.sigma` and `how.no_prepare` is off, its
/// prepared remesh, with the preparation's summary.
pub(crate) fn offset_input(
    loaded: &LoadedMesh,
    path: &Path,
    how: &Preparing,
    say: Say,
) -> Result<(TriMesh, Option<String>)> {
    let Preparing {
        sigma,
        feature_angle,
        no_prepare,
        bounds,
        spin,
    } = *how;
    warn_if_facing_inward(&loaded.mesh, say);
    // Raw CAD tessellations (needles, part-long edges) do not resolve the Gaussian:
    // prepare them first, and say so; the output then has the prepared connectivity.
    let fit = suitability(&loaded.mesh, sigma * loaded.mesh.major_axis());
    if fit.suitable || no_prepare {
        if !fit.suitable {
            say(&format!(
                "warning: the input is unsuitable for the field ({}); offsetting it as is (--no-prepare)",
                fit.reasons.join("; ")
            ));
        }
        return Ok((loaded.mesh.clone(), None));
    }
    say(&format!(
        "preparing the input first (disable with --no-prepare): {}",
        fit.reasons.join("; ")
    ));
    let spinner = crate::progress::spinner(!spin, "preparing: repairs, then remeshing");
    let prepared = prepare(
        &loaded.mesh,
        &offset_prepare_options(path, sigma, feature_angle, bounds),
    );
    spinner.finish_and_clear();
    let prepared = prepared?;
    say(&prepared.report.to_string());
    Ok((prepared.mesh, Some(prepared.report.to_string())))
}
