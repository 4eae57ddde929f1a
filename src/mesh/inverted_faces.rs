//! Faces of a remeshed surface that face the wrong way (ours): a check of a
//! preparation against the surface it was made from.

use super::TriMesh;
use crate::spatial::SurfaceLocator;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Indices of the faces of `mesh` whose normal points against the normal of
/// `reference` at the point of `reference` nearest to their centroid (a
/// negative dot product). `mesh` is a remeshing of `reference`, in the same
/// units. When both carry patch ids, the nearest point is sought on the
/// reference's faces of the face's own patch: a patch remeshed onto its
/// exact cylinder lies off the input's chords, and near a thin wall or a
/// narrow groove the nearest input face can be the one across. Degenerate
/// faces count as not inverted.
///
/// Why: a remesher's moves are checked against the faces they change, and a
/// face folded over by a snap onto a curve can still have good angles; the
/// field then sees a surface turned inside out there.
pub fn inverted_faces(reference: &TriMesh, mesh: &TriMesh) -> Vec<u32> {
    let ids = |m: &TriMesh| m.patches.clone().filter(|p| p.len() == m.num_faces());
    let locators: BTreeMap<u32, (TriMesh, SurfaceLocator)> = match (ids(reference), ids(mesh)) {
        (Some(r), Some(_)) => {
            let mut by_patch: BTreeMap<u32, Vec<[u32; 3]>> = BTreeMap::new();
            for (f, &p) in reference.faces.iter().zip(&r) {
                by_patch.entry(p).or_default().push(*f);
            }
            by_patch
                .into_iter()
                .map(|(p, faces)| {
                    // Only the patch's own vertices: a part per patch must not
                    // copy the whole mesh (the wing has hundreds of patches).
                    let mut local: BTreeMap<u32, u32> = BTreeMap::new();
                    let mut positions = Vec::new();
                    let faces = faces
                        .iter()
                        .map(|f| {
                            f.map(|v| {
                                *local.entry(v).or_insert_with(|| {
                                    positions.push(reference.positions[v as usize]);
                                    positions.len() as u32 - 1
                                })
                            })
                        })
                        .collect();
                    let part = TriMesh {
                        positions,
                        faces,
                        patches: None,
                    };
                    let locator = SurfaceLocator::new(&part);
                    (p, (part, locator))
                })
                .collect()
        }
        _ => BTreeMap::from([(
            u32::MAX,
            (reference.clone(), SurfaceLocator::new(reference)),
        )]),
    };
    let patch_of = ids(mesh);
    (0..mesh.num_faces())
        .into_par_iter()
        .filter(|&f| {
            let key = patch_of.as_ref().map_or(u32::MAX, |p| p[f]);
            let Some((part, locator)) = locators.get(&key).or_else(|| locators.get(&u32::MAX))
            else {
                return false;
            };
            let n = mesh.face_normal(f);
            locator
                .closest(mesh.face_centroid(f))
                .is_some_and(|c| part.face_normal(c.face).dot(n) < 0.0)
        })
        .map(|f| f as u32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;
    use glam::DVec3;

    #[test]
    fn a_reversed_face_of_a_box_is_found_and_only_it() {
        let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 3);
        assert!(inverted_faces(&cube, &cube).is_empty());
        let mut folded = cube.clone();
        folded.faces[7].swap(0, 1);
        assert_eq!(inverted_faces(&cube, &folded), vec![7]);
    }
}
