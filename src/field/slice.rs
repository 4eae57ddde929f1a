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
    /// The grid's plane as `(unit normal, offset)`: its points `p` have
    /// `normal . p = offset`; the normal is `step_u x step_v`'s direction
    /// (`DVec3::ZERO` for a degenerate grid).
    pub fn plane(&self) -> (DVec3, f64) {
        let n = self.step_u.cross(self.step_v).normalize_or_zero();
        (n, n.dot(self.origin))
    }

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

/// The box `(lo, hi)` widened, about its centre, along the shorter of
/// `axis`'s two image axes until both in-plane sides are equal, so that
/// [`slice_axis_aligned`] gives a `res x res` image with square pixels
/// (a fixed image size for stacks of slices) and the mesh in its middle.
pub fn square_in_plane(lo: DVec3, hi: DVec3, axis: Axis) -> (DVec3, DVec3) {
    let (iu, iv) = axis.image_axes();
    let side = (hi[iu] - lo[iu]).max(hi[iv] - lo[iv]);
    let (mut lo, mut hi) = (lo, hi);
    for i in [iu, iv] {
        let grow = 0.5 * (side - (hi[i] - lo[i]));
        lo[i] -= grow;
        hi[i] += grow;
    }
    (lo, hi)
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
    sample_grid(
        field,
        axis,
        offset,
        [width, height],
        origin,
        [step_u, step_v],
    )
}

/// Samples `field` on the plane with normal `normal` (any direction, need not
/// be unit) at fraction `at` (0..=1) of the box `(lo, hi)`'s extent along the
/// normal. The image covers the projection of the box padded by `pad`
/// (fraction of its largest side); its horizontal axis is the image axis of
/// the normal's dominant [`Axis`] projected into the plane, so an
/// axis-aligned normal gives the same samples as [`slice_axis_aligned`].
/// The grid's `axis` is that dominant axis and its `offset` the plane's
/// signed distance from the origin along the unit normal. `None` for a zero
/// or non-finite normal.
pub fn slice_plane(
    field: &SmoothedWindingNumber,
    lo: DVec3,
    hi: DVec3,
    normal: DVec3,
    at: f64,
    res: usize,
    pad: f64,
) -> Option<SliceGrid> {
    let n = normal.try_normalize()?;
    let res = res.max(2);
    let axis = [Axis::X, Axis::Y, Axis::Z][n.abs().max_position()];
    let (iu, iv) = axis.image_axes();
    let mut eu = DVec3::ZERO;
    eu[iu] = 1.0;
    let u = (eu - eu.dot(n) * n).normalize();
    let mut v = n.cross(u);
    if v[iv] < 0.0 {
        v = -v;
    }
    let corners = |lo: DVec3, hi: DVec3| {
        (0..8).map(move |i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
    };
    let (s0, s1) = corners(lo, hi).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
        (a.min(n.dot(c)), b.max(n.dot(c)))
    });
    let offset = s0 + at * (s1 - s0);
    let margin = DVec3::splat(pad * (hi - lo).max_element());
    let (mut u0, mut u1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for c in corners(lo - margin, hi + margin) {
        (u0, u1) = (u0.min(u.dot(c)), u1.max(u.dot(c)));
        (v0, v1) = (v0.min(v.dot(c)), v1.max(v.dot(c)));
    }
    let longest = (u1 - u0).max(v1 - v0).max(f64::MIN_POSITIVE);
    let h = longest / res as f64;
    let width = (((u1 - u0) / h).round() as usize).max(1);
    let height = (((v1 - v0) / h).round() as usize).max(1);
    let origin = offset * n + (u0 + 0.5 * h) * u + (v0 + 0.5 * h) * v;
    let (step_u, step_v) = (h * u, h * v);
    Some(sample_grid(
        field,
        axis,
        offset,
        [width, height],
        origin,
        [step_u, step_v],
    ))
}

/// `W` at the `width x height` cell centres `origin + c step_u + r step_v`
/// (row-major), as a [`SliceGrid`].
fn sample_grid(
    field: &SmoothedWindingNumber,
    axis: Axis,
    offset: f64,
    [width, height]: [usize; 2],
    origin: DVec3,
    [step_u, step_v]: [DVec3; 2],
) -> SliceGrid {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_plane_holds_its_samples() {
        let grid = SliceGrid {
            axis: Axis::Z,
            offset: 0.0,
            width: 3,
            height: 2,
            origin: DVec3::new(1.0, 2.0, 3.0),
            step_u: DVec3::new(0.1, 0.1, 0.0),
            step_v: DVec3::new(0.0, 0.2, 0.2),
            values: vec![0.0; 6],
        };
        let (n, d) = grid.plane();
        assert!((n.length() - 1.0).abs() < 1e-12);
        for (c, r) in [(0, 0), (2, 0), (1, 1), (2, 1)] {
            assert!((n.dot(grid.point(c, r)) - d).abs() < 1e-12);
        }
    }
    use crate::field::FieldOptions;
    use crate::mesh::icosphere;

    fn field() -> (SmoothedWindingNumber, DVec3, DVec3) {
        let mesh = icosphere(2, 1.0);
        let (lo, hi) = mesh.bounding_box().unwrap();
        let f = SmoothedWindingNumber::new(&mesh, 0.05, FieldOptions::default()).unwrap();
        (f, lo, hi)
    }

    #[test]
    fn axis_normal_matches_axis_aligned_slice() {
        let (f, lo, hi) = field();
        for (axis, n) in [
            (Axis::X, DVec3::X),
            (Axis::Y, DVec3::Y),
            (Axis::Z, DVec3::Z),
        ] {
            let a = slice_axis_aligned(&f, lo, hi, axis, 0.3, 40, 0.1);
            let b = slice_plane(&f, lo, hi, 2.0 * n, 0.3, 40, 0.1).unwrap();
            assert_eq!((a.width, a.height, a.axis), (b.width, b.height, b.axis));
            assert!((a.offset - b.offset).abs() < 1e-12);
            for (r, c) in [(0, 0), (a.height - 1, a.width - 1), (7, 11)] {
                assert!((a.point(c, r) - b.point(c, r)).length() < 1e-12, "{axis:?}");
            }
            assert!(
                a.values
                    .iter()
                    .zip(&b.values)
                    .all(|(x, y)| (x - y).abs() < 1e-12)
            );
        }
    }

    #[test]
    fn a_squared_box_gives_a_square_image_centred_on_the_mesh() {
        let (f, _, _) = field();
        // A flat box: 3 wide, 1 tall in the z plane's image axes.
        let (lo, hi) = (DVec3::new(-1.5, -0.5, -1.0), DVec3::new(1.5, 0.5, 1.0));
        let plain = slice_axis_aligned(&f, lo, hi, Axis::Z, 0.5, 64, 0.05);
        assert!(plain.height < plain.width);
        let (slo, shi) = square_in_plane(lo, hi, Axis::Z);
        let g = slice_axis_aligned(&f, slo, shi, Axis::Z, 0.5, 64, 0.05);
        assert_eq!((g.width, g.height), (64, 64));
        assert_eq!((slo.x, shi.x, slo.z, shi.z), (lo.x, hi.x, lo.z, hi.z));
        assert!((slo.y + 1.5).abs() < 1e-12 && (shi.y - 1.5).abs() < 1e-12);
        // The same plane and centre: the middle cell is the same point.
        let mid = 0.5 * (g.point(31, 31) + g.point(32, 32));
        assert!(mid.length() < 1e-12, "{mid}");
    }

    #[test]
    fn tilted_plane_samples_lie_on_it_and_cover_the_box() {
        let (f, lo, hi) = field();
        let n = DVec3::new(1.0, 2.0, -0.5);
        let g = slice_plane(&f, lo, hi, n, 0.5, 64, 0.05).unwrap();
        let unit = n.normalize();
        assert_eq!(g.axis, Axis::Y);
        assert!(g.width.max(g.height) == 64);
        // Through the sphere's centre (a symmetric box, halfway).
        assert!(g.offset.abs() < 1e-12);
        for (c, r) in [(0, 0), (g.width - 1, 0), (3, g.height - 1)] {
            assert!((unit.dot(g.point(c, r)) - g.offset).abs() < 1e-12);
        }
        // Square pixels, orthogonal axes, and the box's shadow inside the image.
        assert!((g.step_u.length() - g.step_v.length()).abs() < 1e-12);
        assert!(g.step_u.dot(g.step_v).abs() < 1e-12 && g.step_u.dot(unit).abs() < 1e-12);
        let (u, v) = (g.step_u.normalize(), g.step_v.normalize());
        let half = 0.5 * g.step_u.length();
        let a = g.origin - half * (u + v);
        let umax = (g.width as f64 - 0.5) * g.step_u.length() + half;
        let vmax = (g.height as f64 - 0.5) * g.step_v.length() + half;
        for i in 0..8 {
            let c = DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let (pu, pv) = ((c - a).dot(u), (c - a).dot(v));
            assert!(pu > 0.0 && pu < umax + 1e-9 && pv > 0.0 && pv < vmax + 1e-9);
        }
        // Inside near the centre, outside at the corners.
        let mut ws = crate::field::FieldWorkspace::new();
        let mid = g.value(g.width / 2, g.height / 2);
        assert!(mid > 0.9, "{mid}");
        assert!(g.value(0, 0) < 0.1);
        // The batch (far field by expansions) agrees with single evaluations.
        let p = g.point(5, 9);
        let d = (f.value(p, &mut ws) - g.value(5, 9)).abs();
        assert!(d < 1e-5, "{d}");
        assert!(slice_plane(&f, lo, hi, DVec3::ZERO, 0.5, 64, 0.0).is_none());
    }
}
