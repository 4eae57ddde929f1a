//! Padding layer (paper VI-D2, Fig. 15): offset a surface in K sub-steps
//! without tangential relaxation (it would slide vertices and invert cells)
//! and connect each vertex to its images, giving one prism (triangles) or
//! hexahedron (quads) per face and sub-step. Written as a legacy VTK
//! unstructured grid.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use crate::mesh::io::write_atomic;
use crate::mesh::{MeshError, TriMesh};
use crate::offset::{
    CancelToken, Distance, OffsetError, OffsetParams, OffsetReport, ProgressEvent, RelaxOptions,
    offset,
};

/// One cell of the layer, as point indices in VTK order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// VTK_WEDGE (13): `(0,1,2)` is a triangle whose right-hand normal points
    /// away from the triangle `(3,4,5)`; `k` and `k + 3` are joined.
    Wedge([u32; 6]),
    /// VTK_HEXAHEDRON (12): `(0,1,2,3)` is a quad whose right-hand normal
    /// points towards `(4,5,6,7)`; `k` and `k + 4` are joined.
    Hexahedron([u32; 8]),
}

impl Cell {
    /// Point indices.
    pub fn points(&self) -> &[u32] {
        match self {
            Cell::Wedge(p) => p,
            Cell::Hexahedron(p) => p,
        }
    }

    /// The VTK cell type number.
    pub fn vtk_type(&self) -> u8 {
        match self {
            Cell::Wedge(_) => 13,
            Cell::Hexahedron(_) => 12,
        }
    }

    /// For each corner, its three edge neighbours ordered so that a valid
    /// (right-handed) cell has a positive determinant.
    fn corner_neighbours(&self) -> &'static [[usize; 4]] {
        match self {
            // Verdict's hexahedron corners.
            Cell::Hexahedron(_) => &[
                [0, 1, 3, 4],
                [1, 2, 0, 5],
                [2, 3, 1, 6],
                [3, 0, 2, 7],
                [4, 7, 5, 0],
                [5, 4, 6, 1],
                [6, 5, 7, 2],
                [7, 6, 4, 3],
            ],
            // The base (0,1,2) faces away from the top, so (prev, next, up) at the base
            // and (next, prev, down) at the top are right-handed.
            Cell::Wedge(_) => &[
                [0, 2, 1, 3],
                [1, 0, 2, 4],
                [2, 1, 0, 5],
                [3, 4, 5, 0],
                [4, 5, 3, 1],
                [5, 3, 4, 2],
            ],
        }
    }

    /// Scaled Jacobian at every corner: `det(e1, e2, e3) / (|e1| |e2| |e3|)`
    /// of the three edges leaving it (1 for a right prism or a cube, <= 0 inverted).
    pub fn corner_jacobians(&self, x: &[DVec3]) -> Vec<f64> {
        let p = self.points();
        self.corner_neighbours()
            .iter()
            .map(|[c, a, b, d]| {
                let o = x[p[*c] as usize];
                let (e1, e2, e3) = (
                    x[p[*a] as usize] - o,
                    x[p[*b] as usize] - o,
                    x[p[*d] as usize] - o,
                );
                let l = e1.length() * e2.length() * e3.length();
                if l > 0.0 {
                    e1.cross(e2).dot(e3) / l
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// A layer mesh: points of every sub-surface, then cells.
#[derive(Clone, Debug, Default)]
pub struct Layer {
    /// `K + 1` copies of the surface's vertices: surface `k` at `k * |V|`.
    pub points: Vec<DVec3>,
    /// `faces x K` cells, sub-step by sub-step.
    pub cells: Vec<Cell>,
}

/// Minimum and mean of the corner scaled Jacobians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerQuality {
    /// Smallest corner scaled Jacobian (> 0: no inverted corner).
    pub min: f64,
    /// Mean over all corners.
    pub mean: f64,
    /// Cells with a corner at or below 0.
    pub inverted: usize,
}

/// Why a layer could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LayerError {
    /// At least one sub-step is needed.
    #[error("the layer needs at least one sub-step (--layers >= 1)")]
    NoLayers,
    /// A polygon that is neither a triangle nor a quad.
    #[error("polygon {index} has {sides} corners; the layer takes triangles and quads only")]
    Polygon {
        /// Polygon index.
        index: usize,
        /// Corner count.
        sides: usize,
    },
    /// The surfaces do not share the polygons' vertex numbering.
    #[error("surface {surface} has {got} vertices, the polygons need {need}")]
    Vertices {
        /// Surface index.
        surface: usize,
        /// Its vertex count.
        got: usize,
        /// One more than the largest polygon index.
        need: usize,
    },
    /// An offset sub-step failed.
    #[error("offset sub-step {step}: {source}")]
    Offset {
        /// Sub-step, from 1.
        step: usize,
        /// The engine's error.
        source: OffsetError,
    },
    /// Writing the file failed.
    #[error(transparent)]
    Io(#[from] MeshError),
}

/// The surfaces of `mesh` after each of `layers` sub-steps of `distance`/`layers`
/// (model units, signed), tangential relaxation off; entry 0 is the input.
pub fn offset_surfaces(
    mesh: &TriMesh,
    distance: f64,
    layers: usize,
    params: &OffsetParams,
) -> Result<(Vec<Vec<DVec3>>, Vec<OffsetReport>), LayerError> {
    offset_surfaces_with(
        mesh,
        distance,
        layers,
        params,
        &mut |_, _| {},
        &CancelToken::new(),
    )
}

/// [`offset_surfaces`], telling `progress` each offset event with the
/// number of the layer (from 1) it belongs to; once `cancel` fires, the
/// surfaces finished so far are returned.
pub fn offset_surfaces_with(
    mesh: &TriMesh,
    distance: f64,
    layers: usize,
    params: &OffsetParams,
    progress: &mut dyn FnMut(usize, &ProgressEvent),
    cancel: &CancelToken,
) -> Result<(Vec<Vec<DVec3>>, Vec<OffsetReport>), LayerError> {
    if layers == 0 {
        return Err(LayerError::NoLayers);
    }
    let step = OffsetParams {
        distance: Distance::Absolute(distance / layers as f64),
        relax: RelaxOptions {
            enabled: false,
            ..params.relax
        },
        ..params.clone()
    };
    let mut surfaces = vec![mesh.positions.clone()];
    let mut reports = Vec::new();
    let mut current = mesh.clone();
    for k in 1..=layers {
        if cancel.is_cancelled() {
            break;
        }
        let mut on_event = |e: &ProgressEvent| progress(k, e);
        let (next, report) = offset(&current, &step, &mut on_event, cancel)
            .map_err(|source| LayerError::Offset { step: k, source })?;
        if report.cancelled {
            break;
        }
        surfaces.push(next.positions.clone());
        reports.push(report);
        current = next;
    }
    Ok((surfaces, reports))
}

/// Connects consecutive `surfaces` (same vertex numbering) over `polygons`
/// (triangles and quads, counter-clockwise seen from outside) into cells;
/// `outward` says whether the surfaces move along the polygons' normals.
pub fn build_layer(
    surfaces: &[Vec<DVec3>],
    polygons: &[Vec<u32>],
    outward: bool,
) -> Result<Layer, LayerError> {
    if surfaces.len() < 2 {
        return Err(LayerError::NoLayers);
    }
    let need = polygons
        .iter()
        .flatten()
        .map(|&v| v as usize + 1)
        .max()
        .unwrap_or(0);
    let nv = surfaces[0].len();
    for (s, x) in surfaces.iter().enumerate() {
        if x.len() != nv || x.len() < need {
            return Err(LayerError::Vertices {
                surface: s,
                got: x.len(),
                need: need.max(nv),
            });
        }
    }
    let n = nv as u32;
    let mut cells = Vec::with_capacity(polygons.len() * (surfaces.len() - 1));
    for k in 0..surfaces.len() as u32 - 1 {
        // The lower cap is the one the polygon normal points away from.
        let (lo, hi) = if outward { (k, k + 1) } else { (k + 1, k) };
        for (index, poly) in polygons.iter().enumerate() {
            let at = |layer: u32, i: usize| layer * n + poly[i];
            cells.push(match poly.len() {
                3 => Cell::Wedge([
                    at(lo, 0),
                    at(lo, 2),
                    at(lo, 1),
                    at(hi, 0),
                    at(hi, 2),
                    at(hi, 1),
                ]),
                4 => Cell::Hexahedron([
                    at(lo, 0),
                    at(lo, 1),
                    at(lo, 2),
                    at(lo, 3),
                    at(hi, 0),
                    at(hi, 1),
                    at(hi, 2),
                    at(hi, 3),
                ]),
                sides => return Err(LayerError::Polygon { index, sides }),
            });
        }
    }
    Ok(Layer {
        points: surfaces.concat(),
        cells,
    })
}

impl Layer {
    /// Minimum and mean corner scaled Jacobian over all cells.
    pub fn quality(&self) -> LayerQuality {
        let (mut min, mut sum, mut count, mut inverted) = (f64::INFINITY, 0.0, 0usize, 0usize);
        for c in &self.cells {
            let j = c.corner_jacobians(&self.points);
            if j.iter().any(|&v| v <= 0.0) {
                inverted += 1;
            }
            for v in j {
                min = min.min(v);
                sum += v;
                count += 1;
            }
        }
        LayerQuality {
            min: if count > 0 { min } else { 0.0 },
            mean: if count > 0 { sum / count as f64 } else { 0.0 },
            inverted,
        }
    }

    /// Writes a legacy ASCII VTK unstructured grid (via a temporary file).
    pub fn write_vtk(&self, path: &Path) -> Result<(), LayerError> {
        write_atomic(path, |w| {
            writeln!(w, "# vtk DataFile Version 3.0")?;
            writeln!(w, "wnoffset padding layer")?;
            writeln!(w, "ASCII")?;
            writeln!(w, "DATASET UNSTRUCTURED_GRID")?;
            writeln!(w, "POINTS {} double", self.points.len())?;
            for p in &self.points {
                // `{:?}` prints the shortest string that reads back to the same f64.
                writeln!(w, "{:?} {:?} {:?}", p.x, p.y, p.z)?;
            }
            let size: usize = self.cells.iter().map(|c| c.points().len() + 1).sum();
            writeln!(w, "CELLS {} {size}", self.cells.len())?;
            for c in &self.cells {
                write!(w, "{}", c.points().len())?;
                for p in c.points() {
                    write!(w, " {p}")?;
                }
                writeln!(w)?;
            }
            writeln!(w, "CELL_TYPES {}", self.cells.len())?;
            for c in &self.cells {
                writeln!(w, "{}", c.vtk_type())?;
            }
            Ok(())
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_cells_have_unit_jacobians_and_flipped_ones_negative() {
        // A unit square and a right triangle, lifted by 1 along their normal (+z).
        let base = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
        ];
        let top: Vec<DVec3> = base.iter().map(|p| *p + DVec3::Z).collect();
        let polys = vec![vec![0, 1, 2, 3], vec![0, 1, 3]];
        let layer = build_layer(&[base.clone(), top.clone()], &polys, true).unwrap();
        assert_eq!(layer.cells.len(), 2);
        let hex = layer.cells[0].corner_jacobians(&layer.points);
        assert!(hex.iter().all(|j| (j - 1.0).abs() < 1e-12), "{hex:?}");
        // The right triangle's corners: 1 at the right angle, sin 45 deg at the others.
        let mut wedge = layer.cells[1].corner_jacobians(&layer.points);
        wedge.sort_by(f64::total_cmp);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        for (j, e) in wedge.iter().zip([s, s, s, s, 1.0, 1.0]) {
            assert!((j - e).abs() < 1e-12, "{wedge:?}");
        }
        // Moving against the normal with the wrong flag inverts every corner.
        let q = build_layer(&[base, top], &polys, false).unwrap().quality();
        assert_eq!(q.inverted, 2);
        assert!(q.mean < 0.0 && q.min < 0.0, "{q:?}");
    }
}
