//! E_sharp (paper eq. 7): keep the dihedral angle of every interior edge at its
//! input value, either as a signed angle difference or as the paper's cosine difference.

use crate::mesh::{Topology, TriMesh};
use crate::offset::params::SharpResidual;
use glam::DVec3;

/// One interior edge: `a -> b` as it runs in face `fi` (opposite corner `c`); face
/// `fj` has it as `b -> a` (opposite corner `d`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hinge {
    /// Edge start (as in `fi`).
    pub a: u32,
    /// Edge end (as in `fi`).
    pub b: u32,
    /// Corner of `fi` opposite the edge.
    pub c: u32,
    /// Corner of `fj` opposite the edge.
    pub d: u32,
    /// Input value: signed dihedral angle (radians) or normal cosine.
    pub rest: f64,
}

/// Every consistently oriented interior manifold edge of `mesh` as a hinge with
/// its rest value measured on `mesh` itself.
pub fn hinges(mesh: &TriMesh, topo: &Topology, kind: SharpResidual) -> Vec<Hinge> {
    let mut out = Vec::with_capacity(topo.num_edges());
    for e in 0..topo.num_edges() {
        let faces = topo.edge_faces(e);
        if faces.len() != 2 {
            continue;
        }
        let [u, v] = topo.edge(e);
        let Some((a, b, c)) = oriented(mesh.faces[faces[0] as usize], u, v) else {
            continue;
        };
        let Some((b2, a2, d)) = oriented(mesh.faces[faces[1] as usize], u, v) else {
            continue;
        };
        // Inconsistent orientation across this edge: no meaningful dihedral angle.
        if (a2, b2) != (a, b) {
            continue;
        }
        let mut h = Hinge {
            a,
            b,
            c,
            d,
            rest: 0.0,
        };
        h.rest = value(&h, &mesh.positions, kind);
        out.push(h);
    }
    out
}

/// `(from, to, opposite)` for the edge `{u, v}` in the cyclic order of `face`.
fn oriented(face: [u32; 3], u: u32, v: u32) -> Option<(u32, u32, u32)> {
    for k in 0..3 {
        let (p, q, r) = (face[k], face[(k + 1) % 3], face[(k + 2) % 3]);
        if (p, q) == (u, v) || (p, q) == (v, u) {
            return Some((p, q, r));
        }
    }
    None
}

/// Unit normals (and their unnormalised lengths) of the two faces of a hinge.
#[inline]
fn normals(h: &Hinge, x: &[DVec3]) -> (DVec3, f64, DVec3, f64, DVec3) {
    let (a, b, c, d) = (
        x[h.a as usize],
        x[h.b as usize],
        x[h.c as usize],
        x[h.d as usize],
    );
    let ni = (b - a).cross(c - a);
    let nj = (a - b).cross(d - b);
    let (li, lj) = (ni.length(), nj.length());
    let e = (b - a).normalize_or_zero();
    (
        ni / li.max(f64::MIN_POSITIVE),
        li,
        nj / lj.max(f64::MIN_POSITIVE),
        lj,
        e,
    )
}

/// The hinge's current value (angle in radians, or normal cosine).
pub fn value(h: &Hinge, x: &[DVec3], kind: SharpResidual) -> f64 {
    let (ni, _, nj, _, e) = normals(h, x);
    match kind {
        SharpResidual::Angle => ni.cross(nj).dot(e).atan2(ni.dot(nj)),
        SharpResidual::Cosine => ni.dot(nj),
    }
}

/// Residual of a hinge (unweighted): `theta - rest` wrapped to (-pi, pi], or `rest - cos`.
pub fn residual(h: &Hinge, x: &[DVec3], kind: SharpResidual) -> f64 {
    let v = value(h, x, kind);
    match kind {
        SharpResidual::Angle => {
            let mut d = v - h.rest;
            if d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            } else if d <= -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            d
        }
        SharpResidual::Cosine => h.rest - v,
    }
}

/// Gradient of the (unweighted) residual with respect to `[a, b, c, d]`.
///
/// Through the unit normals: `d n = (I - n n^T) dN / |N|` with `dN = sum_k e_k x dx_k`
/// (`e_k` the edge opposite corner k), so a term `u . n` has gradient
/// `((I - n n^T) u) x e_k / |N|` at corner k. For the angle, `d theta = cos d(sin) - sin d(cos)`
/// and `(n_i x n_j) . d e` vanishes because `n_i x n_j` is parallel to `e`.
pub fn gradient(h: &Hinge, x: &[DVec3], kind: SharpResidual) -> [DVec3; 4] {
    let (a, b, c, d) = (
        x[h.a as usize],
        x[h.b as usize],
        x[h.c as usize],
        x[h.d as usize],
    );
    let (ni, li, nj, lj, e) = normals(h, x);
    // Sensitivities of the residual to each unit normal.
    let (wi, wj) = match kind {
        SharpResidual::Angle => {
            let (s, co) = (ni.cross(nj).dot(e), ni.dot(nj));
            (co * nj.cross(e) - s * nj, co * e.cross(ni) - s * ni)
        }
        SharpResidual::Cosine => (-nj, -ni),
    };
    let pi = wi - ni * ni.dot(wi);
    let pj = wj - nj * nj.dot(wj);
    let (si, sj) = (
        1.0 / li.max(f64::MIN_POSITIVE),
        1.0 / lj.max(f64::MIN_POSITIVE),
    );
    // Face i = (a, b, c): opposite edges c - b, a - c, b - a.
    // Face j = (b, a, d): opposite edges d - a (at b), b - d (at a), a - b (at d).
    let ga = pi.cross(c - b) * si + pj.cross(b - d) * sj;
    let gb = pi.cross(a - c) * si + pj.cross(d - a) * sj;
    let gc = pi.cross(b - a) * si;
    let gd = pj.cross(a - b) * sj;
    [ga, gb, gc, gd]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<DVec3> {
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.1, 0.0),
            DVec3::new(0.4, 0.9, 0.3),
            DVec3::new(0.5, -0.8, 0.4),
        ]
    }

    #[test]
    fn gradients_match_finite_differences() {
        let h = Hinge {
            a: 0,
            b: 1,
            c: 2,
            d: 3,
            rest: 0.3,
        };
        for kind in [SharpResidual::Angle, SharpResidual::Cosine] {
            let x = quad();
            let g = gradient(&h, &x, kind);
            let eps = 1e-7;
            for (k, v) in [h.a, h.b, h.c, h.d].into_iter().enumerate() {
                for axis in 0..3 {
                    let mut p = x.clone();
                    p[v as usize][axis] += eps;
                    let mut m = x.clone();
                    m[v as usize][axis] -= eps;
                    let fd = (residual(&h, &p, kind) - residual(&h, &m, kind)) / (2.0 * eps);
                    assert!(
                        (fd - g[k][axis]).abs() < 1e-6,
                        "{kind:?} corner {k} axis {axis}: {} vs {fd}",
                        g[k][axis]
                    );
                }
            }
        }
    }

    #[test]
    fn a_cube_edge_is_a_right_angle() {
        let cube = crate::mesh::box_mesh(DVec3::ZERO, DVec3::ONE, 1);
        let topo = Topology::new(&cube);
        let hs = hinges(&cube, &topo, SharpResidual::Angle);
        assert_eq!(hs.len(), topo.num_edges());
        let right = hs
            .iter()
            .filter(|h| (h.rest.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-12)
            .count();
        assert_eq!(right, 12);
        assert!(
            hs.iter()
                .all(|h| residual(h, &cube.positions, SharpResidual::Angle).abs() < 1e-15)
        );
    }
}
