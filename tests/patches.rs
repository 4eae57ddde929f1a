//! Patch segmentation and classification on CAD parts whose B-rep face types
//! are known (from the CAD models' own B-rep data): the fits must name the same kinds.

mod common;

use std::collections::BTreeMap;
use wnoffset::mesh::patches::{DEFAULT_CLASSIFY_TOLERANCE, classify_patches};
use wnoffset::mesh::quadric_fit::SurfaceKind;
use wnoffset::mesh::segment_by_features;
use wnoffset::mesh::{Topology, TriMesh};

fn kinds(mesh: &TriMesh, ids: &[u32]) -> BTreeMap<SurfaceKind, usize> {
    let mut out = BTreeMap::new();
    for p in classify_patches(mesh, ids, DEFAULT_CLASSIFY_TOLERANCE) {
        let fit = p.fit.expect("every B-rep face is large enough to fit");
        assert!(
            p.relative_rms.unwrap() < DEFAULT_CLASSIFY_TOLERANCE,
            "patch {} ({:?}) residual {:?}",
            p.id,
            fit.shape.kind(),
            p.relative_rms
        );
        *out.entry(fit.shape.kind()).or_insert(0) += 1;
    }
    out
}

#[test]
fn brep_faces_are_classified_as_their_manifest_types() {
    use SurfaceKind::*;
    for (file, expect) in [
        (
            "gallery/NH-Rep__00000006.obj",
            vec![(Plane, 8), (Cylinder, 1), (Cone, 6)],
        ),
        (
            "gallery/NH-Rep__00007974_5.obj",
            vec![(Plane, 14), (Cylinder, 10)],
        ),
    ] {
        let Some(mesh) = common::load_unit(file) else {
            continue;
        };
        let ids = mesh.patches.clone().expect("a .faceid sidecar");
        let got = kinds(&mesh, &ids);
        assert_eq!(got, expect.into_iter().collect(), "{file}");
    }
}

#[test]
fn feature_segmentation_recovers_the_nut_faces() {
    // The nut's B-rep faces meet at creases sharper than 30 degrees and are
    // smooth inside, so segmenting by angle must reproduce the .faceid partition.
    let Some(mut mesh) = common::load_unit("gallery/NH-Rep__00000006.obj") else {
        return;
    };
    let truth = mesh.patches.take().expect("a .faceid sidecar");
    let topo = Topology::new(&mesh);
    let ids = segment_by_features(&mesh, &topo, 30.0);
    let mut map = BTreeMap::new();
    for (a, b) in ids.iter().zip(&truth) {
        assert_eq!(
            *map.entry(*a).or_insert(*b),
            *b,
            "segment {a} spans two faces"
        );
    }
    let mut distinct: Vec<u32> = map.values().copied().collect();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(map.len(), 15);
    assert_eq!(distinct.len(), 15, "one segment per B-rep face");
}
