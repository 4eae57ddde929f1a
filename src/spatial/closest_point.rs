//! Closest points on one triangle or one segment: the primitives below every
//! nearest-point query.

use glam::DVec3;

/// Euclidean distance from `p` to triangle `t` (Ericson, Real-Time Collision Detection 5.1.5).
pub fn point_triangle_distance(p: DVec3, t: &[DVec3; 3]) -> f64 {
    (p - closest_point_on_triangle(p, t)).length()
}

/// The point of triangle `t` closest to `p`.
pub fn closest_point_on_triangle(p: DVec3, t: &[DVec3; 3]) -> DVec3 {
    let (a, b, c) = (t[0], t[1], t[2]);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    a + ab * v + ac * w
}

/// The closest point to `p` on segment `[a, b]` (either end for a zero-length one).
#[inline]
pub fn closest_point_on_segment(p: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let d = b - a;
    let len2 = d.length_squared();
    if len2 <= 0.0 {
        return a;
    }
    a + d * ((p - a).dot(d) / len2).clamp(0.0, 1.0)
}

/// Closest point on a triangle that tolerates slivers: [`closest_point_on_triangle`]
/// divides by the triangle's area in its interior branch, so a nearly
/// collinear triangle may give a non-finite point; the closest of its three
/// edges is then exact enough, since the triangle is (nearly) those edges.
#[inline]
pub fn closest_point_on_triangle_robust(p: DVec3, t: &[DVec3; 3]) -> DVec3 {
    let q = closest_point_on_triangle(p, t);
    if q.is_finite() {
        return q;
    }
    let candidates = [
        closest_point_on_segment(p, t[0], t[1]),
        closest_point_on_segment(p, t[1], t[2]),
        closest_point_on_segment(p, t[2], t[0]),
    ];
    candidates
        .into_iter()
        .min_by(|a, b| a.distance_squared(p).total_cmp(&b.distance_squared(p)))
        .unwrap_or(t[0])
}

/// Indexed triangles, as the mesh queries read a surface: vertex positions and
/// faces as corner indices into them.
pub trait IndexedTriangles {
    /// Vertex positions.
    fn positions(&self) -> &[DVec3];
    /// Faces, each three indices into [`IndexedTriangles::positions`].
    fn faces(&self) -> &[[u32; 3]];
}

impl IndexedTriangles for (&[DVec3], &[[u32; 3]]) {
    fn positions(&self) -> &[DVec3] {
        self.0
    }
    fn faces(&self) -> &[[u32; 3]] {
        self.1
    }
}
