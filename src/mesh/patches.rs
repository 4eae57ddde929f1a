//! Patches: regions of faces that are offered as one analytic surface to the
//! quadric regularizer. They come from the file (groups, colours, `.faceid`),
//! from a per-face id list, or from [`super::segment_by_features`]: regions
//! bounded by feature edges.

use std::collections::BTreeMap;

use glam::DVec3;
use rayon::prelude::*;

use super::TriMesh;
use super::quadric_fit::{Classification, PatchSamples, SurfaceFit, classify};

/// Default RMS residual (fraction of the major axis) below which a patch is
/// taken as exactly its simplest fitted kind.
pub const DEFAULT_CLASSIFY_TOLERANCE: f64 = 1e-4;

/// A patch's faces and vertices.
pub type Members = (Vec<u32>, Vec<u32>);

/// For each patch id, its faces and its vertices (sorted; a vertex on a patch
/// boundary belongs to every patch around it).
pub fn patch_members(mesh: &TriMesh, patches: &[u32]) -> BTreeMap<u32, Members> {
    let mut out: BTreeMap<u32, Members> = BTreeMap::new();
    for (f, (&p, face)) in patches.iter().zip(&mesh.faces).enumerate() {
        let entry = out.entry(p).or_default();
        entry.0.push(f as u32);
        entry.1.extend_from_slice(face);
    }
    for (_, verts) in out.values_mut() {
        verts.sort_unstable();
        verts.dedup();
    }
    out
}

/// One patch's classification.
#[derive(Clone, Debug)]
pub struct PatchInfo {
    /// Patch id.
    pub id: u32,
    /// Number of faces.
    pub faces: usize,
    /// Number of vertices (boundary vertices counted in every patch they touch).
    pub vertices: usize,
    /// Chosen kind and its fit (`None` when the patch is too small to fit).
    pub fit: Option<SurfaceFit>,
    /// `fit.rms` divided by the mesh's bounding-box major axis.
    pub relative_rms: Option<f64>,
    /// Every kind that could be fitted.
    pub all: Option<Classification>,
}

/// The samples of the faces `faces` and vertices `vertices` of `mesh`.
pub fn patch_samples(mesh: &TriMesh, faces: &[u32], vertices: &[u32]) -> PatchSamples {
    PatchSamples {
        points: vertices
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect(),
        normals: faces
            .iter()
            .map(|&f| 0.5 * mesh.face_cross(f as usize))
            .collect::<Vec<DVec3>>(),
        centroids: faces
            .iter()
            .map(|&f| mesh.face_centroid(f as usize))
            .collect(),
    }
}

/// Fits plane, sphere, cylinder, cone and general quadric to every patch of
/// `mesh` (per-face ids `patches`) and picks the simplest kind whose RMS
/// residual is within `tolerance` times the major axis.
pub fn classify_patches(mesh: &TriMesh, patches: &[u32], tolerance: f64) -> Vec<PatchInfo> {
    let major = mesh.major_axis().max(f64::MIN_POSITIVE);
    let members: Vec<(u32, Members)> = patch_members(mesh, patches).into_iter().collect();
    members
        .into_par_iter()
        .map(|(id, (faces, vertices))| {
            let all = classify(&patch_samples(mesh, &faces, &vertices), tolerance * major);
            let fit = all.as_ref().map(|c| c.best);
            PatchInfo {
                id,
                faces: faces.len(),
                vertices: vertices.len(),
                fit,
                relative_rms: fit.map(|f| f.rms / major),
                all,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::quadric_fit::SurfaceKind;
    use crate::mesh::{Topology, box_mesh, icosphere, segment_by_features};

    #[test]
    fn a_box_has_six_plane_patches_and_a_sphere_one() {
        let cube = box_mesh(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0), 3);
        let topo = Topology::new(&cube);
        let ids = segment_by_features(&cube, &topo, 30.0);
        let infos = classify_patches(&cube, &ids, DEFAULT_CLASSIFY_TOLERANCE);
        assert_eq!(infos.len(), 6);
        for p in &infos {
            assert_eq!(p.faces, 18);
            assert_eq!(p.vertices, 16);
            let fit = p.fit.unwrap();
            assert_eq!(fit.shape.kind(), SurfaceKind::Plane);
            assert!(fit.rms < 1e-12);
        }
        // Faces of one side share an id, and only they do.
        for (f, face) in cube.faces.iter().enumerate() {
            let n = cube.face_normal(f);
            for (g, _) in cube.faces.iter().enumerate() {
                let same = cube.face_normal(g).dot(n) > 0.99;
                assert_eq!(ids[f] == ids[g], same, "faces {f} {g} {face:?}");
            }
        }
        let ball = icosphere(3, 2.0);
        let ids = segment_by_features(&ball, &Topology::new(&ball), 30.0);
        let infos = classify_patches(&ball, &ids, DEFAULT_CLASSIFY_TOLERANCE);
        assert_eq!(infos.len(), 1);
        assert_eq!(infos[0].fit.unwrap().shape.kind(), SurfaceKind::Sphere);
    }
}
