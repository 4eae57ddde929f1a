//! Automatic patches: faces connected across smooth edges.

use super::{Topology, TriMesh, dihedral_angle};

/// Patch id of every face: faces sharing an interior edge whose dihedral
/// angle is at most `angle_deg` (see [`dihedral_angle`]) belong to one patch.
/// Boundary and non-manifold edges and edges with a degenerate face separate
/// patches. Existing patch ids of `mesh` are ignored. Patches are numbered
/// from 0 in order of their smallest face index.
pub fn segment_by_features(mesh: &TriMesh, topo: &Topology, angle_deg: f64) -> Vec<u32> {
    let n = mesh.num_faces();
    let crossable: Vec<bool> = (0..topo.num_edges())
        .map(|e| dihedral_angle(mesh, topo, e).is_some_and(|a| a <= angle_deg))
        .collect();
    let mut ids = vec![u32::MAX; n];
    let mut next = 0u32;
    let mut stack = Vec::new();
    for seed in 0..n {
        if ids[seed] != u32::MAX {
            continue;
        }
        ids[seed] = next;
        stack.push(seed as u32);
        while let Some(f) = stack.pop() {
            for e in topo.face_edges(f as usize) {
                if !crossable[e as usize] {
                    continue;
                }
                if let Some(g) = topo.opposite_face(e as usize, f)
                    && ids[g as usize] == u32::MAX
                {
                    ids[g as usize] = next;
                    stack.push(g);
                }
            }
        }
        next += 1;
    }
    ids
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{box_mesh, icosphere};
    use glam::DVec3;

    fn count(ids: &[u32]) -> usize {
        ids.iter().copied().max().map_or(0, |m| m as usize + 1)
    }

    #[test]
    fn box_sides_and_smooth_sphere() {
        let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 3);
        let topo = Topology::new(&cube);
        let ids = segment_by_features(&cube, &topo, 30.0);
        assert_eq!(count(&ids), 6);
        // Each side is one patch: every face of a patch shares its normal.
        for p in 0..6 {
            let faces: Vec<usize> = (0..ids.len()).filter(|&f| ids[f] == p).collect();
            assert_eq!(faces.len(), cube.num_faces() / 6);
            let n = cube.face_normal(faces[0]);
            assert!(faces.iter().all(|&f| cube.face_normal(f).dot(n) > 0.999));
        }
        // Numbered by first face.
        assert_eq!(ids[0], 0);
        // Above 90 degrees the box is a single patch.
        assert_eq!(count(&segment_by_features(&cube, &topo, 91.0)), 1);

        let sphere = icosphere(3, 1.0);
        let st = Topology::new(&sphere);
        assert_eq!(count(&segment_by_features(&sphere, &st, 30.0)), 1);
        // A threshold below every dihedral angle leaves every face alone.
        let single = segment_by_features(&sphere, &st, 0.0);
        assert_eq!(count(&single), sphere.num_faces());
    }

    #[test]
    fn ignores_existing_patches_and_splits_components() {
        let mut two = icosphere(1, 1.0);
        let other = icosphere(1, 1.0);
        let base = two.positions.len() as u32;
        two.positions.extend(
            other
                .positions
                .iter()
                .map(|p| *p + DVec3::new(3.0, 0.0, 0.0)),
        );
        two.faces
            .extend(other.faces.iter().map(|f| f.map(|i| i + base)));
        // Patch ids that disagree with the geometry are not used.
        two.patches = Some((0..two.faces.len() as u32).map(|f| f % 3).collect());
        let topo = Topology::new(&two);
        let ids = segment_by_features(&two, &topo, 60.0);
        assert_eq!(count(&ids), 2);
        let half = other.faces.len();
        assert!(ids[..half].iter().all(|&i| i == 0));
        assert!(ids[half..].iter().all(|&i| i == 1));
        assert!(
            segment_by_features(
                &TriMesh::default(),
                &Topology::new(&TriMesh::default()),
                30.0
            )
            .is_empty()
        );
    }
}
