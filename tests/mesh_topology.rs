//! Topology, features, normalization and procedural shapes on real and
//! synthetic meshes.

mod common;

use glam::DVec3;
use wnoffset::mesh::{
    EdgeKind, LoadOptions, Normalization, Topology, TriMesh, box_mesh, classify_edges,
    dihedral_angle, feature_edges, icosphere, load_mesh, sharp_edges,
};

/// A test mesh ([`common::data_file`]), or `None` with a skip message.
fn load(rel: &str) -> Option<TriMesh> {
    let Some(path) = common::data_file(rel) else {
        common::skip(rel);
        return None;
    };
    let loaded = load_mesh(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{rel}: {e}"));
    Some(loaded.mesh)
}

#[test]
fn fandisk_is_one_closed_genus_0_part_with_710_sharp_edges() {
    let Some(m) = load("gallery/libigl-tutorial-data__fandisk.off") else {
        return;
    };
    let t = Topology::new(&m);
    assert!(t.is_closed() && t.is_manifold() && t.is_consistently_oriented());
    assert_eq!(t.num_components(), 1);
    assert_eq!(t.genus(), Some(0));
    assert_eq!(t.num_edges(), 3 * m.num_faces() / 2);
    assert_eq!(sharp_edges(&m, &t, 30.0).len(), 710);
    // Without patches, feature edges are the sharp ones.
    assert_eq!(feature_edges(&m, &t, 30.0).len(), 710);
    assert!(m.signed_volume() > 0.0);
}

#[test]
fn genus_from_euler_characteristic() {
    for (file, genus) in [
        ("gallery/avaxman-DirectionalFields-school__joint.off", 2),
        ("gallery/NH-Rep__00000006.obj", 1),
        ("gallery/NH-Rep__00007974_5.obj", 4),
        ("gallery/trimesh__groups.obj", 0),
        ("gallery/OCCT__sh2.stl", 0),
    ] {
        let Some(m) = load(file) else {
            continue;
        };
        let t = Topology::new(&m);
        assert_eq!(t.num_components(), 1, "{file}");
        assert_eq!(t.genus(), Some(genus), "{file}");
        assert_eq!(t.euler_characteristic(), 2 - 2 * genus, "{file}");
    }
}

#[test]
fn open_models_have_their_boundary_loops() {
    for (file, loops) in [
        ("open/OCCT__shell1.brep__gmsh.obj", 1),
        ("open/OCCT__wing.brep__gmsh-sewn.obj", 2),
        ("open/NH-Rep__00000006__open-minus-patch7.obj", 2),
    ] {
        let Some(m) = load(file) else {
            continue;
        };
        let t = Topology::new(&m);
        assert!(!t.is_closed(), "{file}");
        assert_eq!(t.genus(), None, "{file}");
        assert_eq!(t.boundary_loops().len(), loops, "{file}");
        // Loops cover every boundary edge exactly once, as closed cycles.
        let total: usize = t.boundary_loops().iter().map(Vec::len).sum();
        assert_eq!(total, t.boundary_edges().len(), "{file}");
        for lp in t.boundary_loops() {
            for k in 0..lp.len() {
                let e = t
                    .find_edge(lp[k], lp[(k + 1) % lp.len()])
                    .expect("loop edge exists");
                assert!(t.is_boundary_edge(e), "{file}");
            }
        }
    }
}

#[test]
fn assemblies_split_into_their_parts() {
    let Some(v8) = load("assembly/geogram.data__v8_engine.obj") else {
        return;
    };
    let t = Topology::new(&v8);
    assert_eq!(t.num_components(), 13);
    assert!(t.is_closed());
    let Some(as1) = load("assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj") else {
        return;
    };
    let t = Topology::new(&as1);
    assert_eq!(t.num_components(), 18);
}

#[test]
fn incidences_are_consistent_on_a_real_mesh() {
    let Some(m) = load("gallery/NH-Rep__00000006.obj") else {
        return;
    };
    let t = Topology::new(&m);
    for f in 0..m.num_faces() {
        let tri = m.faces[f];
        for (i, e) in t.face_edges(f).into_iter().enumerate() {
            let [a, b] = t.edge(e as usize);
            let (p, q) = (tri[i], tri[(i + 1) % 3]);
            assert_eq!([a, b], [p.min(q), p.max(q)]);
            assert!(t.edge_faces(e as usize).contains(&(f as u32)));
        }
        for v in tri {
            assert!(t.vertex_faces(v as usize).contains(&(f as u32)));
        }
    }
    for v in 0..m.num_vertices() {
        // On a closed manifold, one-ring size = number of incident faces.
        assert_eq!(t.vertex_neighbors(v).len(), t.vertex_faces(v).len());
        for &w in t.vertex_neighbors(v) {
            assert!(t.find_edge(v as u32, w).is_some());
        }
    }
    for e in 0..t.num_edges() {
        let [f, g] = t.edge_faces(e) else {
            panic!("closed manifold edge with != 2 faces")
        };
        assert_eq!(t.opposite_face(e, *f), Some(*g));
    }
}

#[test]
fn patch_features_are_patch_boundaries() {
    let Some(m) = load("gallery/NH-Rep__00000006.obj") else {
        return;
    };
    let t = Topology::new(&m);
    let patches = m.patches.as_deref().expect("faceid patches");
    let features = feature_edges(&m, &t, 30.0);
    assert!(!features.is_empty());
    for &e in &features {
        let [f, g] = t.edge_faces(e as usize) else {
            panic!("feature edge must be interior")
        };
        assert_ne!(patches[*f as usize], patches[*g as usize]);
    }
    let kinds = classify_edges(&m, &t, 30.0);
    assert_eq!(
        kinds.iter().filter(|k| **k == EdgeKind::Feature).count(),
        features.len()
    );
    // An open model flags its boundary separately.
    let Some(m) = load("open/OCCT__shell1.brep__gmsh.obj") else {
        return;
    };
    let t = Topology::new(&m);
    let kinds = classify_edges(&m, &t, 30.0);
    let boundary = kinds.iter().filter(|k| **k == EdgeKind::Boundary).count();
    assert_eq!(boundary, t.boundary_edges().len());
    assert!(
        !feature_edges(&m, &t, 30.0)
            .iter()
            .any(|&e| t.is_boundary_edge(e as usize))
    );
}

#[test]
fn box_mesh_is_closed_outward_with_exact_volume_and_crease_features() {
    let (lo, hi) = (DVec3::new(-1.0, 0.5, 2.0), DVec3::new(2.0, 1.5, 4.5));
    for n in [1u32, 3, 6] {
        let m = box_mesh(lo, hi, n);
        let t = Topology::new(&m);
        let nn = (n * n) as usize;
        assert_eq!(m.num_vertices(), 6 * nn + 2);
        assert_eq!(m.num_faces(), 12 * nn);
        assert!(t.is_closed() && t.is_manifold() && t.is_consistently_oriented());
        assert_eq!(t.genus(), Some(0));
        let vol = (hi - lo).x * (hi - lo).y * (hi - lo).z;
        assert!((m.signed_volume() - vol).abs() < 1e-12 * vol, "n={n}");
        assert_eq!(m.bounding_box(), Some((lo, hi)));
        let sharp = feature_edges(&m, &t, 30.0);
        assert_eq!(sharp.len(), 12 * n as usize);
        for e in sharp {
            let a = dihedral_angle(&m, &t, e as usize).expect("interior");
            assert!((a - 90.0).abs() < 1e-9);
        }
        for f in 0..m.num_faces() {
            // Outward: each normal points away from the centre.
            let c = 0.5 * (lo + hi);
            assert!(m.face_normal(f).dot(m.face_centroid(f) - c) > 0.0);
        }
    }
}

#[test]
fn icosphere_is_closed_outward_and_close_to_the_ball() {
    let r = 2.5;
    for s in 0..5u32 {
        let m = icosphere(s, r);
        let t = Topology::new(&m);
        assert_eq!(m.num_faces(), 20 * 4usize.pow(s));
        assert_eq!(m.num_vertices(), 10 * 4usize.pow(s) + 2);
        assert!(t.is_closed() && t.is_manifold() && t.is_consistently_oriented());
        assert_eq!(t.genus(), Some(0));
        for p in &m.positions {
            assert!((p.length() - r).abs() < 1e-12 * r);
        }
        let ball = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let v = m.signed_volume();
        assert!(v > 0.0 && v < ball);
        // Inscribed polyhedron: the volume deficit shrinks ~4x per level.
        let tol = [0.4, 0.15, 0.04, 0.01, 0.003][s as usize];
        assert!((ball - v) / ball < tol, "s={s}: {}", (ball - v) / ball);
    }
    let t = Topology::new(&icosphere(0, 1.0));
    assert!((0..12).all(|v| t.vertex_neighbors(v).len() == 5));
}

#[test]
fn boundary_loop_follows_face_orientation() {
    // A 2x2 grid of quads (8 triangles), counter-clockwise seen from +z.
    let mut positions = Vec::new();
    for j in 0..3 {
        for i in 0..3 {
            positions.push(DVec3::new(i as f64, j as f64, 0.0));
        }
    }
    let mut faces = Vec::new();
    for j in 0..2u32 {
        for i in 0..2u32 {
            let v = j * 3 + i;
            faces.push([v, v + 1, v + 4]);
            faces.push([v, v + 4, v + 3]);
        }
    }
    let m = TriMesh::new(positions, faces);
    let t = Topology::new(&m);
    assert_eq!(t.boundary_edges().len(), 8);
    let loops = t.boundary_loops();
    assert_eq!(loops.len(), 1);
    let lp = &loops[0];
    assert_eq!(lp.len(), 8);
    // Counter-clockwise: positive signed area of the loop polygon.
    let area: f64 = (0..lp.len())
        .map(|k| {
            let (p, q) = (
                m.positions[lp[k] as usize],
                m.positions[lp[(k + 1) % lp.len()] as usize],
            );
            p.x * q.y - q.x * p.y
        })
        .sum();
    assert!((area - 8.0).abs() < 1e-12, "{area}");
    assert_eq!(t.num_components(), 1);
    assert_eq!(t.euler_characteristic(), 1);
    assert!(t.vertex_neighbors(4).len() == 6);
}

#[test]
fn topology_never_panics_on_unvalidated_faces() {
    let m = TriMesh::new(vec![DVec3::ZERO; 2], vec![[0, 0, 1], [0, 1, 7]]);
    let t = Topology::new(&m);
    assert_eq!(t.num_vertices(), 8);
    assert_eq!(t.num_components(), 1);
    let empty = Topology::new(&TriMesh::default());
    assert_eq!((empty.num_edges(), empty.num_components()), (0, 0));
    assert!(empty.boundary_loops().is_empty());
}

#[test]
fn normalization_maps_major_axis_to_one_and_inverts_exactly() {
    let Some(mut m) = load("gallery/NH-Rep__00000006.obj") else {
        return;
    };
    let original = m.clone();
    let n = Normalization::from_mesh(&m);
    n.apply(&mut m);
    let (lo, hi) = m.bounding_box().expect("non-empty");
    assert!((m.major_axis() - 1.0).abs() < 1e-12);
    assert!((0.5 * (lo + hi)).length() < 1e-12);
    let scale = original.major_axis();
    for (p, q) in m.positions.iter().zip(&original.positions) {
        assert!((n.to_model(*p) - *q).length() <= 1e-12 * scale);
        assert!((n.to_unit(*q) - *p).length() <= 1e-15);
    }
    assert!((n.to_model_length(0.2) - 0.2 * scale).abs() <= 1e-12 * scale);
    assert!((n.to_unit_length(n.to_model_length(0.2)) - 0.2).abs() < 1e-15);
    n.undo(&mut m);
    for (p, q) in m.positions.iter().zip(&original.positions) {
        assert!((*p - *q).length() <= 1e-12 * scale);
    }
    // Degenerate boxes do not divide by zero.
    let point = TriMesh::new(vec![DVec3::ONE; 3], vec![[0, 1, 2]]);
    assert_eq!(Normalization::from_mesh(&point).scale, 1.0);
    assert_eq!(
        Normalization::from_mesh(&TriMesh::default()),
        Normalization::IDENTITY
    );
}

#[test]
fn topology_is_fast_on_50k_faces() {
    let Some(m) = load("gallery/avaxman-DirectionalFields-school__joint.off") else {
        return;
    };
    let start = std::time::Instant::now();
    let t = Topology::new(&m);
    let elapsed = start.elapsed();
    assert_eq!(t.num_faces(), 41808);
    // Generous bound (shared CI machines); typical is a few milliseconds.
    assert!(elapsed.as_secs_f64() < 0.5, "{elapsed:?}");
}

#[test]
fn grow_rings_marks_the_vertices_within_that_many_edges() {
    // Against edge distances from a corner of a subdivided box, found the
    // slow way (every edge relaxed until nothing changes).
    let mesh = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
    let topo = Topology::new(&mesh);
    let corner = (0..mesh.positions.len())
        .find(|&v| mesh.positions[v] == DVec3::ZERO)
        .unwrap();
    let reference = |rings: usize| -> Vec<bool> {
        let mut dist = vec![usize::MAX; mesh.positions.len()];
        dist[corner] = 0;
        loop {
            let mut changed = false;
            for &[a, b] in topo.edges() {
                let (a, b) = (a as usize, b as usize);
                for (x, y) in [(a, b), (b, a)] {
                    if dist[x] != usize::MAX && dist[x] + 1 < dist[y] {
                        dist[y] = dist[x] + 1;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        dist.iter().map(|&d| d <= rings).collect()
    };
    for rings in [0, 1, 2, 5, 100] {
        let mut marked = vec![false; mesh.positions.len()];
        marked[corner] = true;
        topo.grow_rings(&mut marked, rings);
        assert_eq!(marked, reference(rings), "{rings} rings");
    }
    let mut all = vec![false; mesh.positions.len()];
    all[corner] = true;
    topo.grow_rings(&mut all, 100);
    assert!(all.iter().all(|&m| m), "a closed box is connected");
    assert_eq!(
        reference(1).iter().filter(|&&m| m).count(),
        1 + topo.vertex_neighbors(corner).len()
    );
}
