//! Padding layer (paper VI-D2): hexahedra from a quad box, no inverted corners,
//! one cell per face and sub-step.

mod common;

use glam::DVec3;
use wnoffset::layer::{Cell, build_layer, offset_surfaces};
use wnoffset::mesh::{TriMesh, box_quads};
use wnoffset::offset::OffsetParams;

/// The box `[-h, h]^3` with every side split into `n x n` quads (outward),
/// plus its triangulation for the field.
fn quad_box(h: f64, n: u32) -> (TriMesh, Vec<Vec<u32>>) {
    let (positions, quads) = box_quads(DVec3::splat(-h), DVec3::splat(h), n);
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    let quads = quads.iter().map(|q| q.to_vec()).collect();
    (TriMesh::new(positions, faces), quads)
}

#[test]
fn a_quad_box_gets_a_valid_hexahedral_layer() {
    let (mesh, quads) = quad_box(0.5, 8);
    let layers = 2;
    let params = OffsetParams {
        sigma: 0.025,
        ..OffsetParams::default()
    };
    for d in [0.04, -0.04] {
        let (surfaces, _) = offset_surfaces(&mesh, d, layers, &params).unwrap();
        assert_eq!(surfaces.len(), layers + 1);
        let layer = build_layer(&surfaces, &quads, d > 0.0).unwrap();
        assert_eq!(layer.cells.len(), quads.len() * layers);
        assert!(layer.cells.iter().all(|c| matches!(c, Cell::Hexahedron(_))));
        let q = layer.quality();
        eprintln!(
            "d {d}: corner scaled Jacobian min {:.4}, mean {:.4}",
            q.min, q.mean
        );
        assert_eq!(q.inverted, 0, "{q:?}");
        assert!(q.min > 0.0 && q.mean > 0.9, "{q:?}");
        // The file says what the layer holds.
        let path = std::env::temp_dir().join(format!("wnoffset-layer-test-{}.vtk", d > 0.0));
        layer.write_vtk(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert!(text.contains(&format!(
            "POINTS {} double",
            mesh.num_vertices() * (layers + 1)
        )));
        assert!(text.contains(&format!(
            "CELLS {} {}",
            layer.cells.len(),
            9 * layer.cells.len()
        )));
        assert_eq!(
            text.lines().filter(|l| *l == "12").count(),
            layer.cells.len()
        );
    }
}

#[test]
#[ignore = "slow: two gallery offsets"]
fn a_triangle_gallery_model_gets_a_valid_prism_layer() {
    let Some(mesh) = common::load_unit("gallery/trimesh__groups.obj") else {
        return;
    };
    let tris: Vec<Vec<u32>> = mesh.faces.iter().map(|f| f.to_vec()).collect();
    let (surfaces, _) = offset_surfaces(&mesh, 0.01, 2, &OffsetParams::default()).unwrap();
    let layer = build_layer(&surfaces, &tris, true).unwrap();
    assert_eq!(layer.cells.len(), 2 * mesh.num_faces());
    let q = layer.quality();
    eprintln!(
        "corner scaled Jacobian min {:.4}, mean {:.4}, inverted {}",
        q.min, q.mean, q.inverted
    );
    assert_eq!(q.inverted, 0, "{q:?}");
}
