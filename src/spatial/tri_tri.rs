//! Exact triangle-triangle intersection tests on closed triangles.
//!
//! Every decision is the sign of an exact orientation predicate (Shewchuk's
//! adaptive `orient3d` / `orient2d` from the `robust` crate), so touching
//! configurations (a vertex on a face, an edge on an edge, coplanar contact)
//! are classified exactly instead of by a tolerance.
//!
//! The general test is Möller's plane rejection followed by a reduction that
//! is easy to prove for every degenerate case: two non-degenerate closed
//! triangles meet if and only if an edge of one meets the other. (Not
//! coplanar: the intersection is a piece of the line where the two planes
//! meet, and its end lies on the boundary of one triangle, i.e. on one of its
//! edges, and inside the other. Coplanar: the intersection is a convex polygon
//! whose boundary is made of edge pieces of the two triangles.) Each
//! edge-triangle test is itself exact: the segment crosses the plane (signs
//! of two `orient3d`) and its line passes through the triangle (the three
//! `orient3d` of the line with the triangle's edges agree), or, in the
//! coplanar case, a 2D test on the projection that drops the coordinate of
//! the normal's largest component (an affine bijection of the plane, so
//! exact).
//!
//! Degenerate triangles (collinear corners, decided exactly) are not tested:
//! callers count them separately.

use glam::DVec3;
use robust::{Coord, Coord3D, orient2d, orient3d};

/// Exact sign of the orientation of `d` against the plane through `a, b, c`:
/// +1, -1, or 0 when the four points are coplanar.
#[inline]
pub fn orient3d_sign(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
    let c3 = |p: DVec3| Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    };
    sign(orient3d(c3(a), c3(b), c3(c), c3(d)))
}

#[inline]
fn sign(v: f64) -> i8 {
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// A 2D point: a 3D point with one coordinate dropped.
type P2 = [f64; 2];

#[inline]
fn orient2d_sign(a: P2, b: P2, c: P2) -> i8 {
    let c2 = |p: P2| Coord { x: p[0], y: p[1] };
    sign(orient2d(c2(a), c2(b), c2(c)))
}

/// Drops coordinate `axis` of `p` (keeping the other two in cyclic order, so
/// a projection along +axis keeps the orientation of the triangle).
#[inline]
fn project(p: DVec3, axis: usize) -> P2 {
    match axis {
        0 => [p.y, p.z],
        1 => [p.z, p.x],
        _ => [p.x, p.y],
    }
}

/// An axis along which the triangle projects to a non-degenerate 2D triangle,
/// or `None` when its corners are collinear (decided exactly).
///
/// The float normal's largest component is tried first (the best-conditioned
/// projection); the exact 2D orientation confirms the choice.
pub fn projection_axis(t: &[DVec3; 3]) -> Option<usize> {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).abs();
    let first = if n.x >= n.y && n.x >= n.z {
        0
    } else if n.y >= n.z {
        1
    } else {
        2
    };
    [first, (first + 1) % 3, (first + 2) % 3]
        .into_iter()
        .find(|&axis| {
            orient2d_sign(
                project(t[0], axis),
                project(t[1], axis),
                project(t[2], axis),
            ) != 0
        })
}

/// Whether the triangle's corners are collinear (or coincide), exactly.
pub fn is_degenerate(t: &[DVec3; 3]) -> bool {
    projection_axis(t).is_none()
}

/// Closed 2D point-in-triangle test; `o` is the exact orientation of the triangle (non-zero).
#[inline]
fn point_in_triangle_2d(p: P2, t: &[P2; 3], o: i8) -> bool {
    (0..3).all(|i| orient2d_sign(t[i], t[(i + 1) % 3], p) * o >= 0)
}

/// Whether `p`, known to be collinear with segment `ab`, lies on the closed segment.
#[inline]
fn on_segment_2d(a: P2, b: P2, p: P2) -> bool {
    (0..2).all(|k| a[k].min(b[k]) <= p[k] && p[k] <= a[k].max(b[k]))
}

/// Closed 2D segment-segment intersection (touching and collinear overlap count).
fn segments_intersect_2d(a: P2, b: P2, c: P2, d: P2) -> bool {
    let o1 = orient2d_sign(a, b, c);
    let o2 = orient2d_sign(a, b, d);
    let o3 = orient2d_sign(c, d, a);
    let o4 = orient2d_sign(c, d, b);
    if o1 * o2 < 0 && o3 * o4 < 0 {
        return true;
    }
    (o1 == 0 && on_segment_2d(a, b, c))
        || (o2 == 0 && on_segment_2d(a, b, d))
        || (o3 == 0 && on_segment_2d(c, d, a))
        || (o4 == 0 && on_segment_2d(c, d, b))
}

/// Closed 2D segment-triangle intersection; the triangle is non-degenerate.
fn segment_triangle_2d(p: P2, q: P2, t: &[P2; 3]) -> bool {
    let o = orient2d_sign(t[0], t[1], t[2]);
    point_in_triangle_2d(p, t, o)
        || point_in_triangle_2d(q, t, o)
        || (0..3).any(|i| segments_intersect_2d(p, q, t[i], t[(i + 1) % 3]))
}

/// Closed segment `pq` against the closed non-degenerate triangle `t`, with
/// `sp`, `sq` the exact orientations of `p`, `q` against `t`'s plane.
fn segment_triangle_signed(
    p: DVec3,
    q: DVec3,
    t: &[DVec3; 3],
    sp: i8,
    sq: i8,
    axis: usize,
) -> bool {
    if sp * sq > 0 {
        return false;
    }
    if sp == 0 && sq == 0 {
        let t2 = [
            project(t[0], axis),
            project(t[1], axis),
            project(t[2], axis),
        ];
        return segment_triangle_2d(project(p, axis), project(q, axis), &t2);
    }
    // The segment meets the plane in exactly one point; it lies in the closed
    // triangle iff the line pq does not pass strictly outside any edge.
    let s: [i8; 3] = [
        orient3d_sign(p, q, t[0], t[1]),
        orient3d_sign(p, q, t[1], t[2]),
        orient3d_sign(p, q, t[2], t[0]),
    ];
    !(s.contains(&1) && s.contains(&-1))
}

/// Whether the closed segment `pq` meets the closed triangle `t`; `false` when
/// `t` is degenerate.
pub fn segment_triangle_intersect(p: DVec3, q: DVec3, t: &[DVec3; 3]) -> bool {
    let Some(axis) = projection_axis(t) else {
        return false;
    };
    let sp = orient3d_sign(t[0], t[1], t[2], p);
    let sq = orient3d_sign(t[0], t[1], t[2], q);
    segment_triangle_signed(p, q, t, sp, sq, axis)
}

/// Whether two closed, non-degenerate triangles share at least one point
/// (crossing, touching and coplanar overlap all count); `false` when either
/// is degenerate.
pub fn triangles_intersect(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    let (Some(axis_a), Some(axis_b)) = (projection_axis(a), projection_axis(b)) else {
        return false;
    };
    // Möller's rejection: all of one triangle strictly on one side of the other's plane.
    let sb = b.map(|p| orient3d_sign(a[0], a[1], a[2], p));
    if sb[0] == sb[1] && sb[1] == sb[2] && sb[0] != 0 {
        return false;
    }
    let sa = a.map(|p| orient3d_sign(b[0], b[1], b[2], p));
    if sa[0] == sa[1] && sa[1] == sa[2] && sa[0] != 0 {
        return false;
    }
    if sb == [0, 0, 0] {
        // Coplanar: project both with the axis that keeps `a` non-degenerate
        // (it keeps `b` non-degenerate too, being a bijection of the plane).
        let a2 = a.map(|p| project(p, axis_a));
        let b2 = b.map(|p| project(p, axis_a));
        return (0..3).any(|i| segment_triangle_2d(a2[i], a2[(i + 1) % 3], &b2))
            || (0..3).any(|i| segment_triangle_2d(b2[i], b2[(i + 1) % 3], &a2));
    }
    (0..3).any(|i| {
        let j = (i + 1) % 3;
        segment_triangle_signed(a[i], a[j], b, sa[i], sa[j], axis_b)
    }) || (0..3).any(|i| {
        let j = (i + 1) % 3;
        segment_triangle_signed(b[i], b[j], a, sb[i], sb[j], axis_a)
    })
}

/// Whether the closed segment `pq` passes strictly through the interior of
/// the non-degenerate triangle `t`: its ends strictly on opposite sides of
/// the plane and the crossing point strictly inside (not on an edge).
pub fn segment_pierces_interior(p: DVec3, q: DVec3, t: &[DVec3; 3]) -> bool {
    let sp = orient3d_sign(t[0], t[1], t[2], p);
    let sq = orient3d_sign(t[0], t[1], t[2], q);
    if sp * sq >= 0 {
        return false;
    }
    let s0 = orient3d_sign(p, q, t[0], t[1]);
    s0 != 0 && s0 == orient3d_sign(p, q, t[1], t[2]) && s0 == orient3d_sign(p, q, t[2], t[0])
}

/// Whether two non-degenerate triangles cross transversally: an edge of one
/// passes strictly through the interior of the other. Contact that is only
/// touching (a vertex or an edge on the other, coplanar overlap) is not a
/// crossing; this tells interpenetration apart from parts resting on each other.
pub fn triangles_cross(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    (0..3).any(|i| segment_pierces_interior(a[i], a[(i + 1) % 3], b))
        || (0..3).any(|i| segment_pierces_interior(b[i], b[(i + 1) % 3], a))
}

/// Two faces that share the edge `uv`: `a = (u, v, x)` and `b = (u, v, y)` as
/// point sets. They meet beyond the edge iff they are coplanar and `x`, `y`
/// lie strictly on the same side of the line `uv` (folded flat onto each
/// other); non-coplanar planes meet only in the line `uv`, which each
/// triangle crosses exactly in the segment `uv`.
pub fn edge_adjacent_overlap(u: DVec3, v: DVec3, x: DVec3, y: DVec3) -> bool {
    if orient3d_sign(u, v, x, y) != 0 {
        return false;
    }
    let Some(axis) = projection_axis(&[u, v, x]) else {
        return false;
    };
    let (u2, v2) = (project(u, axis), project(v, axis));
    let sx = orient2d_sign(u2, v2, project(x, axis));
    let sy = orient2d_sign(u2, v2, project(y, axis));
    sx * sy > 0
}

/// Two faces that share only the vertex `p`: `a = (p, a1, a2)` and
/// `b = (p, b1, b2)`. They meet beyond `p` iff the edge of one opposite `p`
/// meets the other: the intersection is convex and contains `p`, and a ray
/// from `p` through any other common point leaves each triangle through its
/// edge opposite `p`, the nearer exit lying in both.
pub fn vertex_adjacent_overlap(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    if is_degenerate(a) || is_degenerate(b) {
        return false;
    }
    segment_triangle_intersect(a[1], a[2], b) || segment_triangle_intersect(b[1], b[2], a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> DVec3 {
        DVec3::new(x, y, z)
    }

    #[test]
    fn crossing_and_separated() {
        let a = [v(0., 0., 0.), v(1., 0., 0.), v(0., 1., 0.)];
        let b = [v(0.2, 0.2, -1.), v(0.2, 0.2, 1.), v(0.3, 0.4, 0.)];
        assert!(triangles_intersect(&a, &b));
        let c = [v(0.2, 0.2, 0.1), v(0.3, 0.2, 1.), v(0.3, 0.4, 0.5)];
        assert!(!triangles_intersect(&a, &c));
    }

    #[test]
    fn projection_axis_rejects_collinear() {
        assert!(is_degenerate(&[
            v(0., 0., 0.),
            v(1., 1., 1.),
            v(2., 2., 2.)
        ]));
        assert!(!is_degenerate(&[
            v(0., 0., 0.),
            v(1., 0., 0.),
            v(0., 0., 1.)
        ]));
    }
}
