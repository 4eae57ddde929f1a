//! Tangential relaxation (paper A.5): improve triangle shapes after a step
//! without changing the shape: free vertices move in their tangent plane,
//! vertices on a feature line slide along it, corners stay.

use crate::mesh::{Topology, TriMesh};
use glam::DVec3;
use rayon::prelude::*;

/// How a vertex may move during relaxation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexRole {
    /// No feature edge: tangential smoothing.
    Free,
    /// Exactly two feature edges, to these neighbours: slide along the line.
    Line(u32, u32),
    /// One or more than two feature edges (a corner or a line end): fixed.
    Fixed,
}

/// Roles of all vertices from the feature edges (`is_feature[e]`; boundary edges
/// should be marked too so open boundaries keep their shape).
pub fn vertex_roles(topo: &Topology, is_feature: &[bool]) -> Vec<VertexRole> {
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); topo.num_vertices()];
    for (e, &f) in is_feature.iter().enumerate() {
        if f {
            let [a, b] = topo.edge(e);
            incident[a as usize].push(b);
            incident[b as usize].push(a);
        }
    }
    incident
        .into_iter()
        .map(|n| match n.as_slice() {
            [] => VertexRole::Free,
            [p, q] => VertexRole::Line(*p, *q),
            _ => VertexRole::Fixed,
        })
        .collect()
}

/// One Jacobi pass of tangential relaxation of `mesh` in place.
pub fn relax(mesh: &mut TriMesh, topo: &Topology, roles: &[VertexRole]) {
    let x = &mesh.positions;
    let faces = &mesh.faces;
    let area_centroid: Vec<(f64, DVec3, DVec3)> = faces
        .iter()
        .map(|f| {
            let (a, b, c) = (x[f[0] as usize], x[f[1] as usize], x[f[2] as usize]);
            let n = (b - a).cross(c - a);
            (0.5 * n.length(), (a + b + c) / 3.0, n)
        })
        .collect();
    let new: Vec<DVec3> = (0..x.len())
        .into_par_iter()
        .map(|v| {
            let p = x[v];
            match roles.get(v).copied().unwrap_or(VertexRole::Fixed) {
                VertexRole::Fixed => p,
                VertexRole::Line(a, b) => {
                    let (pa, pb) = (x[a as usize], x[b as usize]);
                    let (la, lb) = ((pa - p).length(), (pb - p).length());
                    if la + lb <= 0.0 {
                        return p;
                    }
                    let target = (la * 0.5 * (p + pa) + lb * 0.5 * (p + pb)) / (la + lb);
                    let dir = (pb - pa).normalize_or_zero();
                    p + dir * (target - p).dot(dir)
                }
                VertexRole::Free => {
                    let mut area = 0.0;
                    let mut sum = DVec3::ZERO;
                    let mut normal = DVec3::ZERO;
                    for &f in topo.vertex_faces(v) {
                        let (a, c, n) = area_centroid[f as usize];
                        area += a;
                        sum += a * c;
                        normal += n;
                    }
                    let n = normal.normalize_or_zero();
                    if area <= 0.0 || n == DVec3::ZERO {
                        return p;
                    }
                    let target = sum / area;
                    target - n * (target - p).dot(n)
                }
            }
        })
        .collect();
    mesh.positions = new;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;

    #[test]
    fn relaxing_a_cube_keeps_it_a_cube() {
        let mut cube = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
        // Jitter interior face vertices tangentially.
        for p in cube.positions.iter_mut() {
            let on_edge = [p.x, p.y, p.z]
                .iter()
                .filter(|c| **c == 0.0 || **c == 1.0)
                .count()
                >= 2;
            if !on_edge {
                for k in 0..3 {
                    if p[k] != 0.0 && p[k] != 1.0 {
                        p[k] += 0.03 * ((p.x * 17.0 + p.y * 31.0 + p.z * 7.0).sin());
                    }
                }
            }
        }
        let topo = Topology::new(&cube);
        let feat: Vec<bool> = (0..topo.num_edges())
            .map(|e| crate::mesh::dihedral_angle(&cube, &topo, e).is_some_and(|a| a > 30.0))
            .collect();
        let roles = vertex_roles(&topo, &feat);
        assert_eq!(roles.iter().filter(|r| **r == VertexRole::Fixed).count(), 8);
        let before = cube.clone();
        for _ in 0..5 {
            relax(&mut cube, &topo, &roles);
        }
        // Every vertex stays on its face planes; corners do not move.
        for (p, q) in cube.positions.iter().zip(&before.positions) {
            for k in 0..3 {
                if q[k] == 0.0 || q[k] == 1.0 {
                    assert!((p[k] - q[k]).abs() < 1e-12);
                }
            }
        }
    }
}
