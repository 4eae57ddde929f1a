//! Angle-based smoothing of single vertices (ours, after Zhou and Shimada
//! 2000): a free vertex moves within the plane of its faces to where the
//! smallest angle of those faces is largest.
//!
//! Why beside the tangential relaxation: a sliver whose obtuse corner is a
//! fixed corner of the part, with the two free vertices on either side of it
//! (joint at -2%: 6.5, 19.5 and 153.9 degrees), is where the relaxation's
//! pull towards the one-ring centroid keeps the free vertices; it raises the
//! area balance, not the angles.

use super::relax::{VertexRole, project_free_onto};
use crate::mesh::{Topology, TriMesh};
use crate::metrics::triangle_angles;
use glam::DVec3;

/// Pattern-search steps per vertex (the step halves after a miss).
const MAX_TRIES: usize = 40;
/// The first step, as a share of the vertex's mean edge length.
const FIRST_STEP: f64 = 0.25;
/// The search stops once the step is below this share of the mean edge length.
const LAST_STEP: f64 = 1e-3;
/// A move may not turn any face of the vertex by more than this (its normal's
/// cosine with the one before the move stays above it).
const MIN_NORMAL_COSINE: f64 = 0.9;

/// Moves each of `vertices` that is [`VertexRole::Free`] (in order, each
/// seeing the moves before it) within the plane of its faces' mean normal,
/// by a pattern search, to raise the smallest angle of its faces, then puts
/// the moved ones back onto the surface the mesh had before (as the
/// relaxation does); how many moved. `topo` is `mesh`'s topology, `roles`
/// one per vertex. A vertex whose faces are coplanar stays on their plane.
pub fn raise_smallest_angles(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    vertices: &[usize],
) -> usize {
    // The mesh before the first move, copied only when something moves.
    let mut before: Option<TriMesh> = None;
    let mut moved = Vec::new();
    for &v in vertices {
        if roles.get(v) != Some(&VertexRole::Free) || v >= mesh.num_vertices() {
            continue;
        }
        if let Some(p) = best_position(mesh, topo, v) {
            before.get_or_insert_with(|| mesh.clone());
            mesh.positions[v] = p;
            moved.push(v);
        }
    }
    // Back onto the surface they left (as after the relaxation).
    if let Some(before) = &before {
        project_free_onto(before, roles, mesh, &moved);
    }
    moved.len()
}

/// The position the pattern search finds for vertex `v`, when it beats the
/// current one.
fn best_position(mesh: &TriMesh, topo: &Topology, v: usize) -> Option<DVec3> {
    let faces = topo.vertex_faces(v);
    let start = mesh.positions[v];
    let normals: Vec<DVec3> = faces
        .iter()
        .map(|&f| mesh.face_cross(f as usize).normalize_or_zero())
        .collect();
    let normal = normals.iter().sum::<DVec3>().normalize_or_zero();
    let (mut length, mut count) = (0.0, 0usize);
    for &u in topo.vertex_neighbors(v) {
        length += (mesh.positions[u as usize] - start).length();
        count += 1;
    }
    if normal == DVec3::ZERO || count == 0 {
        return None;
    }
    let length = length / count as f64;
    let (t1, t2) = normal.any_orthonormal_pair();
    // The smallest angle of v's faces with v at p; None where a face turns.
    let score = |p: DVec3| -> Option<f64> {
        let mut worst = f64::INFINITY;
        for (&f, &n0) in faces.iter().zip(&normals) {
            let mut t = mesh.triangle(f as usize);
            for (k, &u) in mesh.faces[f as usize].iter().enumerate() {
                if u as usize == v {
                    t[k] = p;
                }
            }
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
            if n.dot(n0) < MIN_NORMAL_COSINE {
                return None;
            }
            let a = triangle_angles(&t)?;
            worst = worst.min(a[0].min(a[1]).min(a[2]));
        }
        Some(worst)
    };
    let mut best = (start, score(start)?);
    let mut step = FIRST_STEP * length;
    let directions = [t1, -t1, t2, -t2, t1 + t2, t1 - t2, -t1 + t2, -t1 - t2];
    for _ in 0..MAX_TRIES {
        if step < LAST_STEP * length {
            break;
        }
        let candidate = directions
            .iter()
            .filter_map(|d| {
                let p = best.0 + *d * step;
                score(p).map(|s| (p, s))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        match candidate {
            Some(c) if c.1 > best.1 => best = c,
            _ => step *= 0.5,
        }
    }
    (best.0 != start).then_some(best.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;

    /// A free vertex pushed almost onto the segment between two neighbours
    /// goes back to where its faces are well shaped, on its face's plane.
    #[test]
    fn a_flattened_vertex_gets_its_angles_back_on_its_plane() {
        let mut mesh = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
        let topo = Topology::new(&mesh);
        let roles = vec![VertexRole::Free; mesh.num_vertices()];
        let v = mesh
            .positions
            .iter()
            .position(|p| (*p - DVec3::new(0.5, 0.5, 1.0)).length() < 1e-9)
            .unwrap();
        let worst = |m: &TriMesh| {
            topo.vertex_faces(v)
                .iter()
                .filter_map(|&f| triangle_angles(&m.triangle(f as usize)))
                .map(|a| a[0].min(a[1]).min(a[2]))
                .fold(f64::INFINITY, f64::min)
        };
        let before = worst(&mesh);
        mesh.positions[v] = DVec3::new(0.7, 0.52, 1.0);
        let pushed = worst(&mesh);
        assert!(pushed < 10.0, "{pushed}");
        assert_eq!(raise_smallest_angles(&mut mesh, &topo, &roles, &[v]), 1);
        let after = worst(&mesh);
        assert!(
            after > 0.9 * before,
            "{after} against {before} before the push"
        );
        assert!((mesh.positions[v].z - 1.0).abs() < 1e-12);
        // A fixed vertex does not move.
        let fixed = vec![VertexRole::Fixed; mesh.num_vertices()];
        mesh.positions[v] = DVec3::new(0.7, 0.52, 1.0);
        assert_eq!(raise_smallest_angles(&mut mesh, &topo, &fixed, &[v]), 0);
    }
}
