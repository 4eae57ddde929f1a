//! Metrics: exact triangle-triangle cases, self-intersections of procedural
//! and real meshes, distances, dihedral deviation, quality, Hausdorff, the
//! JSON report and the `wnoffset check` command.

mod common;

use common::{run_ok, wnoffset_cli};

use glam::DVec3;
use std::path::Path;
use std::time::Instant;
use wnoffset::mesh::{LoadOptions, Topology, TriMesh, box_mesh, icosphere, load_mesh};
use wnoffset::metrics::{
    Grouping, HausdorffOptions, MetricsError, MetricsOptions, TargetDistance, WORST_CURVES,
    angle_quality, compute_report, curve_deviations, dihedral_deviation, feature_curves,
    flipped_faces, hausdorff, report_to_json, self_intersections, signed_distances,
    triangles_intersect, vertex_distances,
};

fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// Number of intersecting pairs of a mesh, grouped by components.
fn pairs(mesh: &TriMesh) -> usize {
    let topo = Topology::new(mesh);
    self_intersections(mesh, &topo, None).unwrap().num_pairs
}

/// A mesh made of the given triangles, each with its own three vertices.
fn soup(tris: &[[DVec3; 3]]) -> TriMesh {
    let positions = tris.iter().flatten().copied().collect();
    let faces = (0..tris.len() as u32)
        .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
        .collect();
    TriMesh::new(positions, faces)
}

const T0: [DVec3; 3] = [
    DVec3::new(0.0, 0.0, 0.0),
    DVec3::new(1.0, 0.0, 0.0),
    DVec3::new(0.0, 1.0, 0.0),
];

#[test]
fn tri_tri_constructed_cases() {
    // (name, other triangle, intersects T0)
    let cases: [(&str, [DVec3; 3], bool); 14] = [
        (
            "crossing",
            [v(0.2, 0.2, -1.0), v(0.3, 0.2, 1.0), v(0.25, 0.6, 0.0)],
            true,
        ),
        (
            "vertex on face interior",
            [v(0.25, 0.25, 0.0), v(0.3, 0.2, 1.0), v(0.2, 0.4, 1.0)],
            true,
        ),
        (
            "vertex on vertex",
            [v(0.0, 0.0, 0.0), v(-1.0, 0.0, 1.0), v(0.0, -1.0, 1.0)],
            true,
        ),
        (
            "vertex on edge",
            [v(0.5, 0.5, 0.0), v(1.0, 1.0, 1.0), v(1.0, 1.0, -1.0)],
            true,
        ),
        (
            "edge on edge (skew, one point)",
            [v(0.5, -0.5, 0.5), v(0.5, 0.5, -0.5), v(0.5, -1.0, -1.0)],
            true,
        ),
        (
            "edge through the face",
            [v(0.5, -0.5, 0.0), v(0.5, 0.5, 0.0), v(0.5, 0.0, 1.0)],
            true,
        ),
        (
            "coplanar overlap",
            [v(0.2, 0.2, 0.0), v(1.2, 0.2, 0.0), v(0.2, 1.2, 0.0)],
            true,
        ),
        (
            "coplanar contained",
            [v(0.1, 0.1, 0.0), v(0.3, 0.1, 0.0), v(0.1, 0.3, 0.0)],
            true,
        ),
        (
            "coplanar touching along an edge",
            [v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(1.0, 1.0, 0.0)],
            true,
        ),
        (
            "coplanar disjoint",
            [v(0.6, 0.6, 0.0), v(1.6, 0.6, 0.0), v(0.6, 1.6, 0.0)],
            false,
        ),
        (
            "near miss above the face",
            [v(0.25, 0.25, 1e-12), v(0.3, 0.2, 1.0), v(0.2, 0.4, 1.0)],
            false,
        ),
        (
            "near miss past the hypotenuse",
            [
                v(0.5 + 1e-12, 0.5 + 1e-12, 0.0),
                v(1.0, 1.0, 1.0),
                v(1.0, 1.0, -1.0),
            ],
            false,
        ),
        (
            "near miss of skew edges",
            [
                v(0.5, -0.5 - 1e-12, 0.5),
                v(0.5, 0.5 - 1e-12, -0.5),
                v(0.5, -1.0, -1.0),
            ],
            false,
        ),
        (
            "parallel planes",
            [v(0.0, 0.0, 1e-9), v(1.0, 0.0, 1e-9), v(0.0, 1.0, 1e-9)],
            false,
        ),
    ];
    for (name, t, expected) in cases {
        assert_eq!(triangles_intersect(&T0, &t), expected, "{name}");
        assert_eq!(triangles_intersect(&t, &T0), expected, "{name} (swapped)");
        // The same through the mesh path (non-adjacent faces: separate vertices).
        assert_eq!(
            pairs(&soup(&[T0, t])),
            usize::from(expected),
            "{name} (mesh)"
        );
    }
}

#[test]
fn adjacent_faces_count_only_beyond_what_they_share() {
    let p = |x, y, z| v(x, y, z);
    // Shared edge 0-1, open hinge at 90 degrees: no intersection.
    let hinge = TriMesh::new(
        vec![p(0., 0., 0.), p(1., 0., 0.), p(0.5, 1., 0.), p(0.5, 0., 1.)],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(pairs(&hinge), 0, "hinge");
    // Flat, unfolded (the two faces on opposite sides of the edge).
    let flat = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0.5, 1., 0.),
            p(0.5, -1., 0.),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(pairs(&flat), 0, "flat");
    // Folded flat onto each other: the second face lies on the first's side.
    let folded = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0.5, 1., 0.),
            p(0.3, 0.5, 0.),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(pairs(&folded), 1, "fold");
    // Nearly folded (1e-9 out of plane): a near miss.
    let nearly = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0.5, 1., 0.),
            p(0.3, 0.5, 1e-9),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    );
    assert_eq!(pairs(&nearly), 0, "nearly folded");
    // Shared vertex 0 only, the second face pierces the first.
    let pierce = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0., 1., 0.),
            p(0.3, 0.3, -0.5),
            p(0.3, 0.3, 0.5),
        ],
        vec![[0, 1, 2], [0, 3, 4]],
    );
    assert_eq!(pairs(&pierce), 1, "vertex-shared crossing");
    // Shared vertex only, the second face stays above: no intersection.
    let fan = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0., 1., 0.),
            p(0.6, 0.6, 0.1),
            p(0.6, 0.6, 0.5),
        ],
        vec![[0, 1, 2], [0, 3, 4]],
    );
    assert_eq!(pairs(&fan), 0, "vertex-shared, apart");
    // Shared vertex, coplanar, the second face inside the first's angle.
    let coplanar_fan = TriMesh::new(
        vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(0., 1., 0.),
            p(0.2, 0.1, 0.),
            p(0.1, 0.2, 0.),
        ],
        vec![[0, 1, 2], [0, 3, 4]],
    );
    assert_eq!(pairs(&coplanar_fan), 1, "vertex-shared coplanar overlap");
    // A duplicated face overlaps its twin.
    let twins = TriMesh::new(T0.to_vec(), vec![[0, 1, 2], [0, 2, 1]]);
    assert_eq!(pairs(&twins), 1, "duplicate face");
}

#[test]
fn closed_shapes_have_no_self_intersections() {
    assert_eq!(pairs(&icosphere(4, 1.0)), 0);
    assert_eq!(pairs(&box_mesh(v(0., 0., 0.), v(1., 2., 3.), 6)), 0);
}

#[test]
fn box_with_a_vertex_pushed_through_intersects() {
    let mut mesh = box_mesh(v(0., 0., 0.), v(1., 1., 1.), 4);
    let top = mesh
        .positions
        .iter()
        .position(|p| (*p - v(0.5, 0.5, 1.0)).length() < 1e-12)
        .expect("the box has a vertex at the centre of its top");
    mesh.positions[top] = v(0.5, 0.5, -0.2);
    let topo = Topology::new(&mesh);
    let si = self_intersections(&mesh, &topo, None).unwrap();
    assert!(si.num_pairs > 0, "{si:?}");
    // The fan of the pushed vertex crosses the bottom face: every pair is within the one component.
    assert_eq!(si.pairs_within(), si.num_pairs);
    assert_eq!(si.grouping, Grouping::Components);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut mesh = icosphere(1, 1.0);
    let topo = Topology::new(&mesh);
    assert!(matches!(
        self_intersections(&mesh, &topo, Some(&[0, 1])),
        Err(MetricsError::LabelCountMismatch {
            labels: 2,
            faces: 80
        })
    ));
    mesh.positions[3].x = f64::NAN;
    assert!(matches!(
        self_intersections(&mesh, &topo, None),
        Err(MetricsError::NonFinite { vertex: 3 })
    ));
    let mut bad = icosphere(1, 1.0);
    bad.faces[5][1] = 1000;
    assert!(matches!(
        angle_quality(&bad),
        Err(MetricsError::IndexOutOfRange {
            face: 5,
            index: 1000,
            ..
        })
    ));
}

#[test]
fn connectivity_mismatch_is_a_typed_error_naming_the_counts() {
    let a = icosphere(2, 1.0);
    let b = icosphere(1, 1.0);
    let err = flipped_faces(&a, &b).unwrap_err();
    assert!(
        matches!(
            err,
            MetricsError::VertexCountMismatch {
                input: 162,
                output: 42
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("162") && err.to_string().contains("42"));
    let mut c = a.clone();
    c.faces[7].swap(0, 1);
    let topo = Topology::new(&a);
    let err = dihedral_deviation(&a, &c, &topo, 30.0).unwrap_err();
    assert!(
        matches!(err, MetricsError::FaceMismatch { face: 7, .. }),
        "{err}"
    );
    let mut d = a.clone();
    d.faces.pop();
    assert!(matches!(
        vertex_distances(&a, &topo, &d, 30.0, None),
        Err(MetricsError::FaceCountMismatch {
            input: 320,
            output: 319
        })
    ));
}

#[test]
fn flipped_faces_are_found() {
    let tris = [
        T0,
        [v(2., 0., 0.), v(3., 0., 0.), v(2., 1., 0.)],
        [v(4., 0., 0.), v(5., 0., 0.), v(4., 1., 0.)],
    ];
    let input = soup(&tris);
    let mut output = input.clone();
    // Mirror face 1 in place: swapping two corner positions reverses its normal.
    output.positions.swap(4, 5);
    let flipped = flipped_faces(&input, &output).unwrap();
    assert_eq!(flipped.faces, vec![1]);
    assert_eq!(flipped_faces(&input, &input).unwrap().count, 0);
    // On a sphere, pushing a vertex through the centre flips its whole fan.
    let sphere = icosphere(3, 1.0);
    let mut dented = sphere.clone();
    dented.positions[0] = -0.5 * sphere.positions[0];
    let topo = Topology::new(&sphere);
    let flipped = flipped_faces(&sphere, &dented).unwrap();
    assert_eq!(flipped.count, topo.vertex_faces(0).len(), "{flipped:?}");
}

#[test]
fn min_angle_of_icosphere() {
    // The icosahedron is equilateral; subdivision projected onto the sphere
    // distorts the triangles a little (measured: 51.4 to 60 degrees at level 3).
    let q0 = angle_quality(&icosphere(0, 1.0)).unwrap();
    assert!((q0.min_angle_deg - 60.0).abs() < 1e-9, "{q0:?}");
    let q3 = angle_quality(&icosphere(3, 1.0)).unwrap();
    assert!(q3.min_angle_deg > 50.0 && q3.min_angle_deg < 60.0, "{q3:?}");
    assert!(q3.max_angle_deg < 75.0, "{q3:?}");
    let q = angle_quality(&box_mesh(v(0., 0., 0.), v(1., 1., 1.), 2)).unwrap();
    assert!((q.min_angle_deg - 45.0).abs() < 1e-9, "{q:?}");
}

#[test]
fn scaled_sphere_distances_equal_the_offset() {
    let (r, d) = (1.0, 0.05);
    let input = icosphere(4, r);
    let topo = Topology::new(&input);
    // The icosphere's faces sag inside the sphere by at most `gap`: the
    // largest distance from the origin's sphere to a face centroid.
    let gap = (0..input.num_faces())
        .map(|f| r - input.face_centroid(f).length())
        .fold(0.0, f64::max);
    assert!(gap < 2e-3, "gap {gap}"); // measured 1.14e-3 at level 4
    for sign in [1.0, -1.0] {
        let mut output = input.clone();
        for p in &mut output.positions {
            *p *= (r + sign * d) / r;
        }
        let dist = vertex_distances(&input, &topo, &output, 30.0, Some(sign * d)).unwrap();
        let s = dist.all.summary.unwrap();
        // Outward: each vertex is radially above an input vertex and the input
        // lies inside the ball, so the distance is exactly d. Inward: a face
        // may be nearer by up to its sag.
        let tol = if sign > 0.0 { 1e-12 } else { gap * 1.01 };
        for x in [s.min, s.median, s.max] {
            assert!((x - sign * d).abs() <= tol, "sign {sign}: {s:?}");
        }
        let rel = dist.all.relative.unwrap();
        assert!((rel.median - 1.0).abs() <= tol / d, "{rel:?}");
        // No feature edges on a sphere: every vertex is a smooth one.
        assert_eq!(dist.smooth.summary.unwrap().count, input.num_vertices());
        assert!(dist.feature.summary.is_none());

        let h = hausdorff(&output, &input, &HausdorffOptions::default()).unwrap();
        // Face interiors sit between radius r - gap and r, so their distances are within d * gap / r of d.
        assert!((h.distance - d).abs() <= d * gap / r + 1e-12, "{h:?}");
        assert!(h.a_to_b.sampling.random >= 100_000);
    }
}

/// A mitered offset of a box moves each face plane by `d`: a vertex that
/// slides along its moved face past an edge (or a corner) of the input is
/// farther than `d` from the input by design, and is summarised in the miter
/// zone by its distance to the moved planes, which stays `d`.
#[test]
fn vertices_slid_past_a_crease_are_in_the_miter_zone_at_the_offset_distance() {
    let d = 0.1;
    let box_ = box_mesh(v(-1.0, -1.0, -1.0), v(1.0, 1.0, 1.0), 4);
    // Outward on a box facing outward (+d), and the same motion on the box
    // turned over, where it goes against the normals (-d).
    for (input, target) in [(box_.clone(), d), (turned_over(&box_), -d)] {
        let topo = Topology::new(&input);
        let mut output = input.clone();
        for p in &mut output.positions {
            let on_side = |c: f64| if c.abs() == 1.0 { c } else { 0.0 };
            *p += d * DVec3::new(on_side(p.x), on_side(p.y), on_side(p.z));
        }
        let find = |q: DVec3| {
            input
                .positions
                .iter()
                .position(|p| p.distance(q) < 1e-12)
                .unwrap()
        };
        // Past the edge x = y = 1 (closest point inside the edge), and past the
        // corner (1, 1, 1), each along its own moved face.
        let (past_edge, past_corner) = (find(v(1.0, 0.5, 0.0)), find(v(0.5, 0.5, 1.0)));
        output.positions[past_edge] = v(1.0 + d, 1.0 + d / 2.0, 0.25);
        output.positions[past_corner] = v(1.0 + d / 2.0, 1.0 + d / 2.0, 1.0 + d);

        let dist = vertex_distances(&input, &topo, &output, 30.0, Some(target)).unwrap();
        let smooth = dist.smooth.summary.unwrap();
        let zone = dist.miter_zone.summary.unwrap();
        let feature = dist.feature.summary.unwrap();
        // 6 faces x 3 x 3 inner grid vertices, two of which slid.
        assert_eq!(smooth.count, 6 * 9 - 2, "{target}");
        assert_eq!(zone.count, 2, "{target}");
        for x in [smooth.min, smooth.max, zone.min, zone.max] {
            assert!((x - target).abs() < 1e-12, "{target}: {smooth:?} {zone:?}");
        }
        // Their plain distances: to the edge, and to the corner.
        for (i, plain) in [(past_edge, 1.25f64), (past_corner, 1.5)] {
            assert!((dist.signed[i] - target * plain.sqrt()).abs() < 1e-12);
            assert!(dist.mitered[i].is_some_and(|m| (m - target).abs() < 1e-12));
        }
        // Feature vertices sit at the miters: d sqrt(2) on edges, d sqrt(3) at corners.
        assert!(
            (feature.median.abs() - d * 2f64.sqrt()).abs() < 1e-12,
            "{feature:?}"
        );
        assert_eq!(dist.mitered.iter().flatten().count(), 2);
    }
}

/// `mesh` with every face turned over (normals pointing the other way).
fn turned_over(mesh: &TriMesh) -> TriMesh {
    let mut out = mesh.clone();
    for f in &mut out.faces {
        f.swap(1, 2);
    }
    out
}

/// A slab thinner than twice the offset, offset inward: the exact offset has
/// no surface left for it, so a connectivity-keeping output can only fold
/// its faces onto the mid-plane, short of the target. The smooth distance
/// over the kept surface leaves them out; on a box thick enough it keeps
/// every smooth vertex.
#[test]
fn the_kept_surface_distance_leaves_out_a_wall_the_offset_swallows() {
    let t = -0.15;
    // 4 x 4 x 0.2, 8 x 8 quads a side, all onto the mid-plane: the big
    // faces end 0.1 from the input (0.67 of |t|), the rim stays on itself.
    // The rim's inner rows lie within 0.1 of the big faces, so none of its
    // offset points is kept either.
    let slab = box_mesh(v(-2.0, -2.0, -0.1), v(2.0, 2.0, 0.1), 8);
    let topo = Topology::new(&slab);
    let mut folded = slab.clone();
    for p in &mut folded.positions {
        p.z = 0.0;
    }
    let dist = vertex_distances(&slab, &topo, &folded, 30.0, Some(t)).unwrap();
    let smooth = dist.smooth.relative.unwrap();
    // (Divided by a negative target, `min` is the farthest inward.)
    assert!((smooth.min - 0.1 / 0.15).abs() < 1e-9, "{smooth:?}");
    assert_eq!(smooth.count, 2 * 49 + 4 * 49);
    let kept = dist.smooth_kept.unwrap();
    assert_eq!(kept.left_out, smooth.count, "{kept:?}");
    assert!(kept.stats.summary.is_none());

    // 4 x 4 x 2: every face's inner vertices lie 0.25 or more from its
    // edges, beyond |t|; each moves in by |t|, as in the exact offset.
    let thick = box_mesh(v(-2.0, -2.0, -1.0), v(2.0, 2.0, 1.0), 8);
    let topo = Topology::new(&thick);
    let normals = thick.vertex_normals();
    let mut moved = thick.clone();
    for (p, n) in moved.positions.iter_mut().zip(&normals) {
        let n = n.unwrap();
        if n.abs().max_element() > 0.999 {
            *p += n * t;
        }
    }
    let dist = vertex_distances(&thick, &topo, &moved, 30.0, Some(t)).unwrap();
    let kept = dist.smooth_kept.unwrap();
    assert_eq!(kept.left_out, 0, "{kept:?}");
    let rel = kept.stats.relative.unwrap();
    assert_eq!(rel.count, dist.smooth.summary.unwrap().count);
    assert_eq!(rel.count, 6 * 49);
    assert!(
        (rel.min - 1.0).abs() < 1e-9 && (rel.max - 1.0).abs() < 1e-9,
        "{rel:?}"
    );
}

#[test]
fn distances_are_positive_on_the_side_the_normals_point_to() {
    let (r, d) = (1.0, 0.05);
    let outward = icosphere(3, r);
    let inward = turned_over(&outward);
    let out_pt = v(0.0, 0.0, r + d);
    let in_pt = v(0.0, 0.0, r - d);
    let sign = |mesh: &TriMesh, p: DVec3| signed_distances(mesh, &[p]).unwrap()[0].signum();
    // A closed part facing outward: outside positive.
    assert_eq!((sign(&outward, out_pt), sign(&outward, in_pt)), (1.0, -1.0));
    // Facing inward (W is -1 inside, not 1): its normals point inside, and so
    // does the positive side, as `wnoffset offset` moves for +d.
    assert_eq!((sign(&inward, out_pt), sign(&inward, in_pt)), (-1.0, 1.0));

    // An open sheet (z = 0, normals +z) both ways, with points near its middle.
    let sheet = {
        let mut m = box_mesh(v(-1.0, -1.0, -1.0), v(1.0, 1.0, 0.0), 4);
        let keep: Vec<[u32; 3]> = m
            .faces
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&i| m.positions[i as usize].z == 0.0))
            .collect();
        m.faces = keep;
        m
    };
    let (above, below) = (v(0.1, 0.2, 0.05), v(0.1, 0.2, -0.05));
    assert_eq!((sign(&sheet, above), sign(&sheet, below)), (1.0, -1.0));
    let flipped = turned_over(&sheet);
    assert_eq!((sign(&flipped, above), sign(&flipped, below)), (-1.0, 1.0));

    // A small ball buried in a big one: around the small ball's surface W is 1
    // outside it and 2 inside, so a 1/2 threshold would call both sides inside.
    let mut assembly = icosphere(3, 3.0);
    let small = icosphere(3, r);
    let base = assembly.positions.len() as u32;
    assembly.positions.extend(&small.positions);
    assembly
        .faces
        .extend(small.faces.iter().map(|f| f.map(|i| i + base)));
    assert_eq!(
        (sign(&assembly, out_pt), sign(&assembly, in_pt)),
        (1.0, -1.0)
    );
}

#[test]
fn identical_meshes_have_zero_deviation_and_distance() {
    let loaded = load_mesh(
        require_data!("gallery/libigl-tutorial-data__fandisk.off"),
        &LoadOptions::default(),
    )
    .unwrap();
    let mesh = loaded.mesh;
    let options = MetricsOptions {
        target: Some(0.02 * mesh.major_axis()),
        hausdorff: HausdorffOptions {
            min_random: 20_000,
            ..HausdorffOptions::default()
        },
        ..MetricsOptions::default()
    };
    let r = compute_report(&mesh, &mesh, &options).unwrap();
    assert_eq!(r.self_intersections.num_pairs, 0);
    assert_eq!(r.flipped_faces.count, 0);
    // The source's own count: 710 edges > 30 degrees.
    assert_eq!(r.dihedral.edges, 710);
    assert_eq!(r.dihedral.max_deg, 0.0);
    // Against the exact offset too: a mesh is its own offset by zero.
    assert_eq!(r.dihedral.vs_offset.edges, 710);
    assert!(
        r.dihedral.vs_offset.max_deg < 1e-9,
        "{:?}",
        r.dihedral.vs_offset
    );
    let s = r.distance.all.summary.unwrap();
    assert!(s.min.abs() < 1e-12 && s.max.abs() < 1e-12, "{s:?}");
    assert!(r.hausdorff.distance < 1e-12 * mesh.major_axis());
    assert_eq!(r.output_quality, r.input_quality);
    let json = report_to_json(&r).unwrap();
    let parsed: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(parsed["self_intersections"]["num_pairs"], 0);
    assert_eq!(parsed["dihedral"]["edges"], 710);

    // A box corner pulled out changes the creases around it.
    let input = box_mesh(v(0., 0., 0.), v(1., 1., 1.), 3);
    let mut output = input.clone();
    let corner = output
        .positions
        .iter()
        .position(|p| *p == v(1., 1., 1.))
        .unwrap();
    output.positions[corner] = v(1.1, 1.1, 1.1);
    let topo = Topology::new(&input);
    let dev = dihedral_deviation(&input, &output, &topo, 30.0).unwrap();
    assert_eq!(dev.edges, 12 * 3);
    assert!(dev.max_deg > 1.0 && dev.mean_deg > 0.0, "{dev:?}");
    // Planar sides: the exact offset's angles are the input's.
    assert!(
        (dev.vs_offset.max_deg - dev.max_deg).abs() < 1e-9,
        "{dev:?}"
    );
    assert_eq!(
        dihedral_deviation(&input, &input, &topo, 30.0)
            .unwrap()
            .max_deg,
        0.0
    );
}

/// The feature edges chain into curves between the corners, and each
/// curve's share is its part of the mean: a box edge's middle vertex pushed
/// out changes that edge's curve and no other.
#[test]
fn the_dihedral_mean_splits_into_the_shares_of_the_feature_curves() {
    let input = box_mesh(v(0., 0., 0.), v(1., 1., 1.), 4);
    let topo = Topology::new(&input);
    let mut output = input.clone();
    let middle = output
        .positions
        .iter()
        .position(|p| *p == v(0.5, 0., 1.))
        .unwrap();
    output.positions[middle] += v(0., -0.1, 0.05);
    let dev = dihedral_deviation(&input, &output, &topo, 30.0).unwrap();
    assert_eq!(dev.edges, 12 * 4);
    let edges: Vec<u32> = dev.per_edge.iter().map(|p| p.0).collect();
    // Twelve curves of four edges: the corners (three feature edges) end them.
    let labels = feature_curves(&input, &topo, &edges);
    let mut sizes = vec![0; 12];
    for &l in &labels {
        sizes[l as usize] += 1;
    }
    assert_eq!(sizes, vec![4; 12], "{labels:?}");
    let (all, ranks) = curve_deviations(&input, &topo, &dev.per_edge);
    assert_eq!(all.len(), 12);
    assert_eq!(ranks.len(), dev.per_edge.len());
    let total: f64 = all.iter().map(|c| c.share_deg).sum();
    assert!(
        (total - dev.mean_deg).abs() < 1e-12,
        "{total} vs {}",
        dev.mean_deg
    );
    let worst = &all[0];
    assert!(dev.mean_deg > 0.1);
    assert!((worst.share_deg - dev.mean_deg).abs() < 1e-12, "{worst:?}");
    assert_eq!(worst.edges, 4);
    assert_eq!(worst.kept, None);
    assert!((worst.max_deg - dev.max_deg).abs() < 1e-12);
    assert_eq!(Some(worst.max_edge), dev.max_edge);
    assert!((worst.angle_in_deg - 90.0).abs() < 1e-9, "{worst:?}");
    // The box edge along x at y = 0, z = 1, in input positions.
    assert_eq!((worst.min, worst.max), ([0., 0., 1.], [1., 0., 1.]));
    assert!(all[1..].iter().all(|c| c.share_deg == 0.0), "{all:?}");
    assert!(all.windows(2).all(|w| w[0].share_deg >= w[1].share_deg));
    assert!(all.iter().enumerate().all(|(i, c)| c.rank == i));
    for (&(e, deviation), &rank) in dev.per_edge.iter().zip(&ranks) {
        if rank != 0 {
            assert_eq!(deviation, 0.0, "edge {e}");
        }
    }
    // The report keeps the worst ones, with the kept creases counted.
    assert_eq!(dev.curves.len(), WORST_CURVES);
    let options = MetricsOptions {
        target: Some(0.05),
        hausdorff: HausdorffOptions {
            min_random: 1000,
            ..HausdorffOptions::default()
        },
        ..MetricsOptions::default()
    };
    let r = compute_report(&input, &output, &options).unwrap();
    assert_eq!(r.dihedral.curves[0].kept, Some(4));
    assert_eq!(r.dihedral.per_edge_kept.as_ref().map(Vec::len), Some(48));

    // Where two feature edges meet at a right angle the curve ends too: the
    // border of one side, as an edge list, is four curves, not one loop.
    let top: Vec<u32> = (0..topo.num_edges() as u32)
        .filter(|&e| {
            let [a, b] = topo.edge(e as usize);
            let (p, q) = (input.positions[a as usize], input.positions[b as usize]);
            let side = |a: f64, b: f64| a == b && (a == 0.0 || a == 1.0);
            p.z == 1.0 && q.z == 1.0 && (side(p.x, q.x) || side(p.y, q.y))
        })
        .collect();
    assert_eq!(top.len(), 16);
    let labels = feature_curves(&input, &topo, &top);
    let curves = labels.iter().copied().max().map_or(0, |m| m + 1);
    assert_eq!(curves, 4, "{labels:?}");
}

/// A half-cylinder ridge (radius `r`, along y) on a plate, as an open strip
/// facing +z: the profile runs x = -2 .. 2, `arc` segments over the ridge.
/// With `offset = Some(t)`, the same connectivity placed on the exact offset
/// by `t`: the plate at z = t, the ridge at radius r + t, the concave creases
/// where they meet (the ridge's angle there is asin(t / (r + t)) above the
/// plate, so the exact offset's crease is that much shallower than 90 deg).
fn ridge_on_plate(r: f64, arc: usize, offset: Option<f64>) -> TriMesh {
    let (half, flat, rows) = (2.0, 8, 6);
    let t = offset.unwrap_or(0.0);
    let theta_c = (t / (r + t)).asin();
    let crease_x = ((r + t).powi(2) - t * t).sqrt();
    let mut profile: Vec<(f64, f64)> = Vec::new();
    for i in 0..flat {
        let s = i as f64 / flat as f64;
        profile.push((-half + s * (half - crease_x), t));
    }
    for i in 0..=arc {
        let theta = std::f64::consts::PI * (1.0 - i as f64 / arc as f64);
        let theta = theta_c + theta / std::f64::consts::PI * (std::f64::consts::PI - 2.0 * theta_c);
        profile.push(((r + t) * theta.cos(), (r + t) * theta.sin()));
    }
    for i in 1..=flat {
        let s = i as f64 / flat as f64;
        profile.push((crease_x + s * (half - crease_x), t));
    }
    let n = profile.len() as u32;
    let mut positions = Vec::new();
    for j in 0..=rows {
        for &(x, z) in &profile {
            positions.push(v(x, j as f64 * 0.5, z));
        }
    }
    let mut faces = Vec::new();
    for j in 0..rows as u32 {
        for i in 0..n - 1 {
            let (a, b) = (j * n + i, j * n + i + 1);
            let (c, d) = (a + n, b + n);
            // Normals up: x runs along the profile, y across the rows.
            faces.push([a, b, d]);
            faces.push([a, d, c]);
        }
    }
    TriMesh::new(positions, faces)
}

/// The exact offset of a ridge on a plate changes its concave creases'
/// angle (module doc of `metrics/offset_crease_angles.rs`): against the input
/// it deviates by the ridge's new angle, against the exact offset by no more
/// than the arc's facets; a crease the output rounds shows against both.
#[test]
fn creases_beside_a_curved_face_are_measured_against_the_exact_offset() {
    let (r, t, arc) = (1.0, 0.5, 64);
    let input = ridge_on_plate(r, arc, None);
    let exact = ridge_on_plate(r, arc, Some(t));
    let topo = Topology::new(&input);
    let dev = dihedral_deviation(&input, &exact, &topo, 30.0).unwrap();
    // Two creases along the six rows.
    assert_eq!(dev.edges, 2 * 6, "{dev:?}");
    let shift = (t / (r + t)).asin().to_degrees();
    assert!(dev.mean_deg > shift - 3.0, "{dev:?} against {shift}");
    // The output's facets span 141 of the arc's 180 degrees in 64 steps
    // (2.2 deg each), the input's under them 2.8 deg each: their normals
    // differ by about half a facet (measured: 0.68 deg; against the input:
    // 19.2).
    assert!(dev.vs_offset.max_deg < 1.0, "{:?}", dev.vs_offset);
    assert_eq!(dev.vs_offset.left_out, 0);

    // Round the creases: lift the crease rows by 2% of the offset (the
    // faces beside them are 0.07 wide).
    let mut rounded = exact.clone();
    let creases: Vec<usize> = (0..rounded.num_vertices())
        .filter(|&i| {
            let p = exact.positions[i];
            (p.z - t).abs() < 1e-12 && (p.x.abs() - ((r + t).powi(2) - t * t).sqrt()).abs() < 1e-12
        })
        .collect();
    assert_eq!(creases.len(), 2 * 7);
    for &i in &creases {
        rounded.positions[i].z += 0.02 * t;
    }
    let dev = dihedral_deviation(&input, &rounded, &topo, 30.0).unwrap();
    // Measured: 11.8 deg.
    assert!(dev.vs_offset.mean_deg > 5.0, "{:?}", dev.vs_offset);
}

#[test]
fn target_distance_parses_percent_and_absolute() {
    assert_eq!(
        TargetDistance::parse("2%").unwrap().resolve(50.0),
        0.02 * 50.0
    );
    assert_eq!(TargetDistance::parse("0.5").unwrap().resolve(50.0), 0.5);
    assert!(matches!(
        TargetDistance::parse("2 mm"),
        Err(MetricsError::BadTarget { .. })
    ));
}

/// The assemblies of the data folder: parts that touch and parts that cross.
///
/// The data's description says 9 part pairs of as1 (18 parts by `.partid`) and 4 component
/// pairs of v8_engine (13 components) interpenetrate. The exact test finds
/// more, and the difference is what is counted:
/// - as1: 32 part pairs are in contact (the exact test counts touching, and
///   bolts, nuts and plates rest on each other over coplanar faces); 24 of
///   them cross (an edge strictly through a face). 22 of those are nominally
///   coincident cylinder seats (bolt in hole, nut on bolt) tessellated
///   independently, whose facets cross by about the chord sag: a vertex of
///   one part lies up to 0.07-0.11 model units (4e-4 of the major axis)
///   inside the other; the other 2 ([7, 11], [11, 17]) cross in 12-14 face
///   pairs with no vertex inside. None goes deeper.
/// - v8_engine: 18 component pairs cross: the 12 small parts each with the
///   block (vertex depth 0.09-0.49, up to 1% of the major axis; the three
///   deepest are components 10-12) and 6 pairs of small parts that cross
///   each other in 24 face pairs without a vertex inside.
///
/// Those figures presumably count only some of these by eye or by
/// depth; the numbers below are what the exact test measures.
#[test]
fn assembly_part_pairs_intersect() {
    let as1 = load_mesh(
        require_data!("assembly/pythonocc-demos__as1-oc-214.stp__gmsh.obj"),
        &LoadOptions::default(),
    )
    .unwrap();
    let parts = as1.parts.as_deref().expect("as1 has a .partid");
    let topo = Topology::new(&as1.mesh);
    let t = Instant::now();
    let si = self_intersections(&as1.mesh, &topo, Some(parts)).unwrap();
    let elapsed = t.elapsed().as_secs_f64();
    print_groups("as1", as1.mesh.num_faces(), elapsed, &si);
    assert_eq!(si.grouping, Grouping::Parts);
    assert_eq!(si.num_groups, 18);
    assert_eq!(si.between_groups.len(), AS1_PART_PAIRS_IN_CONTACT);
    assert_eq!(si.crossing_group_pairs(), AS1_PART_PAIRS_CROSSING);
    assert_eq!(si.pairs_within(), 0, "the parts themselves are clean");

    let v8 = load_mesh(
        require_data!("assembly/geogram.data__v8_engine.obj"),
        &LoadOptions::default(),
    )
    .unwrap();
    let topo = Topology::new(&v8.mesh);
    let t = Instant::now();
    let si = self_intersections(&v8.mesh, &topo, None).unwrap();
    let elapsed = t.elapsed().as_secs_f64();
    print_groups("v8_engine", v8.mesh.num_faces(), elapsed, &si);
    assert_eq!(si.grouping, Grouping::Components);
    assert_eq!(si.num_groups, 13);
    assert_eq!(si.between_groups.len(), V8_COMPONENT_PAIRS_IN_CONTACT);
    assert_eq!(si.crossing_group_pairs(), V8_COMPONENT_PAIRS_CROSSING);
    assert_eq!(si.pairs_within(), 0, "the components themselves are clean");
    // The issue asks for < 1 s on 44k faces (2 cores, release); allow for a busy machine.
    assert!(
        elapsed < 5.0,
        "{elapsed} s for {} faces",
        v8.mesh.num_faces()
    );
}

fn print_groups(name: &str, faces: usize, seconds: f64, si: &wnoffset::metrics::SelfIntersections) {
    println!(
        "{name}: {faces} faces, {seconds:.3} s: {} pairs ({} crossing), {} faces; {} group pairs in contact, {} crossing",
        si.num_pairs,
        si.num_crossing_pairs,
        si.num_faces,
        si.between_groups.len(),
        si.crossing_group_pairs()
    );
    for g in &si.between_groups {
        println!(
            "  {:?}: {} pairs, {} crossing, {} faces",
            g.groups, g.pairs, g.crossing_pairs, g.faces
        );
    }
    for g in &si.within_groups {
        println!(
            "  within {}: {} pairs, {} crossing",
            g.group, g.pairs, g.crossing_pairs
        );
    }
}

/// Measured part pairs of as1 that touch or cross (see `assembly_part_pairs_intersect`).
const AS1_PART_PAIRS_IN_CONTACT: usize = 32;
/// Measured part pairs of as1 with crossing faces.
const AS1_PART_PAIRS_CROSSING: usize = 24;
/// Measured component pairs of v8_engine that touch or cross.
const V8_COMPONENT_PAIRS_IN_CONTACT: usize = 18;
/// Measured component pairs of v8_engine with crossing faces.
const V8_COMPONENT_PAIRS_CROSSING: usize = 18;

#[test]
fn check_command_writes_json_for_a_mesh_against_itself() {
    let model = require_data!("gallery/NH-Rep__00007974_5.obj");
    let dir = std::env::temp_dir().join(format!("wnoffset-metrics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("check.json");
    let stdout = run_ok(
        wnoffset_cli()
            .args(["check"])
            .arg(&model)
            .arg(&model)
            .args(["--target", "2%", "--samples", "20000", "--json"])
            .arg(&json),
    );
    for label in [
        "self-intersections",
        "flipped faces",
        "dihedral deviation",
        "worst curves",
        "smooth distance",
        "/ target",
        "feature distance",
        "min angle",
        "hausdorff",
    ] {
        assert!(stdout.contains(label), "{label} missing from\n{stdout}");
    }
    let text = std::fs::read_to_string(&json).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["self_intersections"]["num_pairs"], 0, "{text}");
    assert_eq!(v["flipped_faces"]["count"], 0);
    assert_eq!(v["dihedral"]["max_deg"], 0.0);
    assert_eq!(v["distance"]["smooth"]["summary"]["max"], 0.0);
    // On the input itself no vertex is past a crease: the zone is there, empty.
    let zone = v["distance"]
        .get("miter_zone")
        .expect("distance.miter_zone");
    assert!(zone["summary"].is_null(), "{zone}");
    assert!(!stdout.contains("miter zone"), "{stdout}");
    assert!(!dir.join("check.json.tmp").exists());

    // One mesh: self-intersections and quality only.
    let json1 = dir.join("one.json");
    run_ok(
        wnoffset_cli()
            .arg("check")
            .arg(&model)
            .arg("--json")
            .arg(&json1),
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json1).unwrap()).unwrap();
    assert_eq!(v["self_intersections"]["num_pairs"], 0);
    assert!(v["quality"]["min_angle_deg"].as_f64().unwrap() > 0.0);

    // A bad target is refused with a message naming the accepted forms.
    let out = wnoffset_cli()
        .arg("check")
        .arg(&model)
        .arg(&model)
        .args(["--target", "two"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("2%"));
    // The JSON may never replace a mesh being checked.
    let out = wnoffset_cli()
        .arg("check")
        .arg(&model)
        .arg("--json")
        .arg(&model)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let _ = std::fs::remove_dir_all(&dir);
    assert!(Path::new(&model).is_file());
}

/// `check --distance-csv` lists every output vertex once, with its class and
/// distance: a 2 x 2 x 2 box moved out by 0.1 along each face (its faces'
/// inner vertices at 0.1, its edges and corners at the miter) and checked
/// with a target of 0.1 has each face's centre vertex smooth, kept and at
/// 1.0 of the target, and its other vertices on features.
#[test]
fn check_command_writes_the_vertex_distances_as_csv() {
    let dir = std::env::temp_dir().join(format!("wnoffset-distance-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cube = box_mesh(v(-1.0, -1.0, -1.0), v(1.0, 1.0, 1.0), 2);
    let mut moved = cube.clone();
    for p in &mut moved.positions {
        let side = |c: f64| if c.abs() == 1.0 { c } else { 0.0 };
        *p += 0.1 * DVec3::new(side(p.x), side(p.y), side(p.z));
    }
    let (input, output, csv) = (dir.join("in.obj"), dir.join("out.obj"), dir.join("v.csv"));
    wnoffset::mesh::io::write_obj(&input, &cube).unwrap();
    wnoffset::mesh::io::write_obj(&output, &moved).unwrap();
    run_ok(
        wnoffset_cli()
            .arg("check")
            .arg(&input)
            .arg(&output)
            .args(["--samples", "1000", "--target=0.1", "--distance-csv"])
            .arg(&csv),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("vertex,x_in,y_in,z_in,x_out,y_out,z_out,class,distance,relative,kept")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), cube.num_vertices());
    let smooth: Vec<&Vec<&str>> = rows.iter().filter(|r| r[7] == "smooth").collect();
    assert_eq!(smooth.len(), 6, "{rows:?}");
    for r in &smooth {
        assert!((r[9].parse::<f64>().unwrap() - 1.0).abs() < 1e-6, "{r:?}");
        assert_eq!(r[10], "1");
    }
    assert!(
        rows.iter()
            .filter(|r| r[7] != "smooth")
            .all(|r| r[7] == "feature")
    );
    // A corner sits at the miter, 0.1 sqrt 3 from the input.
    let corner = rows
        .iter()
        .find(|r| r[1] == "1" && r[2] == "1" && r[3] == "1")
        .unwrap();
    assert!((corner[8].parse::<f64>().unwrap() - 0.1 * 3f64.sqrt()).abs() < 1e-6);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `check --dihedral-csv` lists every measured feature edge once, with the
/// input's and output's signed angles and their difference; a cube with one
/// corner pushed in loses its creases only at that corner.
#[test]
fn check_command_writes_the_feature_edges_as_csv() {
    let dir = std::env::temp_dir().join(format!("wnoffset-dihedral-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 2);
    let mut dented = cube.clone();
    let corner = dented
        .positions
        .iter()
        .position(|p| *p == DVec3::ONE)
        .unwrap();
    dented.positions[corner] -= DVec3::splat(0.2);
    let (input, output, csv) = (dir.join("in.obj"), dir.join("out.obj"), dir.join("e.csv"));
    wnoffset::mesh::io::write_obj(&input, &cube).unwrap();
    wnoffset::mesh::io::write_obj(&output, &dented).unwrap();
    let json = dir.join("r.json");
    run_ok(
        wnoffset_cli()
            .arg("check")
            .arg(&input)
            .arg(&output)
            .args(["--samples", "1000", "--dihedral-csv"])
            .arg(&csv)
            .arg("--json")
            .arg(&json),
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("edge,a,b,x,y,z,patch_f,patch_g,angle_in,angle_out,deviation,kept,vs_offset,curve")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    // 12 cube edges of 2 segments each.
    assert_eq!(rows.len(), 24);
    assert_eq!(
        rows.len() as u64,
        report["dihedral"]["edges"].as_u64().unwrap()
    );
    let num = |r: &Vec<String>, k: usize| r[k].parse::<f64>().unwrap();
    let mut max = 0.0_f64;
    for r in &rows {
        let (angle_in, angle_out, deviation) = (num(r, 8), num(r, 9), num(r, 10));
        assert!((angle_in.abs() - 90.0).abs() < 1e-6, "{r:?}");
        assert!(
            (deviation - (angle_out - angle_in).abs()).abs() < 1e-5,
            "{r:?}"
        );
        // A cube's faces are planar: the exact offset keeps its angles.
        assert!((num(r, 12) - deviation).abs() < 1e-5, "{r:?}");
        let mid = DVec3::new(num(r, 3), num(r, 4), num(r, 5));
        let touches_corner = [num(r, 1), num(r, 2)].contains(&(corner as f64));
        if !touches_corner && (mid - DVec3::ONE).length() > 0.75 {
            assert!(deviation < 1e-6, "far from the dent: {r:?}");
        }
        max = max.max(deviation);
    }
    assert!((max - report["dihedral"]["max_deg"].as_f64().unwrap()).abs() < 1e-5);
    assert!(max > 1.0);
    // Without a target nothing says which creases an offset keeps; with one,
    // an outward offset of a cube keeps all twelve edges, an inward one by
    // more than half the side none.
    assert!(rows.iter().all(|r| r.len() == 14 && r[11].is_empty()));
    // The three box edges at the dented corner are the three worst curves
    // (their shares add up to the mean), and every edge that changed lies
    // on one of them.
    let curves = report["dihedral"]["curves"].as_array().unwrap();
    assert_eq!(curves.len(), 10);
    let share = |c: &serde_json::Value| c["share_deg"].as_f64().unwrap();
    let three: f64 = curves[..3].iter().map(share).sum();
    let mean = report["dihedral"]["mean_deg"].as_f64().unwrap();
    assert!((three - mean).abs() < 1e-9, "{three} vs {mean}");
    assert!(curves[3..].iter().all(|c| share(c) == 0.0));
    for r in &rows {
        let rank: usize = r[13].parse().unwrap();
        assert!(rank < 12, "{r:?}");
        if num(r, 10) > 1e-6 {
            assert!(rank < 3, "{r:?}");
        }
    }
    for (target, kept) in [("0.1", "1"), ("-0.6", "0")] {
        run_ok(
            wnoffset_cli()
                .arg("check")
                .arg(&input)
                .arg(&output)
                .args([
                    "--samples",
                    "1000",
                    &format!("--target={target}"),
                    "--dihedral-csv",
                ])
                .arg(&csv),
        );
        let text = std::fs::read_to_string(&csv).unwrap();
        let flags: Vec<&str> = text
            .lines()
            .skip(1)
            .filter_map(|l| l.split(',').nth(11))
            .collect();
        assert_eq!(flags.len(), 24);
        assert!(
            flags.iter().all(|f| *f == kept),
            "target {target}: {flags:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// An offset of an unsuitable input has the prepared mesh's connectivity:
/// `check` on the raw input prepares it again, as `wnoffset offset` did, and
/// compares with that (here the prepared mesh itself, so nothing moved).
#[test]
fn check_command_prepares_an_unsuitable_input_as_offset_does() {
    let model = require_data!("gallery/libigl-tutorial-data__fandisk.off");
    let dir = std::env::temp_dir().join(format!("wnoffset-check-prepared-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let prepared = dir.join("prepared.obj");
    run_ok(
        wnoffset_cli()
            .arg("prepare")
            .arg(&model)
            .arg("-o")
            .arg(&prepared),
    );
    let json = dir.join("r.json");
    let stdout = run_ok(
        wnoffset_cli()
            .arg("check")
            .arg(&model)
            .arg(&prepared)
            .args(["--samples", "1000", "--json"])
            .arg(&json),
    );
    assert!(
        stdout.contains("prepared as `wnoffset offset` prepares it"),
        "{stdout}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(v["dihedral"]["edges"].as_u64().unwrap() > 500);
    assert_eq!(v["dihedral"]["max_deg"], 0.0);
    // An unrelated mesh is still refused, with the hint for other sigmas.
    let out = wnoffset_cli()
        .arg("check")
        .arg(require_data!("gallery/trimesh__groups.obj"))
        .arg(&prepared)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("wnoffset prepare INPUT --sigma S"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A plate 0.1 thick keeps its creases when offset outward by 0.08, loses
/// all of them inward by 0.08 (its two faces would pass each other), and
/// inward by 0.04 keeps its rims but not its corner edges, whose segments
/// are all within 0.04 of its top or bottom (they shorten to 0.02 there). A
/// unit cube keeps its creases either way.
#[test]
fn kept_creases_are_those_no_other_part_of_the_input_swallows() {
    let plate = box_mesh(DVec3::ZERO, DVec3::new(1.0, 1.0, 0.1), 4);
    let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
    let vertical = |mesh: &TriMesh, topo: &Topology, e: u32| {
        let [a, b] = topo.edge(e as usize);
        (mesh.positions[a as usize] - mesh.positions[b as usize]).z != 0.0
    };
    for (mesh, target, rims, corners) in [
        (&plate, 0.08, true, true),
        (&plate, -0.04, true, false),
        (&plate, -0.08, false, false),
        (&cube, 0.1, true, true),
        (&cube, -0.1, true, true),
    ] {
        let topo = Topology::new(mesh);
        let edges: Vec<u32> = wnoffset::mesh::feature_edges(mesh, &topo, 30.0);
        assert_eq!(edges.len(), 12 * 4);
        let kept = wnoffset::metrics::kept_creases(mesh, &topo, &edges, target);
        for (&e, k) in edges.iter().zip(kept) {
            let z = mesh == &plate && vertical(mesh, &topo, e);
            assert_eq!(
                k,
                if z { corners } else { rims },
                "target {target}, edge {e}"
            );
        }
    }
    // The report carries the deviation over the kept creases with a target only.
    let options = |target| MetricsOptions {
        target,
        hausdorff: HausdorffOptions {
            min_random: 100,
            ..HausdorffOptions::default()
        },
        ..MetricsOptions::default()
    };
    let with = compute_report(&plate, &plate, &options(Some(-0.08))).unwrap();
    let kept = with.dihedral.kept.unwrap();
    assert_eq!((kept.edges, kept.left_out), (0, 48));
    let without = compute_report(&plate, &plate, &options(None)).unwrap();
    assert!(without.dihedral.kept.is_none());

    // Squeezed faces: inward by 0.04 the plate's four corner edges go; the
    // faces touching them (no rings) are those with a vertex on a corner
    // line, one ring more takes their neighbours too.
    let topo = Topology::new(&plate);
    let edges: Vec<u32> = wnoffset::mesh::feature_edges(&plate, &topo, 30.0);
    let swallowed = wnoffset::metrics::swallowed_creases(&plate, &topo, &edges, -0.04);
    assert_eq!(swallowed.len(), 4 * 4);
    let on_corner_line = |p: DVec3| (p.x == 0.0 || p.x == 1.0) && (p.y == 0.0 || p.y == 1.0);
    let touching: Vec<bool> = (0..plate.num_faces())
        .map(|f| plate.triangle(f).iter().any(|&p| on_corner_line(p)))
        .collect();
    assert_eq!(
        wnoffset::metrics::faces_beside_swallowed(&topo, &swallowed, 0),
        touching
    );
    let ring = wnoffset::metrics::faces_beside_swallowed(&topo, &swallowed, 1);
    let count = |v: &[bool]| v.iter().filter(|x| **x).count();
    assert!(count(&ring) > count(&touching) && count(&ring) < plate.num_faces());
    assert!(ring.iter().zip(&touching).all(|(r, t)| *r || !*t));
    let u = compute_report(&plate, &plate, &options(Some(-0.04)))
        .unwrap()
        .unsqueezed_quality
        .unwrap();
    assert_eq!((u.squeezed_faces, u.rings), (count(&ring), 1));
    let brute = (0..plate.num_faces())
        .filter(|&f| !ring[f])
        .filter_map(|f| wnoffset::metrics::triangle_angles(&plate.triangle(f)))
        .flatten()
        .fold(f64::INFINITY, f64::min);
    assert!(
        (u.quality.min_angle_deg - brute).abs() < 1e-12,
        "{u:?} vs {brute}"
    );
    // Every crease swallowed: nothing is left to measure.
    let all = compute_report(&plate, &plate, &options(Some(-0.08)))
        .unwrap()
        .unsqueezed_quality
        .unwrap();
    assert_eq!(all.squeezed_faces, plate.num_faces());
    assert!(all.quality.min_angle_deg.is_nan());
    assert!(without.unsqueezed_quality.is_none());
}

/// An open surface: a plane `z = 0` (x in [-1, 0]) folding down at a
/// right-angled convex crease into a strip `x = 0` of height `w` with a free
/// lower border. Offset inward by 0.1, the two moved planes meet 0.1 below
/// the plane and 0.1 inside the strip; nothing else comes near that point,
/// but a strip lower than 0.1 ends before it, so the crease is swallowed.
/// Outward the miter lies outside both faces and the crease stays.
#[test]
fn a_crease_whose_face_ends_at_a_free_border_before_the_miter_is_swallowed() {
    let fold = |w: f64| {
        TriMesh::new(
            vec![
                v(-1.0, 0.0, 0.0),
                v(-1.0, 1.0, 0.0),
                v(0.0, 0.0, 0.0),
                v(0.0, 1.0, 0.0),
                v(0.0, 0.0, -w),
                v(0.0, 1.0, -w),
            ],
            vec![[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]],
        )
    };
    for (w, target, kept) in [
        (0.05, -0.1, false),
        (0.2, -0.1, true),
        (0.05, 0.1, true),
        (0.2, 0.1, true),
    ] {
        let mesh = fold(w);
        let topo = Topology::new(&mesh);
        let crease = topo.find_edge(2, 3).unwrap() as u32;
        assert_eq!(
            wnoffset::mesh::feature_edges(&mesh, &topo, 30.0),
            vec![crease]
        );
        assert_eq!(
            wnoffset::metrics::kept_creases(&mesh, &topo, &[crease], target),
            vec![kept],
            "strip {w}, target {target}"
        );
    }
}

/// A mesh of the quads `quads` (corners counter-clockwise about their
/// outward normal, integer coordinates in steps of `unit`), two triangles
/// each, corners shared by position.
fn quad_mesh(quads: &[[[i32; 3]; 4]], unit: f64) -> TriMesh {
    let mut positions = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut faces = Vec::new();
    for q in quads {
        let q = q.map(|p| {
            *index.entry(p).or_insert_with(|| {
                positions.push(unit * DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                (positions.len() - 1) as u32
            })
        });
        faces.push([q[0], q[1], q[2]]);
        faces.push([q[0], q[2], q[3]]);
    }
    TriMesh::new(positions, faces)
}

/// An open surface with a concave vertical corner: a top `z = 0` over
/// [-1, 1]^2 without its first quadrant, whose two walls `y = 0` (x in
/// [0, 1]) and `x = 0` (y in [0, 1]) run down to `z = -1` and meet at the
/// corner, grid spacing 0.1. Offset outward by 0.25, each wall's moved
/// sheet ends 0.25 from the corner where the other's begins, so the rim
/// edges near the corner are no creases of the offset; their miter points,
/// 0.25 above the top, stay clear of the other wall, so only the test
/// beside the miter point sees it (halfway to the wall's own offset of the
/// rim, 0.125 below: within 0.98 of 0.25 of the other wall for rims closer
/// than 0.21 to the corner). Inward the rims are kept and the corner line
/// loses its top 0.25 to the lowered top, as a box's corner edges do. Then
/// a counterbore's floor 0.09 wide, offset outward by 0.1: its moved floor
/// still reaches the hole's rim, though the floor's own offset of the rim
/// lies 0.09 from the counterbore's wall.
#[test]
fn a_rim_whose_wall_ends_at_a_concave_corner_before_it_is_swallowed() {
    let mut quads = Vec::new();
    for i in -10..10 {
        for j in -10..10 {
            if i < 0 || j < 0 {
                quads.push([[i, j, 0], [i + 1, j, 0], [i + 1, j + 1, 0], [i, j + 1, 0]]);
            }
        }
    }
    for a in 0..10 {
        for z in -10..0 {
            quads.push([[a, 0, z], [a, 0, z + 1], [a + 1, 0, z + 1], [a + 1, 0, z]]);
            quads.push([[0, a, z], [0, a + 1, z], [0, a + 1, z + 1], [0, a, z + 1]]);
        }
    }
    let mesh = quad_mesh(&quads, 0.1);
    let topo = Topology::new(&mesh);
    let edges = wnoffset::mesh::feature_edges(&mesh, &topo, 30.0);
    assert_eq!(edges.len(), 2 * 10 + 10, "two rims and the corner line");
    for target in [0.25, -0.25] {
        let kept = wnoffset::metrics::kept_creases(&mesh, &topo, &edges, target);
        for (&e, k) in edges.iter().zip(kept) {
            let [a, b] = topo.edge(e as usize);
            let mid = 0.5 * (mesh.positions[a as usize] + mesh.positions[b as usize]);
            let expected = if mid.z != 0.0 {
                target > 0.0 || mid.z < -0.245
            } else {
                target < 0.0 || mid.x.max(mid.y).hypot(0.125) >= 0.245
            };
            assert_eq!(k, expected, "target {target}, crease at {mid}");
        }
    }

    // The counterbore, extruded along y: the hole's wall x = 0 up to the
    // floor z = 0, the floor to x = 0.09, the counterbore's wall up from it.
    let profile = [
        [0, -30],
        [0, -20],
        [0, -10],
        [0, 0],
        [9, 0],
        [9, 10],
        [9, 20],
    ];
    let quads: Vec<_> = (0..10)
        .flat_map(|y| {
            profile.windows(2).map(move |s| {
                let ([px, pz], [qx, qz]) = (s[0], s[1]);
                [[px, y, pz], [qx, y, qz], [qx, y + 1, qz], [px, y + 1, pz]]
            })
        })
        .collect();
    let mesh = quad_mesh(&quads, 0.01);
    let topo = Topology::new(&mesh);
    let edges = wnoffset::mesh::feature_edges(&mesh, &topo, 30.0);
    assert_eq!(edges.len(), 2 * 10, "the rim and the floor's inner crease");
    let kept = wnoffset::metrics::kept_creases(&mesh, &topo, &edges, 0.1);
    assert!(kept.iter().all(|k| *k), "{kept:?}");
}
