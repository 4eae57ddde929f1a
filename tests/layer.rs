//! Padding layer (paper VI-D2): hexahedra from a quad box, no inverted corners,
//! one cell per face and sub-step.

mod common;

use glam::DVec3;
use std::collections::HashMap;
use wnoffset::layer::{Cell, build_layer, offset_surfaces};
use wnoffset::mesh::TriMesh;
use wnoffset::offset::OffsetParams;

/// The box `[-h, h]^3` with every side split into `n x n` quads (outward,
/// counter-clockwise), plus its triangulation for the field.
fn quad_box(h: f64, n: u32) -> (TriMesh, Vec<Vec<u32>>) {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut vertex = |l: [u32; 3], positions: &mut Vec<DVec3>| -> u32 {
        *index.entry(l).or_insert_with(|| {
            let c = |k: usize| -h + 2.0 * h * f64::from(l[k]) / f64::from(n);
            positions.push(DVec3::new(c(0), c(1), c(2)));
            (positions.len() - 1) as u32
        })
    };
    let mut quads = Vec::new();
    for d in 0..3 {
        let (u, v) = ((d + 1) % 3, (d + 2) % 3);
        for side in [0, n] {
            for a in 0..n {
                for b in 0..n {
                    let mut q = [[0u32; 3]; 4];
                    for (k, (da, db)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                        q[k][d] = side;
                        q[k][u] = a + da;
                        q[k][v] = b + db;
                    }
                    let mut ids: Vec<u32> = q.iter().map(|l| vertex(*l, &mut positions)).collect();
                    if side == 0 {
                        ids.reverse();
                    }
                    quads.push(ids);
                }
            }
        }
    }
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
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
    let mesh = common::load_unit("gallery/trimesh__groups.obj");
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
