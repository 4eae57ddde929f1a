//! Mesh IO and validation: every test data file, round trips, and the
//! typed errors for bad input (built in code in a temporary folder).

mod common;

use std::path::{Path, PathBuf};

use glam::DVec3;
use wnoffset::mesh::io::{PlyEncoding, read_mesh, temp_path, write_ply};
use wnoffset::mesh::validation::find_cracks;
use wnoffset::mesh::{
    LoadOptions, MeshError, Topology, TriMesh, ValidateOptions, Warning, box_mesh, icosphere,
    load_mesh, read_partid, save_mesh,
};

/// A fresh empty folder for one test's files, removed when the test ends
/// (also when it fails), so test runs do not pile up folders in the temp dir.
struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn temp_dir(test: &str) -> TempDir {
    let dir = std::env::temp_dir().join(format!("wnoffset-mesh-io-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    TempDir(dir)
}

fn write(dir: &Path, name: &str, content: impl AsRef<[u8]>) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, content).expect("write test file");
    p
}

fn load(path: &Path) -> Result<wnoffset::mesh::LoadedMesh, MeshError> {
    load_mesh(path, &LoadOptions::default())
}

fn load_with(
    path: &Path,
    validate: ValidateOptions,
) -> Result<wnoffset::mesh::LoadedMesh, MeshError> {
    load_mesh(
        path,
        &LoadOptions {
            validate,
            ..Default::default()
        },
    )
}

fn distinct(ids: &[u32]) -> usize {
    let mut v = ids.to_vec();
    v.sort_unstable();
    v.dedup();
    v.len()
}

/// Unit cube as OBJ text (8 vertices, 12 outward triangles), faces given by
/// `faces` lines appended after the vertices.
const CUBE_V: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n";
const CUBE_F: [&str; 12] = [
    "f 1 4 3", "f 1 3 2", "f 5 6 7", "f 5 7 8", "f 1 2 6", "f 1 6 5", "f 2 3 7", "f 2 7 6",
    "f 3 4 8", "f 3 8 7", "f 4 1 5", "f 4 5 8",
];

fn cube_obj(faces: &[&str]) -> String {
    let mut s = CUBE_V.to_string();
    for f in faces {
        s.push_str(f);
        s.push('\n');
    }
    s
}

#[test]
fn every_good_data_file_loads_with_manifest_counts() {
    // (file, V, F, distinct patch ids)
    let cases: [(&str, usize, usize, Option<usize>); 14] = [
        (
            "gallery/libigl-tutorial-data__fandisk.off",
            7229,
            14454,
            None,
        ),
        (
            "gallery/avaxman-DirectionalFields-school__joint.off",
            20902,
            41808,
            None,
        ),
        ("gallery/NH-Rep__00000006.obj", 16332, 32664, Some(15)),
        ("gallery/NH-Rep__00007974_5.obj", 7845, 15702, Some(24)),
        ("gallery/trimesh__groups.obj", 1156, 2308, Some(14)),
        ("gallery/OCCT__sh2.stl", 3600, 7196, None),
        ("open/OCCT__shell1.brep__gmsh.obj", 1236, 2353, Some(99)),
        ("open/OCCT__wing.brep__gmsh-sewn.obj", 10798, 21525, Some(4)),
        (
            "open/NH-Rep__00000006__open-minus-patch7.obj",
            13368,
            26425,
            Some(14),
        ),
        (
            "assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj",
            21516,
            43048,
            None,
        ),
        ("assembly/geogram.data__v8_engine.obj", 22011, 44366, None),
        ("raw/flange_occ_raw.obj", 1134, 2292, Some(12)),
        ("raw/hinge_block_occ_raw.obj", 16, 28, Some(10)),
        ("raw/stepped_shaft_occ_raw.obj", 473, 942, Some(8)),
    ];
    for (file, v, f, patches) in cases {
        let Some(path) = common::data_file(file) else {
            common::skip(file);
            continue;
        };
        let loaded = load(&path).unwrap_or_else(|e| panic!("{file} failed to load: {e}"));
        let m = &loaded.mesh;
        assert_eq!((m.num_vertices(), m.num_faces()), (v, f), "{file}");
        if let Some(p) = patches {
            let ids = m
                .patches
                .as_deref()
                .unwrap_or_else(|| panic!("{file}: no patches"));
            assert_eq!(distinct(ids), p, "{file} patch count");
        }
        assert_eq!(loaded.source, path);
        assert_eq!(loaded.source_faces.len(), f);
        // Nothing was repaired in these files.
        assert!(
            loaded
                .warnings
                .iter()
                .all(|w| matches!(w, Warning::PatchesFromSidecar { .. })),
            "{file}: unexpected warnings {:?}",
            loaded.warnings
        );
    }
}

#[test]
fn assembly_partid_sidecar_gives_18_parts() {
    let path = require_data!("assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj");
    let loaded = load(&path).expect("as1 loads");
    let parts = loaded.parts.expect("partid sidecar read");
    assert_eq!(parts.len(), loaded.mesh.num_faces());
    assert_eq!(distinct(&parts), 18);
    let direct = read_partid(&path.with_extension("partid")).expect("partid reads");
    assert_eq!(direct, parts);
    assert!(loaded.mesh.patches.is_some());
}

#[test]
fn groups_obj_keeps_vertices_shared_between_groups() {
    let m = load(&require_data!("gallery/trimesh__groups.obj"))
        .expect("loads")
        .mesh;
    let topo = Topology::new(&m);
    // Shared vertices at group borders: the mesh is one closed piece.
    assert!(topo.is_closed());
    assert_eq!(topo.num_components(), 1);
}

#[test]
fn dirty_motor_is_non_manifold_by_default() {
    let path = require_data!("dirty/OCCT__motor.stl");
    match load(&path) {
        // 166 in the raw file; 144 remain once duplicate faces are dropped.
        Err(MeshError::NonManifoldEdges { count, first, .. }) => {
            assert!((140..=170).contains(&count), "count {count}");
            assert_eq!(first.len(), 10);
        }
        other => panic!("expected NonManifoldEdges, got {other:?}"),
    }
    let (raw, _) = read_mesh(&path, &LoadOptions::default()).expect("raw read");
    assert_eq!((raw.num_vertices(), raw.num_faces()), (6635, 13506));
    let raw_topo = Topology::new(&raw);
    assert_eq!(raw_topo.non_manifold_edges().len(), 166);
    assert_eq!(raw_topo.boundary_edges().len(), 14);
    // Usable when the caller accepts non-manifold edges and cracks.
    let loaded = load_with(
        &path,
        ValidateOptions {
            allow_non_manifold: true,
            allow_cracks: true,
            ..Default::default()
        },
    )
    .expect("lenient load");
    let w = &loaded.warnings;
    assert!(
        w.iter()
            .any(|w| matches!(w, Warning::DegenerateFacesDropped { .. }))
    );
    assert!(
        w.iter()
            .any(|w| matches!(w, Warning::DuplicateFacesDropped { .. }))
    );
    assert!(
        w.iter()
            .any(|w| matches!(w, Warning::NonManifoldEdgesKept { .. }))
    );
}

#[test]
fn dirty_featuretype_has_cracks_then_welds_closed() {
    let path = require_data!("dirty/trimesh__featuretype.STL");
    let eps = match load(&path) {
        Err(MeshError::Cracks {
            count,
            suggested_eps,
            tolerance,
            ..
        }) => {
            assert_eq!(count, 576);
            assert!(
                suggested_eps > 0.0 && suggested_eps <= tolerance,
                "{suggested_eps}"
            );
            suggested_eps
        }
        other => panic!("expected Cracks, got {other:?}"),
    };
    let loaded = load_with(
        &path,
        ValidateOptions {
            weld: Some(eps),
            ..Default::default()
        },
    )
    .expect("welded load");
    let topo = Topology::new(&loaded.mesh);
    assert!(topo.is_closed() && topo.is_manifold() && topo.is_consistently_oriented());
    assert_eq!(loaded.mesh.num_faces(), 3476);
    assert_eq!(loaded.mesh.num_vertices(), 2010 - 288);
    assert!(loaded.mesh.signed_volume() > 0.0);
}

#[test]
fn dirty_video_part_reports_orientation_and_keeps_t_junction_boundary() {
    let path = require_data!("dirty/OCCT__video_part.stl");
    match load(&path) {
        Err(MeshError::InconsistentOrientation { count, .. }) => assert!(count > 100, "{count}"),
        other => panic!("expected InconsistentOrientation, got {other:?}"),
    }
    // Welding cannot close T-junctions: still inconsistent.
    let welded = load_with(
        &path,
        ValidateOptions {
            weld: Some(1e-3),
            ..Default::default()
        },
    );
    assert!(matches!(
        welded,
        Err(MeshError::InconsistentOrientation { .. })
    ));
    let fixed = load_with(
        &path,
        ValidateOptions {
            fix_orientation: true,
            ..Default::default()
        },
    )
    .expect("re-oriented load");
    let topo = Topology::new(&fixed.mesh);
    assert!(topo.is_consistently_oriented());
    assert_eq!(topo.boundary_edges().len(), 244);
    assert!(
        fixed
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::FacesReoriented { flipped } if *flipped > 0))
    );
}

#[test]
fn dirty_cycloidal_ply_is_non_manifold_with_colour_patches() {
    let path = require_data!("dirty/trimesh__cycloidal.ply");
    match load(&path) {
        Err(MeshError::NonManifoldEdges { count, .. }) => assert_eq!(count, 242),
        other => panic!("expected NonManifoldEdges, got {other:?}"),
    }
    let loaded = load_with(
        &path,
        ValidateOptions {
            allow_non_manifold: true,
            ..Default::default()
        },
    )
    .expect("lenient load");
    assert_eq!(
        (loaded.mesh.num_vertices(), loaded.mesh.num_faces()),
        (21384, 43368)
    );
    let patches = loaded.mesh.patches.as_deref().expect("colour patches");
    assert!(distinct(patches) > 1);
}

/// A mesh with awkward coordinates (thirds, tiny, huge, negative zero) and patches.
fn awkward_mesh() -> TriMesh {
    let mut m = icosphere(2, 1.0 / 3.0);
    for (i, p) in m.positions.iter_mut().enumerate() {
        *p += DVec3::new(1e-7 * i as f64, 1e20, -0.0) + DVec3::splat(std::f64::consts::PI);
    }
    m.positions[0] = DVec3::new(-0.0, 5e-324, 1.7976931348623157e308 / 1e300);
    m.patches = Some((0..m.num_faces() as u32).map(|f| (f / 7) * 3 + 5).collect());
    m
}

#[test]
fn obj_ply_off_round_trips_are_exact() {
    let dir = temp_dir("roundtrip");
    let m = awkward_mesh();
    let raw = LoadOptions::default();
    for name in ["m.obj", "m.ply", "m.OBJ"] {
        let p = dir.join(name);
        save_mesh(&p, &m).expect("save");
        let (back, _) = read_mesh(&p, &raw).expect("read back");
        assert_eq!(back.faces, m.faces, "{name}");
        assert_eq!(back.patches, m.patches, "{name}");
        for (a, b) in back.positions.iter().zip(&m.positions) {
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits),
                "{name}"
            );
        }
        assert!(!temp_path(&p).exists(), "temporary file left behind");
    }
    let p = dir.join("ascii.ply");
    write_ply(&p, &m, PlyEncoding::Ascii).expect("ascii ply");
    let (back, _) = read_mesh(&p, &raw).expect("read ascii ply");
    assert_eq!(back.positions, m.positions);
    assert_eq!(back.faces, m.faces);
    assert_eq!(back.patches, m.patches);
    let p = dir.join("m.off");
    save_mesh(&p, &m).expect("save off");
    let (back, _) = read_mesh(&p, &raw).expect("read off");
    assert_eq!(back.positions, m.positions);
    assert_eq!(back.faces, m.faces);
    // STL is f32 and has no patches: faces and positions to f32 precision.
    let p = dir.join("m.stl");
    save_mesh(&p, &icosphere(1, 1.0)).expect("save stl");
    let back = load(&p).expect("read stl").mesh;
    assert_eq!(back.num_faces(), 80);
    assert_eq!(back.num_vertices(), 42);
}

#[test]
fn save_replaces_existing_file_and_never_leaves_tmp() {
    let dir = temp_dir("save");
    let p = write(&dir, "out.obj", "old content");
    save_mesh(&p, &box_mesh(DVec3::ZERO, DVec3::ONE, 1)).expect("save");
    let m = load(&p).expect("reload").mesh;
    assert_eq!(m.num_faces(), 12);
    assert!(!temp_path(&p).exists());
    let missing = dir.join("no/such/dir/out.obj");
    assert!(matches!(save_mesh(&missing, &m), Err(MeshError::Io { .. })));
    assert!(matches!(
        save_mesh(dir.join("out.xyz"), &m),
        Err(MeshError::UnsupportedFormat { .. })
    ));
}

#[test]
fn empty_files_are_typed_errors() {
    let dir = temp_dir("empty");
    for name in ["e.obj", "e.off", "e.stl", "e.ply"] {
        let p = write(&dir, name, "");
        assert!(matches!(load(&p), Err(MeshError::Empty { .. })), "{name}");
    }
    let p = write(&dir, "only_vertices.obj", "v 0 0 0\nv 1 0 0\n");
    assert!(matches!(load(&p), Err(MeshError::Empty { .. })));
    let p = write(&dir, "zero.stl", [0u8; 84]);
    assert!(matches!(load(&p), Err(MeshError::Empty { .. })));
}

#[test]
fn truncated_files_are_typed_errors() {
    let dir = temp_dir("truncated");
    let full = dir.join("full.stl");
    save_mesh(&full, &box_mesh(DVec3::ZERO, DVec3::ONE, 1)).expect("save stl");
    let bytes = std::fs::read(&full).expect("read");
    assert_eq!(bytes.len(), 84 + 12 * 50);
    let p = write(&dir, "cut.stl", &bytes[..84 + 5 * 50 + 17]);
    match load(&p) {
        Err(MeshError::Truncated { what, .. }) => {
            assert!(what.contains("12") && what.contains('5'), "{what}")
        }
        other => panic!("expected Truncated, got {other:?}"),
    }
    let p = write(&dir, "header.stl", &bytes[..40]);
    assert!(matches!(load(&p), Err(MeshError::Truncated { .. })));
    let p = write(&dir, "cut.off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n");
    assert!(matches!(load(&p), Err(MeshError::Truncated { .. })));
    let p = write(
        &dir,
        "cut.stl.ascii.stl",
        "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n",
    );
    assert!(matches!(load(&p), Err(MeshError::Truncated { .. })));
    let ply = dir.join("full.ply");
    save_mesh(&ply, &box_mesh(DVec3::ZERO, DVec3::ONE, 1)).expect("save ply");
    let bytes = std::fs::read(&ply).expect("read");
    let p = write(&dir, "cut.ply", &bytes[..bytes.len() - 30]);
    assert!(
        matches!(load(&p), Err(MeshError::Truncated { .. })),
        "{:?}",
        load(&p)
    );
}

#[test]
fn nan_coordinate_is_rejected_with_vertex_index() {
    let dir = temp_dir("nan");
    let p = write(&dir, "nan.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n");
    match load(&p) {
        Err(MeshError::NonFinite { vertex, .. }) => assert_eq!(vertex, 1),
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let p = write(
        &dir,
        "inf.off",
        "OFF\n3 1 0\n0 0 0\n1 0 inf\n0 1 0\n3 0 1 2\n",
    );
    assert!(matches!(
        load(&p),
        Err(MeshError::NonFinite { vertex: 1, .. })
    ));
}

#[test]
fn out_of_range_index_names_face_and_line() {
    let dir = temp_dir("index");
    let p = write(
        &dir,
        "bad.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n",
    );
    match load(&p) {
        Err(MeshError::IndexOutOfRange {
            face,
            index,
            num_vertices,
            line,
            ..
        }) => {
            assert_eq!((face, index, num_vertices, line), (1, 8, 3, Some(5)));
        }
        other => panic!("expected IndexOutOfRange, got {other:?}"),
    }
    let p = write(
        &dir,
        "bad.off",
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
    );
    assert!(matches!(
        load(&p),
        Err(MeshError::IndexOutOfRange { index: 3, .. })
    ));
    let p = write(&dir, "zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    assert!(matches!(
        load(&p),
        Err(MeshError::Parse { line: Some(4), .. })
    ));
    let p = write(&dir, "garbage.obj", "v 0 0 0\nv 1 zero 0\n");
    assert!(matches!(
        load(&p),
        Err(MeshError::Parse { line: Some(2), .. })
    ));
}

#[test]
fn quads_are_split_and_pentagons_fanned_with_warnings() {
    let dir = temp_dir("polygons");
    let quads =
        format!("{CUBE_V}f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n");
    let p = write(&dir, "quads.obj", quads);
    let loaded = load(&p).expect("quad cube loads");
    assert_eq!(loaded.mesh.num_faces(), 12);
    assert!(loaded.warnings.contains(&Warning::QuadsSplit { count: 6 }));
    let topo = Topology::new(&loaded.mesh);
    assert!(topo.is_closed());
    assert!((loaded.mesh.signed_volume() - 1.0).abs() < 1e-12);

    let pent = "v 0 0 0\nv 2 0 0\nv 3 1 0\nv 1 2 0\nv -1 1 0\nf 1 2 3 4 5\n";
    let p = write(&dir, "pent.obj", pent);
    let loaded = load(&p).expect("pentagon loads");
    assert_eq!(loaded.mesh.num_faces(), 3);
    assert!(loaded.warnings.contains(&Warning::PolygonsTriangulated {
        count: 1,
        max_sides: 5
    }));
    let p = write(
        &dir,
        "pent.off",
        "OFF 5 1 0\n0 0 0\n2 0 0\n3 1 0\n1 2 0\n-1 1 0\n5 0 1 2 3 4\n",
    );
    assert_eq!(load(&p).expect("off pentagon").mesh.num_faces(), 3);
}

#[test]
fn duplicate_degenerate_faces_and_unused_vertices_are_dropped() {
    let dir = temp_dir("cleanup");
    let mut faces = CUBE_F.to_vec();
    faces.push("f 3 1 4"); // duplicate of face 0 (same vertices, other start)
    faces.push("f 1 1 2"); // repeated corner
    // Then a zero-area face on a new collinear vertex 9, and an unused vertex 10.
    let text = format!("{}v 0.5 0 0\nf 1 9 2\nv 7 7 7\n", cube_obj(&faces));
    let p = write(&dir, "dup.obj", text);
    let loaded = load(&p).expect("loads with warnings");
    let w = &loaded.warnings;
    assert!(
        w.contains(&Warning::DegenerateFacesDropped {
            count: 2,
            first_face: 13
        }),
        "{w:?}"
    );
    assert!(
        w.contains(&Warning::DuplicateFacesDropped {
            count: 1,
            first_face: 12
        }),
        "{w:?}"
    );
    // Vertex 9 (collinear one, only in a dropped face) and vertex 10 (unused).
    assert!(
        w.contains(&Warning::UnreferencedVerticesDropped { count: 2 }),
        "{w:?}"
    );
    assert_eq!(
        (loaded.mesh.num_vertices(), loaded.mesh.num_faces()),
        (8, 12)
    );
    assert_eq!(loaded.source_faces, (0..12).collect::<Vec<u32>>());
    assert!(Topology::new(&loaded.mesh).is_closed());
}

#[test]
fn three_faces_on_one_edge_is_non_manifold() {
    let dir = temp_dir("nonmanifold");
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n";
    let p = write(&dir, "fin.obj", text);
    match load(&p) {
        Err(MeshError::NonManifoldEdges { count, first, .. }) => {
            assert_eq!(count, 1);
            assert_eq!(first, vec![(0, 1)]);
        }
        other => panic!("expected NonManifoldEdges, got {other:?}"),
    }
    let lenient = load_with(
        &p,
        ValidateOptions {
            allow_non_manifold: true,
            ..Default::default()
        },
    )
    .expect("allowed");
    assert!(
        lenient
            .warnings
            .contains(&Warning::NonManifoldEdgesKept { count: 1 })
    );
}

#[test]
fn flipped_cube_face_is_an_error_and_fixed_with_one_flip() {
    let dir = temp_dir("orientation");
    let mut faces = CUBE_F.to_vec();
    faces[0] = "f 1 3 4"; // flipped
    let p = write(&dir, "flip.obj", cube_obj(&faces));
    match load(&p) {
        Err(MeshError::InconsistentOrientation { count, .. }) => assert_eq!(count, 3),
        other => panic!("expected InconsistentOrientation, got {other:?}"),
    }
    let fixed = load_with(
        &p,
        ValidateOptions {
            fix_orientation: true,
            ..Default::default()
        },
    )
    .expect("fixed");
    assert!(
        fixed
            .warnings
            .contains(&Warning::FacesReoriented { flipped: 1 })
    );
    assert!(Topology::new(&fixed.mesh).is_consistently_oriented());
    assert!((fixed.mesh.signed_volume() - 1.0).abs() < 1e-12);

    // A consistently inside-out cube: warning by default, flipped by the fix.
    let inverted: Vec<String> = CUBE_F
        .iter()
        .map(|f| {
            let v: Vec<&str> = f.split(' ').collect();
            format!("f {} {} {}", v[1], v[3], v[2])
        })
        .collect();
    let inv: Vec<&str> = inverted.iter().map(String::as_str).collect();
    let p = write(&dir, "inside_out.obj", cube_obj(&inv));
    let loaded = load(&p).expect("inside-out loads");
    assert!(
        loaded
            .warnings
            .contains(&Warning::InsideOut { components: 1 })
    );
    let fixed = load_with(
        &p,
        ValidateOptions {
            fix_orientation: true,
            ..Default::default()
        },
    )
    .expect("fixed");
    assert!(
        fixed
            .warnings
            .contains(&Warning::FacesReoriented { flipped: 12 })
    );
    assert!(fixed.mesh.signed_volume() > 0.0);
}

#[test]
fn cube_with_unwelded_face_is_cracked_then_welded() {
    let dir = temp_dir("crack");
    // Face pair on z=1 uses its own copies (9..12) of vertices 5..8.
    let mut text = cube_obj(&[]);
    text.push_str("v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n");
    let mut faces = CUBE_F.to_vec();
    faces[2] = "f 9 10 11";
    faces[3] = "f 9 11 12";
    for f in &faces {
        text.push_str(f);
        text.push('\n');
    }
    let p = write(&dir, "crack.obj", text);
    let eps = match load(&p) {
        Err(MeshError::Cracks {
            count,
            suggested_eps,
            ..
        }) => {
            assert_eq!(count, 8);
            suggested_eps
        }
        other => panic!("expected Cracks, got {other:?}"),
    };
    let welded = load_with(
        &p,
        ValidateOptions {
            weld: Some(eps),
            ..Default::default()
        },
    )
    .expect("welded");
    assert!(
        welded
            .warnings
            .contains(&Warning::VerticesWelded { merged: 4, eps })
    );
    assert_eq!(welded.mesh.num_vertices(), 8);
    assert!(Topology::new(&welded.mesh).is_closed());
    // The raw check agrees.
    let (raw, _) = read_mesh(&p, &LoadOptions::default()).expect("raw");
    assert!(find_cracks(&raw, &Topology::new(&raw), 1e-6).is_some());
}

#[test]
fn error_messages_name_the_file_and_a_fix() {
    let dir = temp_dir("messages");
    let mut faces = CUBE_F.to_vec();
    faces[0] = "f 1 3 4";
    let p = write(&dir, "my_part.obj", cube_obj(&faces));
    let msg = load(&p).expect_err("inconsistent").to_string();
    assert!(msg.contains("my_part.obj"), "{msg}");
    assert!(msg.contains("--fix-orientation"), "{msg}");
    let p = write(&dir, "broken.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n");
    let msg = load(&p).expect_err("truncated").to_string();
    assert!(
        msg.contains("broken.off") && msg.contains("export"),
        "{msg}"
    );
    let e = load(&require_data!("dirty/trimesh__featuretype.STL")).expect_err("cracks");
    let msg = e.to_string();
    assert!(
        msg.contains("featuretype.STL") && msg.contains("--weld "),
        "{msg}"
    );
    assert_eq!(
        e.path().file_name().and_then(|n| n.to_str()),
        Some("trimesh__featuretype.STL")
    );
    let p = write(&dir, "cloud.xyz", "1 2 3\n");
    let msg = load(&p).expect_err("unsupported").to_string();
    assert!(msg.contains("cloud.xyz") && msg.contains(".obj"), "{msg}");
}

#[test]
fn size_guard_and_missing_files() {
    let dir = temp_dir("size");
    let p = write(&dir, "cube.obj", cube_obj(&CUBE_F));
    let opts = LoadOptions {
        max_bytes: 10,
        ..Default::default()
    };
    assert!(matches!(
        load_mesh(&p, &opts),
        Err(MeshError::TooLarge { max_bytes: 10, .. })
    ));
    assert_eq!(LoadOptions::default().max_bytes, 2 << 30);
    assert!(matches!(
        load(&dir.join("missing.obj")),
        Err(MeshError::Io { .. })
    ));
}

#[test]
fn faceid_sidecar_overrides_groups_and_is_checked() {
    let dir = temp_dir("sidecar");
    let mut text = String::from(CUBE_V);
    for (i, f) in CUBE_F.iter().enumerate() {
        text.push_str(&format!("g side{}\n{f}\n", i / 2));
    }
    let p = write(&dir, "c.obj", &text);
    let m = load(&p).expect("groups").mesh;
    assert_eq!(m.patches.as_deref().map(distinct), Some(6));
    let ids: String = (0..12).map(|f| format!("{}\n", f % 3)).collect();
    write(&dir, "c.faceid", &ids);
    let loaded = load(&p).expect("sidecar");
    assert_eq!(loaded.mesh.patches.as_deref().map(distinct), Some(3));
    assert!(
        loaded
            .warnings
            .iter()
            .any(|w| matches!(w, Warning::PatchesFromSidecar { patches: 3, .. }))
    );
    write(&dir, "c.faceid", "0\n1\n");
    assert!(matches!(
        load(&p),
        Err(MeshError::PatchSidecar { line: None, .. })
    ));
    write(&dir, "c.faceid", "0\n1\nx\n");
    assert!(matches!(
        load(&p),
        Err(MeshError::PatchSidecar { line: Some(3), .. })
    ));
    let no_sidecars = LoadOptions {
        read_sidecars: false,
        ..Default::default()
    };
    assert!(load_mesh(&p, &no_sidecars).is_ok());
}

#[test]
fn stl_ascii_bare_solid_and_uppercase_extension() {
    let dir = temp_dir("stl");
    let mut text = String::from("solid\n");
    let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 1);
    for f in 0..cube.num_faces() {
        text.push_str("  FACET NORMAL 0 0 0\n    outer loop\n");
        for p in cube.triangle(f) {
            text.push_str(&format!("      vertex {} {} {}\n", p.x, p.y, p.z));
        }
        text.push_str("    endloop\n  endfacet\n");
    }
    text.push_str("endsolid\n");
    let p = write(&dir, "CUBE.STL", &text);
    let m = load(&p).expect("ascii stl").mesh;
    assert_eq!((m.num_vertices(), m.num_faces()), (8, 12));
    let mut first_seen: Vec<DVec3> = Vec::new();
    for f in &cube.faces {
        for &v in f {
            let p = cube.positions[v as usize];
            if !first_seen.contains(&p) {
                first_seen.push(p);
            }
        }
    }
    assert_eq!(m.positions, first_seen, "first-seen vertex order");
    // A binary STL whose header starts with "solid" is still binary.
    let bin = dir.join("b.stl");
    save_mesh(&bin, &cube).expect("save");
    let mut bytes = std::fs::read(&bin).expect("read");
    bytes[..6].copy_from_slice(b"solid ");
    let p = write(&dir, "solid_header.stl", bytes);
    assert_eq!(
        load(&p).expect("binary with solid header").mesh.num_faces(),
        12
    );
}

#[test]
fn ply_ascii_with_vertex_index_and_colours() {
    let dir = temp_dir("ply");
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                property float z\nelement face 4\nproperty list uchar int vertex_index\n\
                property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n\
                0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1 255 0 0\n3 0 1 3 255 0 0\n\
                3 0 3 2 0 0 255\n3 1 2 3 0 255 0\n";
    let p = write(&dir, "tet.ply", text);
    let m = load(&p).expect("tet").mesh;
    assert_eq!((m.num_vertices(), m.num_faces()), (4, 4));
    assert_eq!(m.patches, Some(vec![0, 0, 1, 2]));
    assert!(m.signed_volume() > 0.0);
    let bad = text.replace("3 1 2 3 0 255 0", "3 1 2 -3 0 255 0");
    let p = write(&dir, "neg.ply", bad);
    assert!(matches!(load(&p), Err(MeshError::Parse { .. })));
    let p = write(
        &dir,
        "junk.ply",
        "ply\nformat ascii 1.0\nelement vertex x\n",
    );
    assert!(matches!(
        load(&p),
        Err(MeshError::Parse { .. } | MeshError::Truncated { .. })
    ));
}

#[test]
fn warnings_display_as_sentences() {
    let w = Warning::QuadsSplit { count: 6 };
    assert_eq!(w.to_string(), "6 quads were split into two triangles each");
    let w = Warning::FacesReoriented { flipped: 1 };
    assert!(w.to_string().contains("1 faces were flipped"));
}

#[test]
fn mutated_files_never_panic() {
    // Deterministic mutations (truncation, random bytes, digit noise, cut-outs)
    // of small files in every format: each load must return, Ok or a typed error.
    let dir = temp_dir("mutations");
    let mut cube = box_mesh(DVec3::ZERO, DVec3::ONE, 1);
    cube.patches = Some((0..12).map(|f| f / 2).collect());
    let mut seeds: Vec<(String, Vec<u8>)> = Vec::new();
    for ext in ["obj", "ply", "stl", "off"] {
        let p = dir.join(format!("seed.{ext}"));
        save_mesh(&p, &cube).expect("save seed");
        seeds.push((ext.into(), std::fs::read(&p).expect("read seed")));
    }
    let p = dir.join("seed_ascii.ply");
    write_ply(&p, &cube, PlyEncoding::Ascii).expect("ascii seed");
    seeds.push(("ply".into(), std::fs::read(&p).expect("read seed")));
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut rand = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state as usize
    };
    let lenient = LoadOptions {
        validate: ValidateOptions {
            allow_non_manifold: true,
            allow_cracks: true,
            fix_orientation: true,
            weld: Some(1e-3),
            ..Default::default()
        },
        ..Default::default()
    };
    for (ext, bytes) in &seeds {
        for it in 0..400 {
            let mut b = bytes.clone();
            let len = b.len().max(1);
            match rand() % 4 {
                0 => b.truncate(rand() % (b.len() + 1)),
                1 => {
                    for _ in 0..=rand() % 8 {
                        let i = rand() % len;
                        b[i] = rand() as u8;
                    }
                }
                2 => {
                    for _ in 0..=rand() % 4 {
                        let i = rand() % len;
                        b[i] = b"0123456789-. \n/e"[rand() % 16];
                    }
                }
                _ => {
                    let (i, j) = (rand() % len, rand() % len);
                    b.drain(i.min(j)..i.max(j));
                }
            }
            let p = write(&dir, &format!("m{it}.{ext}"), &b);
            let _ = load(&p);
            let _ = load_mesh(&p, &lenient);
        }
    }
}
