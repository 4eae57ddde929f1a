//! A slow, obviously correct evaluation of the smoothed winding number, used as the
//! oracle for the fast field: every face, adaptively subdivided, integrated with
//! a degree-5 rule applied directly to the kernel of eq. 11.

use super::kernel::Kernel;
use super::quadrature::DUNAVANT_7;
use crate::mesh::TriMesh;
use crate::spatial::point_triangle_distance;
use glam::DVec3;

/// Accuracy knob of the reference: a (sub)triangle is split into four while its
/// longest edge exceeds `refine * max(sigma, distance to q)`.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceOptions {
    /// Refinement ratio; smaller is more accurate. Default 0.25.
    pub refine: f64,
    /// Recursion cap. Default 12 levels.
    pub max_depth: u32,
}

impl Default for ReferenceOptions {
    fn default() -> Self {
        Self {
            refine: 0.25,
            max_depth: 12,
        }
    }
}

/// `W_sigma(q)` by brute force over all faces of `mesh`.
pub fn reference_value(mesh: &TriMesh, sigma: f64, q: DVec3, options: ReferenceOptions) -> f64 {
    let k = Kernel::new(sigma);
    (0..mesh.num_faces())
        .map(|f| {
            let tri = mesh.triangle(f);
            let cross = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            if cross.length_squared() == 0.0 {
                return 0.0;
            }
            let n = cross.normalize();
            subdivide(&k, &tri, n, q, &options, 0)
        })
        .sum()
}

fn subdivide(
    k: &Kernel,
    t: &[DVec3; 3],
    n: DVec3,
    q: DVec3,
    o: &ReferenceOptions,
    depth: u32,
) -> f64 {
    let longest = (t[1] - t[0])
        .length()
        .max((t[2] - t[1]).length())
        .max((t[0] - t[2]).length());
    let dist = point_triangle_distance(q, t);
    if depth < o.max_depth && longest > o.refine * dist.max(k.sigma()) {
        let m01 = 0.5 * (t[0] + t[1]);
        let m12 = 0.5 * (t[1] + t[2]);
        let m20 = 0.5 * (t[2] + t[0]);
        return [
            [t[0], m01, m20],
            [m01, t[1], m12],
            [m20, m12, t[2]],
            [m01, m12, m20],
        ]
        .iter()
        .map(|s| subdivide(k, s, n, q, o, depth + 1))
        .sum();
    }
    let area = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
    DUNAVANT_7
        .points
        .iter()
        .zip(DUNAVANT_7.weights)
        .map(|(b, w)| {
            let x = b[0] * t[0] + b[1] * t[1] + b[2] * t[2];
            w * area * n.dot(k.x(q, x))
        })
        .sum()
}
