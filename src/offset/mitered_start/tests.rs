//! Tests of `mitered_start`, on procedural shapes.

use super::*;
use crate::mesh::{EdgeKind, classify_edges};
use crate::mesh::{box_mesh, icosphere};

fn sheets_of(mesh: &TriMesh, shapes: &BTreeMap<u32, Shape>) -> (MiterSheets, Topology) {
    let topo = Topology::new(mesh);
    let feature: Vec<bool> = classify_edges(mesh, &topo, 30.0)
        .iter()
        .map(|k| *k != EdgeKind::Smooth)
        .collect();
    let sheets = MiterSheets::new(&topo, &feature, mesh.patches.as_deref(), shapes);
    (sheets, topo)
}

fn start_of(mesh: &TriMesh, shapes: &BTreeMap<u32, Shape>, d: f64, surfaces: bool) -> Vec<DVec3> {
    let (sheets, topo) = sheets_of(mesh, shapes);
    sheets.start(mesh, &topo, d, surfaces)
}

/// Each coordinate of a vertex of the unit box `cube` on a side moved
/// out by `d` in `moved`, the others where they were, within `tolerance`.
fn assert_unit_box_moved_out(cube: &TriMesh, moved: &[DVec3], d: f64, tolerance: f64) {
    for (p, q) in cube.positions.iter().zip(moved) {
        for k in 0..3 {
            let expect = match p[k] {
                0.0 => -d,
                1.0 => d,
                _ => 0.0,
            };
            assert!((q[k] - p[k] - expect).abs() < tolerance, "{p} -> {q}");
        }
    }
}

#[test]
fn a_cube_gets_the_exact_miter() {
    let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 3);
    let (sheets, topo) = sheets_of(&cube, &BTreeMap::new());
    // The facets' miter is held towards the mean normal by 1e-3 of the area.
    for (surfaces, tolerance) in [(true, 1e-5), (false, 3e-3)] {
        let moved = sheets.start(&cube, &topo, 0.1, surfaces);
        assert_unit_box_moved_out(&cube, &moved, 0.1, tolerance * 0.1);
    }
    let corners = (0..cube.num_vertices())
        .filter(|&v| sheets.num_sheets(v) == 3)
        .count();
    assert_eq!(corners, 8);
}

#[test]
fn a_sphere_moves_by_the_distance_not_the_facets_miter() {
    let mut ball = icosphere(2, 1.0);
    ball.patches = Some(vec![0; ball.num_faces()]);
    let sphere = Shape::Sphere {
        center: DVec3::ZERO,
        radius: 1.0,
    };
    let exact = start_of(&ball, &BTreeMap::from([(0, sphere)]), 0.05, false);
    let facets = start_of(&ball, &BTreeMap::new(), 0.05, false);
    for (q, f) in exact.iter().zip(&facets) {
        assert!((q.length() - 1.05).abs() < 1e-12, "{}", q.length());
        // The facets fold by about 19 degrees: their miter is 0.05 / cos(9.5).
        assert!(f.length() > 1.05 + 0.005 * 0.05, "{}", f.length());
    }
}

#[test]
fn a_cylinder_patch_next_to_a_plane_moves_onto_the_offset_cylinder() {
    // A quarter pipe (radius 1 about the z axis, 6 chords) meeting the
    // plane y = 0 at a right angle along the rim x = 1.
    let n = 6;
    let mut positions = Vec::new();
    for z in [0.0, 1.0] {
        for i in 0..=n {
            let t = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
            positions.push(DVec3::new(t.cos(), t.sin(), z));
        }
        positions.push(DVec3::new(3.0, 0.0, z));
    }
    let row = (n + 2) as u32;
    let n = n as u32;
    // Quads from a to b along z = 0 (and up to z = 1): the arc's wound so
    // their normals point at the axis (a hole), the plane's along -y.
    let quads = (0..n).map(|i| (i + 1, i, 0)).chain([(0, n + 1, 1)]);
    let mut faces = Vec::new();
    let mut patches = Vec::new();
    for (a, b, patch) in quads {
        faces.push([a, b, b + row]);
        faces.push([a, b + row, a + row]);
        patches.extend([patch; 2]);
    }
    let mesh = TriMesh {
        positions,
        faces,
        patches: Some(patches),
    };
    let cylinder = Shape::Cylinder {
        point: DVec3::ZERO,
        axis: DVec3::Z,
        radius: 1.0,
    };
    let plane = Shape::Plane {
        normal: DVec3::Y,
        offset: 0.0,
    };
    let d = 0.1;
    let radius = |q: DVec3| q.truncate().length();
    let exact = start_of(&mesh, &BTreeMap::from([(0, cylinder), (1, plane)]), d, true);
    let facets = start_of(
        &mesh,
        &BTreeMap::from([(0, cylinder), (1, plane)]),
        d,
        false,
    );
    let mean = start_of(&mesh, &BTreeMap::new(), d, true);
    // Faces are wound so their normals point towards the axis: a hole.
    for (v, p) in mesh.positions.iter().enumerate().filter(|(_, p)| p.x < 1.5) {
        assert!(
            (radius(exact[v]) - 0.9).abs() < 1e-6,
            "vertex {v} at {p}: {}",
            exact[v]
        );
        // Along the axis nothing moves.
        assert!((exact[v].z - p.z).abs() < 1e-9, "vertex {v}: {}", exact[v]);
    }
    // Without the primitive, or on the facets' planes, the rim vertex (on
    // the feature line) falls short; inside the patch the facets' miter
    // still follows the cylinder's normal lines.
    assert!(radius(mean[0]) > 0.9 + 0.01 * d, "{}", radius(mean[0]));
    assert!(radius(facets[0]) > 0.9 + 0.01 * d, "{}", radius(facets[0]));
    for (v, &q) in facets.iter().enumerate().take(n as usize).skip(1) {
        assert!((radius(q) - 0.9).abs() < 1e-9, "vertex {v}: {q}");
    }
    assert!(
        (exact[0].y + d).abs() < 1e-6,
        "the rim moves with the plane too"
    );
    // A relaxation's chordal error on the cylinder and the plane goes; the
    // rim (on two sheets) keeps its own.
    let (sheets, _) = sheets_of(&mesh, &BTreeMap::from([(0, cylinder), (1, plane)]));
    let mut relaxed = exact.clone();
    for q in relaxed.iter_mut() {
        *q += DVec3::new(0.01, -0.02, 0.03);
    }
    sheets.onto_primitives(&exact, &mut relaxed);
    for (v, &q) in relaxed.iter().enumerate().take(n as usize + 1).skip(1) {
        assert!((radius(q) - 0.9).abs() < 1e-12, "vertex {v}: {q}");
        assert!((q.z - 0.03).abs() < 1e-12, "along the axis: {q}");
    }
    // The rim goes back onto the plane it was on, and keeps its error
    // along it.
    let rim = exact[0] + DVec3::new(0.01, 0.0, 0.03);
    assert!((relaxed[0] - rim).length() < 1e-12, "{}", relaxed[0]);
    // The facets' miter puts the rim on the moved plane too.
    assert!((facets[0].y + d).abs() < 1e-12, "{}", facets[0]);
}

/// The box of [`box_mesh`] with one patch per side and its six planes.
fn box_with_planes(n: u32) -> (TriMesh, BTreeMap<u32, Shape>) {
    let mut cube = box_mesh(DVec3::ZERO, DVec3::ONE, n);
    let per_side = cube.num_faces() / 6;
    cube.patches = Some(
        (0..cube.num_faces())
            .map(|f| (f / per_side) as u32)
            .collect(),
    );
    let mut shapes = BTreeMap::new();
    for f in (0..cube.num_faces()).step_by(per_side) {
        let normal = cube.face_cross(f).normalize();
        let offset = normal.dot(cube.positions[cube.faces[f][0] as usize]);
        shapes.insert((f / per_side) as u32, Shape::Plane { normal, offset });
    }
    (cube, shapes)
}

#[test]
fn a_point_goes_onto_planes_that_cross_clearly_and_not_across_nearly_parallel_ones() {
    let level = |normal: DVec3| Level::Primitive {
        shape: Shape::Plane {
            normal,
            offset: 0.0,
        },
        sign: 1.0,
        at_start: 0.0,
    };
    let floor = level(DVec3::Z);
    let wall = level(DVec3::Y);
    let tilt = 5.0f64.to_radians();
    let slope = level(DVec3::new(0.0, -tilt.sin(), tilt.cos()));
    let x = DVec3::new(0.3, 0.002, 0.001);
    // Onto the crease of the floor and the wall: the least move.
    let y = onto_planes(x, &[floor, wall], 0.0);
    assert!((y - DVec3::new(0.3, 0.0, 0.0)).length() < 1e-15, "{y}");
    // At 5 degrees the floor's and the slope's line lies 0.001 / sin 5
    // away across it; only the floor is taken.
    let y = onto_planes(x, &[floor, slope], 0.0);
    assert!((y - DVec3::new(0.3, 0.002, 0.0)).length() < 1e-15, "{y}");
    // Three planes meet at a point; the slope beside the floor adds nothing.
    let side = level(DVec3::X);
    let y = onto_planes(x, &[floor, slope, wall, side], 0.0);
    assert!(y.length() < 1e-15, "{y}");
}

#[test]
fn on_planes_the_facets_miter_and_the_return_after_relaxing_are_exact() {
    let (cube, shapes) = box_with_planes(3);
    let (sheets, topo) = sheets_of(&cube, &shapes);
    let moved = sheets.start(&cube, &topo, 0.1, false);
    // Without the planes this miter is only within 3e-3 of 0.1 (above).
    assert_unit_box_moved_out(&cube, &moved, 0.1, 1e-12);
    // Every vertex slid off its planes goes back: an edge's along the
    // edge only, a corner to the corner.
    let mut slid = moved.clone();
    for q in slid.iter_mut() {
        *q += DVec3::new(0.01, -0.02, 0.03);
    }
    sheets.onto_primitives(&moved, &mut slid);
    for ((p, q), s) in cube.positions.iter().zip(&moved).zip(&slid) {
        for k in 0..3 {
            let on_plane = p[k] == 0.0 || p[k] == 1.0;
            let slide = [0.01, -0.02, 0.03][k];
            let expect = if on_plane { q[k] } else { q[k] + slide };
            assert!((s[k] - expect).abs() < 1e-12, "{p}: {q} -> {s}");
        }
    }
}
