//! The spatial queries against brute force: closest points on a mesh,
//! ray casts, sphere queries and projection onto triangles and segments,
//! each on procedural shapes with an explicit tolerance.

use glam::DVec3;
use wnoffset::mesh::{TriMesh, box_mesh, icosphere};
use wnoffset::spatial::{
    RayCaster, SegmentProjector, SurfaceLocator, TriangleProjector, closest_point_on_triangle,
    point_triangle_distance, ray_triangle,
};

#[test]
fn surface_locator_matches_brute_force() {
    let mesh = icosphere(3, 1.0);
    let loc = SurfaceLocator::new(&mesh);
    for i in 0..200 {
        let t = i as f64;
        let q = DVec3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin()) * 1.5;
        let brute = (0..mesh.num_faces())
            .map(|f| point_triangle_distance(q, &mesh.triangle(f)))
            .fold(f64::INFINITY, f64::min);
        let got = loc.closest(q).map(|c| c.distance).unwrap_or(f64::NAN);
        assert!((got - brute).abs() < 1e-12, "{got} vs {brute}");
        let c = loc.closest(q).unwrap();
        assert!((point_triangle_distance(q, &mesh.triangle(c.face)) - brute).abs() < 1e-12);
    }
    // A subset answers from its own faces only, named as in the mesh.
    let upper: Vec<u32> = (0..mesh.num_faces() as u32)
        .filter(|&f| mesh.triangle(f as usize).iter().all(|p| p.z > 0.0))
        .collect();
    let sub = SurfaceLocator::of_faces(&mesh, &upper);
    let q = DVec3::new(0.1, 0.2, -1.5);
    let brute = upper
        .iter()
        .map(|&f| point_triangle_distance(q, &mesh.triangle(f as usize)))
        .fold(f64::INFINITY, f64::min);
    let c = sub.closest(q).unwrap();
    assert!((c.distance - brute).abs() < 1e-12 && upper.contains(&(c.face as u32)));
    // Off a box's edge, the filter picks the side.
    let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 2);
    let loc = SurfaceLocator::new(&cube);
    let q = DVec3::new(1.5, 0.3, 1.5);
    let nearest = loc.closest(q).unwrap();
    for axis in [DVec3::X, DVec3::Z] {
        let c = loc
            .closest_where(q, |f| cube.face_normal(f).dot(axis) > 0.99)
            .unwrap();
        assert!((c.distance - nearest.distance).abs() < 1e-12);
        assert!(cube.face_normal(c.face).dot(axis) > 0.99);
    }
    assert!(loc.closest_where(q, |_| false).is_none());
    // Within a radius: every face of both sides touching the edge.
    let mut near = Vec::new();
    loc.for_each_within(q, nearest.distance + 1e-12, |c| near.push(c.face));
    let brute: Vec<usize> = (0..cube.num_faces())
        .filter(|&f| point_triangle_distance(q, &cube.triangle(f)) <= nearest.distance + 1e-12)
        .collect();
    near.sort_unstable();
    assert_eq!(near, brute);
    assert!(brute.len() >= 2);
    assert!(
        SurfaceLocator::new(&TriMesh::default())
            .closest(DVec3::ZERO)
            .is_none()
    );
}

/// The nearest hit over all triangles (smallest face index on ties).
fn brute(mesh: &TriMesh, o: DVec3, d: DVec3) -> Option<(f64, usize)> {
    (0..mesh.num_faces())
        .filter_map(|f| ray_triangle(o, d, &mesh.triangle(f)).map(|t| (t, f)))
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
}

fn rays(n: usize) -> impl Iterator<Item = (DVec3, DVec3)> {
    (0..n).map(|i| {
        let t = i as f64;
        let o = DVec3::new((t * 0.37).sin(), (t * 0.71).cos(), (t * 0.13).sin()) * 2.5;
        // Aim near the centre, some rays off to the side so they miss.
        let aim = DVec3::new((t * 0.9).cos(), (t * 1.3).sin(), (t * 0.4).cos()) * 0.9;
        (o, aim - o)
    })
}

#[test]
fn cast_matches_brute_force() {
    for mesh in [
        icosphere(3, 1.0),
        box_mesh(DVec3::splat(-0.7), DVec3::new(0.7, 0.5, 0.3), 4),
    ] {
        let caster = RayCaster::new(&mesh);
        let (mut hits, mut misses) = (0, 0);
        for (o, d) in rays(300) {
            let want = brute(&mesh, o, d);
            let got = caster.cast(o, d);
            match (want, got) {
                (None, None) => misses += 1,
                (Some((t, f)), Some(h)) => {
                    hits += 1;
                    assert!((h.t - t).abs() <= 1e-12 * t.max(1.0), "{} vs {t}", h.t);
                    // Ties (a ray through a shared edge) may pick either face.
                    let tf = ray_triangle(o, d, &mesh.triangle(h.face));
                    assert!(
                        tf.is_some_and(|x| (x - t).abs() <= 1e-12),
                        "face {} vs {f}",
                        h.face
                    );
                    assert!((h.point - (o + t * d)).length() < 1e-12);
                }
                (w, g) => panic!("brute force {w:?}, BVH {g:?}"),
            }
        }
        assert!(hits > 50 && misses > 10, "hits {hits}, misses {misses}");
    }
}

#[test]
fn cast_from_inside_and_degenerate_rays() {
    let mesh = icosphere(2, 1.0);
    let caster = RayCaster::new(&mesh);
    // From the centre every direction hits the sphere near distance 1.
    let h = caster
        .cast(DVec3::ZERO, DVec3::new(0.3, -0.2, 0.9))
        .unwrap();
    assert!((h.point.length() - 1.0).abs() < 0.05);
    // Pointing away from the mesh: no hit behind the origin.
    assert!(caster.cast(DVec3::new(0.0, 0.0, 3.0), DVec3::Z).is_none());
    assert!(caster.cast(DVec3::ZERO, DVec3::ZERO).is_none());
    assert!(
        caster
            .cast(DVec3::ZERO, DVec3::new(f64::NAN, 0.0, 1.0))
            .is_none()
    );
    // Axis-parallel rays (zero direction components) through the box.
    let cube = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 2);
    let c = RayCaster::new(&cube);
    let h = c.cast(DVec3::new(0.3, 0.2, 5.0), -DVec3::Z).unwrap();
    assert!((h.t - 4.0).abs() < 1e-12);
    assert!(
        RayCaster::new(&TriMesh::default())
            .cast(DVec3::ZERO, DVec3::X)
            .is_none()
    );
}

#[test]
fn faces_within_matches_brute_force() {
    let mesh = icosphere(3, 1.0);
    let caster = RayCaster::new(&mesh);
    for i in 0..40 {
        let t = i as f64;
        let c = DVec3::new((t * 0.7).sin(), (t * 0.3).cos(), (t * 1.1).sin()) * 1.1;
        let r = 0.05 + 0.02 * (i % 10) as f64;
        let want: Vec<usize> = (0..mesh.num_faces())
            .filter(|&f| point_triangle_distance(c, &mesh.triangle(f)) <= r)
            .collect();
        assert_eq!(caster.faces_within(c, r), want, "centre {c}, radius {r}");
    }
    assert!(caster.faces_within(DVec3::ZERO, 0.5).is_empty());
    assert!(caster.faces_within(DVec3::ZERO, f64::NAN).is_empty());
}

#[test]
fn nearest_matches_brute_force() {
    let tris: Vec<[DVec3; 3]> = (0..300)
        .map(|i| {
            let c = DVec3::new(
                (i as f64 * 0.37).sin(),
                (i as f64 * 0.11).cos(),
                (i as f64 * 0.05).sin(),
            );
            [
                c,
                c + DVec3::new(0.05, 0.0, 0.01),
                c + DVec3::new(0.0, 0.04, 0.02),
            ]
        })
        .collect();
    let proj = TriangleProjector::new(tris.clone());
    let mut stack = Vec::new();
    for k in 0..50 {
        let p = DVec3::new((k as f64).sin(), (k as f64 * 0.7).cos(), 0.3);
        let brute = tris
            .iter()
            .map(|t| closest_point_on_triangle(p, t).distance(p))
            .fold(f64::INFINITY, f64::min);
        assert!((proj.distance(p, &mut stack) - brute).abs() < 1e-12);
    }
}

#[test]
fn segment_projection() {
    let proj = SegmentProjector::new(vec![
        [DVec3::ZERO, DVec3::X],
        [DVec3::X, DVec3::new(1.0, 1.0, 0.0)],
    ]);
    let mut stack = Vec::new();
    let (i, q) = proj
        .closest(DVec3::new(0.5, -0.2, 0.0), &mut stack)
        .unwrap();
    assert_eq!(i, 0);
    assert!(q.distance(DVec3::new(0.5, 0.0, 0.0)) < 1e-15);
    assert!((proj.distance(DVec3::new(1.5, 0.5, 0.0), &mut stack) - 0.5).abs() < 1e-15);
}
