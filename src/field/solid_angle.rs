//! The solid angle of a triangle (Van Oosterom–Strackee): the field of a face
//! far from a query, where the smoothed kernel equals the plain one.

use super::kernel::{fast_atan2, fast_atan2_lanes};
use glam::DVec3;

/// Signed solid angle of a triangle seen from `q` (Van Oosterom–Strackee); negative
/// when `q` is on the side its normal points to.
#[inline]
pub fn solid_angle(v: &[DVec3; 3], q: DVec3) -> f64 {
    let a = v[0] - q;
    let b = v[1] - q;
    let c = v[2] - q;
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * fast_atan2(det, den)
}

/// [`solid_angle`] of one triangle at `L` points given by axis
/// (`q[axis][lane]`), bit for bit the scalar result in every lane.
#[inline(always)]
pub(crate) fn solid_angles<const L: usize>(v: &[DVec3; 3], q: &[[f64; L]; 3]) -> [f64; L] {
    let dot = |u: [f64; 3], w: [f64; 3]| (u[0] * w[0]) + (u[1] * w[1]) + (u[2] * w[2]);
    let cross = |u: [f64; 3], w: [f64; 3]| {
        [
            u[1] * w[2] - w[1] * u[2],
            u[2] * w[0] - w[2] * u[0],
            u[0] * w[1] - w[0] * u[1],
        ]
    };
    let mut det = [0.0; L];
    let mut den = [0.0; L];
    for l in 0..L {
        let rel = |p: DVec3| [p.x - q[0][l], p.y - q[1][l], p.z - q[2][l]];
        let (a, b, c) = (rel(v[0]), rel(v[1]), rel(v[2]));
        let (la, lb, lc) = (dot(a, a).sqrt(), dot(b, b).sqrt(), dot(c, c).sqrt());
        det[l] = dot(a, cross(b, c));
        den[l] = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    }
    let half = fast_atan2_lanes(&det, &den);
    std::array::from_fn(|l| 2.0 * half[l])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points per lane group in the test (any lane count works).
    const LANES: usize = 4;

    /// The leaf stage hands these lane values to the triangle integrals in
    /// place of [`solid_angle()`], so they must be its results exactly.
    #[test]
    fn lane_solid_angles_are_the_scalar_ones_bit_for_bit() {
        let v = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.3, 0.05, 0.02),
            DVec3::new(0.1, 0.25, -0.04),
        ];
        let mut points: Vec<DVec3> = (0..400)
            .map(|i| {
                let t = i as f64 * 0.137;
                DVec3::new(t.sin(), (1.7 * t).cos(), 0.3 * (0.5 * t).sin()) * (0.05 + 0.01 * t)
            })
            .collect();
        // Corners, an edge midpoint and a point in the plane: 0 / 0 cases.
        points.extend([v[0], v[1], 0.5 * (v[1] + v[2]), (v[0] + v[1] + v[2]) / 3.0]);
        for block in points.chunks_exact(LANES) {
            let lanes: [[f64; LANES]; 3] =
                std::array::from_fn(|axis| std::array::from_fn(|l| block[l][axis]));
            let omega = solid_angles(&v, &lanes);
            for (l, q) in block.iter().enumerate() {
                assert_eq!(omega[l].to_bits(), solid_angle(&v, *q).to_bits(), "q = {q}");
            }
        }
    }
}
