//! Tangential relaxation (paper A.5): improve triangle shapes after a step
//! without changing the shape: free vertices move in their tangent plane,
//! vertices on a feature line slide along it, corners stay.

use crate::mesh::project::TriangleProjector;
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

/// `passes` Jacobi passes of [`relax`], after which the free vertices are put
/// back on the surface they started from. Why: a tangent-plane step leaves a
/// curved surface by about `t^2 kappa / 2` for a move `t`; over several passes
/// and steps that drift showed in the offset distance (fandisk at +2% with
/// three passes: the smooth distance's p95 rose from 1.009 to 1.020 of the
/// target). The surface is the pre-relaxation mesh with Phong tessellation at
/// its free vertices (a private `StartSurface`): the flat triangles alone would
/// trade the drift for their own chordal error (a coarse sphere's radial
/// spread grew to 1.6% of the offset).
pub fn relax_and_project(mesh: &mut TriMesh, topo: &Topology, roles: &[VertexRole], passes: usize) {
    relax_region_and_project(mesh, topo, roles, None, passes);
}

/// [`relax_and_project`] moving only the vertices inside `region` (one flag
/// per vertex; `None`: all); the surface they go back onto is the whole
/// pre-relaxation mesh, curved as for the whole-mesh relaxation.
pub fn relax_region_and_project(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    region: Option<&[bool]>,
    passes: usize,
) {
    if passes == 0 {
        return;
    }
    let surface = StartSurface::new(mesh, topo, roles);
    let inside = |v: usize| region.is_none_or(|r| r.get(v).copied().unwrap_or(false));
    let moving: Vec<VertexRole> = roles
        .iter()
        .enumerate()
        .map(|(v, &r)| if inside(v) { r } else { VertexRole::Fixed })
        .collect();
    for _ in 0..passes {
        relax(mesh, topo, &moving);
    }
    mesh.positions
        .par_iter_mut()
        .enumerate()
        .for_each_init(Vec::new, |stack, (v, p)| {
            if moving.get(v) == Some(&VertexRole::Free)
                && let Some(q) = surface.closest(*p, stack)
            {
                *p = q;
            }
        });
}

/// Phong tessellation's shape factor: 1/2 makes a sphere's edge midpoints
/// exact to second order in the edge's angle (1 overshoots by as much as the
/// flat chord falls short).
const PHONG_SHAPE: f64 = 0.5;

/// A mesh as a smooth surface: its triangles, curved by Phong tessellation
/// (Boubekeur and Alexa 2008) with the vertex normals of free vertices. A
/// corner on a feature line or a corner point keeps its triangle flat, so
/// the surface does not bulge across creases.
struct StartSurface {
    triangles: TriangleProjector,
    /// Per face, its corners and their normals (`None`: a feature corner).
    corners: Vec<[(DVec3, Option<DVec3>); 3]>,
}

impl StartSurface {
    fn new(mesh: &TriMesh, topo: &Topology, roles: &[VertexRole]) -> Self {
        let crosses: Vec<DVec3> = (0..mesh.num_faces()).map(|f| mesh.face_cross(f)).collect();
        let normal = |v: usize| -> Option<DVec3> {
            if roles.get(v) != Some(&VertexRole::Free) {
                return None;
            }
            let n: DVec3 = topo
                .vertex_faces(v)
                .iter()
                .map(|&f| crosses[f as usize])
                .sum();
            n.try_normalize()
        };
        let normals: Vec<Option<DVec3>> = (0..mesh.num_vertices()).map(normal).collect();
        let corners = mesh
            .faces
            .iter()
            .map(|f| f.map(|v| (mesh.positions[v as usize], normals[v as usize])))
            .collect();
        let triangles = TriangleProjector::new(
            mesh.faces
                .iter()
                .map(|f| f.map(|v| mesh.positions[v as usize]))
                .collect(),
        );
        Self { triangles, corners }
    }

    /// The point of the surface over the flat closest point to `p`: each corner
    /// with a normal pulls the flat point onto its tangent plane, weighted by
    /// its barycentric coordinate.
    fn closest(&self, p: DVec3, stack: &mut Vec<u32>) -> Option<DVec3> {
        let (f, q) = self.triangles.closest(p, stack)?;
        let c = &self.corners[f];
        let (a, b, d) = (c[0].0, c[1].0, c[2].0);
        let n = (b - a).cross(d - a);
        let area2 = n.length_squared();
        if area2 <= 0.0 {
            return Some(q);
        }
        let w = [
            (b - q).cross(d - q).dot(n) / area2,
            (d - q).cross(a - q).dot(n) / area2,
            (a - q).cross(b - q).dot(n) / area2,
        ];
        let curved = c
            .iter()
            .zip(w)
            .map(|(&(corner, normal), w)| {
                let on_plane = normal.map_or(q, |n| q - n * (q - corner).dot(n));
                w * (q + PHONG_SHAPE * (on_plane - q))
            })
            .sum();
        Some(curved)
    }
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
    fn relaxed_vertices_are_put_back_on_the_surface_they_left() {
        // A coarse sphere with tangentially jittered vertices, all on the sphere.
        let mut sphere = crate::mesh::icosphere(3, 1.0);
        for (i, p) in sphere.positions.iter_mut().enumerate() {
            let t = (i as f64 * 12.9898).sin() * 0.05;
            *p = (*p + DVec3::new(t, -0.7 * t, 0.3 * t)).normalize();
        }
        let topo = Topology::new(&sphere);
        let roles = vertex_roles(&topo, &vec![false; topo.num_edges()]);
        // Vertices start on the unit sphere; how far off it they end.
        let off_sphere = |m: &TriMesh| -> f64 {
            m.positions
                .iter()
                .map(|p| (p.length() - 1.0).abs())
                .fold(0.0, f64::max)
        };
        let mut plain = sphere.clone();
        for _ in 0..3 {
            relax(&mut plain, &topo, &roles);
        }
        let mut projected = sphere.clone();
        relax_and_project(&mut projected, &topo, &roles, 3);
        // Tangent-plane steps leave the sphere; the projection puts every vertex
        // back on it, up to the tessellation's error.
        let mean_off = |m: &TriMesh| -> f64 {
            let sum: f64 = m.positions.iter().map(|p| (p.length() - 1.0).abs()).sum();
            sum / m.positions.len() as f64
        };
        // Measured: max 9.4e-3 -> 5.9e-3, mean 9.3e-4 -> 7.0e-4 (a flat
        // projection: mean 2.5e-3, worse than none). The remaining error is the
        // area-weighted vertex normals' on this jittered mesh.
        assert!(
            off_sphere(&projected) < 0.7 * off_sphere(&plain),
            "{} vs {}",
            off_sphere(&projected),
            off_sphere(&plain)
        );
        assert!(
            mean_off(&projected) < 0.8 * mean_off(&plain),
            "{} vs {}",
            mean_off(&projected),
            mean_off(&plain)
        );
        // And the relaxation still did its work: the vertices moved.
        let moved = projected
            .positions
            .iter()
            .zip(&sphere.positions)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max);
        assert!(moved > 5e-2, "{moved}");
    }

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
