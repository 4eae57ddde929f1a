//! Sampling the field on an axis-aligned plane, and turning samples into colours.

use super::swn::SmoothedWindingNumber;
use glam::DVec3;

/// A coordinate axis; the slice plane is perpendicular to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Plane x = const, image axes (y, z).
    X,
    /// Plane y = const, image axes (x, z).
    Y,
    /// Plane z = const, image axes (x, y).
    Z,
}

impl Axis {
    /// Index of the normal axis (0, 1, 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// Indices of the image's horizontal and vertical axes.
    pub fn image_axes(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        }
    }
}

/// Field samples on a regular grid in a plane.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceGrid {
    /// Plane normal axis.
    pub axis: Axis,
    /// Plane coordinate along `axis` (model units).
    pub offset: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Centre of sample (0, 0), model units.
    pub origin: DVec3,
    /// Step between columns.
    pub step_u: DVec3,
    /// Step between rows.
    pub step_v: DVec3,
    /// Row-major values, row 0 at the smallest vertical coordinate.
    pub values: Vec<f64>,
}

impl SliceGrid {
    /// Position of sample `(col, row)`.
    pub fn point(&self, col: usize, row: usize) -> DVec3 {
        self.origin + col as f64 * self.step_u + row as f64 * self.step_v
    }

    /// Value at `(col, row)`.
    pub fn value(&self, col: usize, row: usize) -> f64 {
        self.values[row * self.width + col]
    }

    /// RGBA8 pixels, top row first (vertical axis pointing up): values in [0, 1]
    /// through a blue–white–red map, and each `(level, colour)` contour drawn
    /// where neighbouring samples straddle the level.
    pub fn to_rgba(&self, contours: &[(f64, [u8; 4])]) -> Vec<u8> {
        let mut px = Vec::with_capacity(self.width * self.height * 4);
        for img_row in 0..self.height {
            let row = self.height - 1 - img_row;
            for col in 0..self.width {
                let w = self.value(col, row);
                let mut c = colormap(w);
                for &(level, colour) in contours {
                    let crosses =
                        |c2: usize, r2: usize| (self.value(c2, r2) - level) * (w - level) <= 0.0;
                    let hit = (col + 1 < self.width && crosses(col + 1, row))
                        || (row + 1 < self.height && crosses(col, row + 1));
                    if hit {
                        c = colour;
                    }
                }
                px.extend_from_slice(&c);
            }
        }
        px
    }
}

/// Blue (0) – white (0.5) – red (1) map of a winding-number value; values outside [0, 1] saturate.
pub fn colormap(w: f64) -> [u8; 4] {
    let t = if w.is_finite() {
        w.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let (r, g, b) = if t < 0.5 {
        let s = t / 0.5;
        (0.23 + 0.77 * s, 0.30 + 0.70 * s, 0.75 + 0.25 * s)
    } else {
        let s = (t - 0.5) / 0.5;
        (1.0 - 0.29 * s, 1.0 - 0.98 * s, 1.0 - 0.85 * s)
    };
    let q = |x: f64| (x * 255.0).round() as u8;
    [q(r), q(g), q(b), 255]
}

/// Samples `field` on the plane perpendicular to `axis` at fraction `at` (0..=1) of
/// the box `(lo, hi)`, which is padded by `pad` (fraction of its size) in-plane.
/// The longer in-plane side gets `res` samples, the other proportionally many.
pub fn slice_axis_aligned(
    field: &SmoothedWindingNumber,
    lo: DVec3,
    hi: DVec3,
    axis: Axis,
    at: f64,
    res: usize,
    pad: f64,
) -> SliceGrid {
    let res = res.max(2);
    let (iu, iv) = axis.image_axes();
    let size = hi - lo;
    let margin = pad * size.max_element();
    let (u0, u1) = (lo[iu] - margin, hi[iu] + margin);
    let (v0, v1) = (lo[iv] - margin, hi[iv] + margin);
    let longest = (u1 - u0).max(v1 - v0).max(f64::MIN_POSITIVE);
    let h = longest / res as f64;
    let width = (((u1 - u0) / h).round() as usize).max(1);
    let height = (((v1 - v0) / h).round() as usize).max(1);
    let offset = lo[axis.index()] + at * size[axis.index()];
    let mut origin = DVec3::ZERO;
    origin[axis.index()] = offset;
    origin[iu] = u0 + 0.5 * h;
    origin[iv] = v0 + 0.5 * h;
    let mut step_u = DVec3::ZERO;
    step_u[iu] = h;
    let mut step_v = DVec3::ZERO;
    step_v[iv] = h;
    let points: Vec<DVec3> = (0..height)
        .flat_map(|r| (0..width).map(move |c| origin + c as f64 * step_u + r as f64 * step_v))
        .collect();
    let values = field.values(&points);
    SliceGrid {
        axis,
        offset,
        width,
        height,
        origin,
        step_u,
        step_v,
        values,
    }
}
