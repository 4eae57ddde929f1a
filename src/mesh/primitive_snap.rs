//! Exact primitives under a CAD tessellation: a B-rep face's tessellation has
//! its *vertices* on the true plane, sphere, cylinder or cone, while its
//! triangles are chords (NH-Rep 00007974_5's holes of radius 0.5 have chords
//! spanning 90 to 120 degrees, whose midpoints lie 0.25 to 0.35 from the
//! axis). Vertices added by remeshing are put on the primitive instead of on
//! the chords, so a prepared hole keeps its radius and the offset can keep it
//! a cylinder.
//!
//! A primitive is trusted only when the input vertices pin it down: they lie
//! on it to within the tolerance, and they are spread enough that no other
//! surface of the same kind fits them too (four rulings of a cylinder, not
//! two; three when they span a wide arc, see [`MIN_WIDE_ARC_DEGREES`]).

use glam::DVec3;

use super::TriMesh;
use super::patches::patch_samples;
use super::quadric_fit::{Shape, fit_cone, fit_cylinder, fit_plane, fit_sphere};

/// Most rounds of alternating projection onto the surfaces that meet at a
/// feature curve; transversal surfaces converge in two or three, tangent
/// ones (a fillet's edge) slowly, and those keep their input position.
const MAX_ROUNDS: usize = 32;

/// Distinct samples (rulings of a cylinder or cone) needed beyond the
/// three that determine a circle: one more to confirm it.
const MIN_DISTINCT: usize = 4;

/// Three rulings of a cylinder are enough when they span at least this arc
/// (degrees). Three points always lie on a circle, so a fourth ruling is what
/// tells a cylinder from two planes meeting at a fold; but the fold between
/// the two chords of three rulings is half their arc, and a B-rep face folded
/// by 45 degrees or more is no pair of planes. NH-Rep 00007974_5's groove
/// (patch 22, radius 0.5) spans 283 degrees with three rulings: its two
/// chords cut 24% of its area off and fold by 142 degrees inside the patch,
/// where no feature line can keep them. A mesh segmented by feature angle
/// never has such a patch: a fold of 45 degrees is a feature edge there.
pub const MIN_WIDE_ARC_DEGREES: f64 = 90.0;

/// The plane, sphere, cylinder or cone on which every vertex of the faces
/// `faces` of `mesh` lies, if there is exactly one.
///
/// - `faces`, `vertices`: one patch (one B-rep face) as
///   [`patch_members`](super::patches::patch_members) lists it: its face
///   indices and their vertices, each once.
/// - `tolerance`: largest RMS distance (model units) of the vertices to the
///   surface; the largest single distance may be ten times that.
///
/// Returns `None` for free-form patches, for general quadrics, and when the
/// vertices do not determine the surface (a cylinder strip whose vertices lie
/// on two rulings fits cylinders of any radius). Of several kinds through the
/// vertices (the end circles of a cylinder also lie on a sphere) it takes the
/// one the face centroids are nearest to, since the faces are its chords.
pub fn exact_primitive(
    mesh: &TriMesh,
    faces: &[u32],
    vertices: &[u32],
    tolerance: f64,
) -> Option<Shape> {
    if tolerance <= 0.0 || faces.is_empty() {
        return None;
    }
    let samples = patch_samples(mesh, faces, vertices);
    let points = &samples.points;
    let exact = |shape: &Shape| {
        let mut sum = 0.0;
        for p in points {
            let d = shape.distance(*p);
            // A NaN distance fails too.
            if d.is_nan() || d > 10.0 * tolerance {
                return false;
            }
            sum += d * d;
        }
        sum <= tolerance * tolerance * points.len() as f64
    };
    // Vertices at both ends of a cylinder also lie on a sphere; the faces
    // tell them apart: chords of the true surface stay close to it.
    let sag = |shape: &Shape| {
        samples
            .centroids
            .iter()
            .map(|c| shape.distance(*c).powi(2))
            .sum::<f64>()
    };
    [
        fit_plane(points),
        fit_sphere(points),
        fit_cylinder(points, &samples.normals),
        fit_cone(points, &samples.normals, &samples.centroids),
    ]
    .into_iter()
    .flatten()
    .map(|fit| fit.shape)
    .filter(exact)
    .min_by(|a, b| sag(a).total_cmp(&sag(b)))
    // The best kind decides, even when its vertices leave it undetermined:
    // a sphere through a three-ruling cylinder strip is the wrong surface.
    .filter(|shape| determined(shape, points, tolerance))
}

/// Whether `points` (on `shape`) leave no other surface of its kind through them.
fn determined(shape: &Shape, points: &[DVec3], tolerance: f64) -> bool {
    // Coplanar points lie on a whole family of spheres and cones.
    let spread = 100.0 * tolerance;
    let not_flat = || fit_plane(points).is_some_and(|f| f.rms > spread);
    match *shape {
        Shape::Plane { .. } => true,
        Shape::Sphere { .. } => not_flat(),
        Shape::Cylinder { point, axis, .. } => {
            // Points along one ruling share their cross-section position.
            let radial = |p: &DVec3| {
                let u = *p - point;
                u - axis * u.dot(axis)
            };
            let rulings = distinct(points.iter().map(radial), spread);
            rulings >= MIN_DISTINCT
                || (rulings == MIN_DISTINCT - 1
                    && arc_span(points.iter().map(radial), axis)
                        >= MIN_WIDE_ARC_DEGREES.to_radians())
        }
        Shape::Cone { apex, axis, .. } => {
            // Points along one ruling share their direction from the apex.
            let directions = points.iter().filter_map(|p| {
                let u = *p - apex;
                (u - axis * u.dot(axis)).try_normalize()
            });
            not_flat() && distinct(directions, 1e-3) >= MIN_DISTINCT
        }
        Shape::Quadric(_) => false,
    }
}

/// The arc (radians) that the radial vectors `radial` (perpendicular to the
/// unit `axis`) cover around it: a full turn less the widest gap between
/// consecutive directions.
fn arc_span(radial: impl Iterator<Item = DVec3>, axis: DVec3) -> f64 {
    let u = axis.any_orthonormal_vector();
    let w = axis.cross(u);
    let mut angles: Vec<f64> = radial
        .filter(|r| r.length_squared() > 0.0)
        .map(|r| r.dot(w).atan2(r.dot(u)))
        .collect();
    if angles.len() < 2 {
        return 0.0;
    }
    angles.sort_by(f64::total_cmp);
    let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
    let widest = angles.windows(2).map(|p| p[1] - p[0]).fold(wrap, f64::max);
    std::f64::consts::TAU - widest
}

/// How many of `items` are farther than `spread` from every earlier distinct
/// one, counting no further than [`MIN_DISTINCT`].
fn distinct(items: impl Iterator<Item = DVec3>, spread: f64) -> usize {
    let mut seen: Vec<DVec3> = Vec::with_capacity(MIN_DISTINCT);
    for x in items {
        if seen.iter().all(|s| s.distance(x) > spread) {
            seen.push(x);
            if seen.len() == MIN_DISTINCT {
                break;
            }
        }
    }
    seen.len()
}

/// The point nearest to `p` that lies on every surface of `shapes` (where a
/// feature curve is the intersection of its patches' primitives), found by
/// alternating projection; `None` when the rounds do not bring it within
/// `tolerance` of all of them (tangent surfaces, or no common point nearby).
pub fn project_onto_all(shapes: &[Shape], p: DVec3, tolerance: f64) -> Option<DVec3> {
    let (first, rest) = shapes.split_first()?;
    let mut q = first.closest_point(p)?;
    if rest.is_empty() {
        return Some(q);
    }
    for _ in 0..MAX_ROUNDS {
        let start = q;
        for s in shapes {
            q = s.closest_point(q)?;
        }
        if start.distance(q) <= 1e-3 * tolerance {
            break;
        }
    }
    shapes
        .iter()
        .all(|s| s.distance(q) <= tolerance)
        .then_some(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::patches::patch_members;

    /// A cylinder of radius `r` about the x axis, length 4, as a strip of
    /// `n` rulings over the angles `[0, span]` (a full turn when `span` is 2 pi).
    fn cylinder_strip(r: f64, n: usize, span: f64) -> TriMesh {
        let closed = (span - std::f64::consts::TAU).abs() < 1e-12;
        let cols = if closed { n } else { n + 1 };
        let mut positions = Vec::new();
        for i in 0..cols {
            let t = span * i as f64 / n as f64;
            for x in [0.0, 4.0] {
                positions.push(DVec3::new(x, r * t.cos(), r * t.sin()));
            }
        }
        let mut faces = Vec::new();
        for i in 0..n {
            let j = (i + 1) % cols;
            let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * j, 2 * j + 1);
            faces.push([a as u32, c as u32, b as u32]);
            faces.push([b as u32, c as u32, d as u32]);
        }
        TriMesh::new(positions, faces)
    }

    /// `mesh` as one patch.
    fn primitive(mesh: &TriMesh, tolerance: f64) -> Option<Shape> {
        let members = patch_members(mesh, &vec![0; mesh.faces.len()]);
        let (faces, vertices) = &members[&0];
        exact_primitive(mesh, faces, vertices, tolerance)
    }

    #[test]
    fn a_coarse_hole_is_found_as_its_true_cylinder() {
        // Five segments: the chord midpoints sit at 0.81 of the radius.
        let mesh = cylinder_strip(0.5, 5, std::f64::consts::TAU);
        let shape = primitive(&mesh, 1e-9).unwrap();
        let Shape::Cylinder { radius, axis, .. } = shape else {
            panic!("{shape:?}")
        };
        assert!((radius - 0.5).abs() < 1e-9, "{radius}");
        assert!(axis.cross(DVec3::X).length() < 1e-9, "{axis}");
        // A chord midpoint goes out to the radius, along its own direction.
        let mid = 0.5 * (mesh.positions[0] + mesh.positions[2]);
        let q = shape.closest_point(mid).unwrap();
        assert!((q.y.hypot(q.z) - 0.5).abs() < 1e-9, "{q}");
        assert!((q.x - mid.x).abs() < 1e-12);
        assert!(q.normalize().dot(mid.normalize()) > 1.0 - 1e-12);
    }

    #[test]
    fn vertices_on_too_few_rulings_or_off_the_surface_give_no_primitive() {
        // Two rulings (one face wide) fit cylinders of any radius, and the
        // plane of the faces, which is the one to keep.
        let strip = cylinder_strip(0.5, 1, 0.5);
        assert!(matches!(primitive(&strip, 1e-9), Some(Shape::Plane { .. })));
        // Three rulings lie on one circle, but over 57 degrees nothing
        // confirms it (the chords fold by 29 degrees) ...
        let strip = cylinder_strip(0.5, 2, 1.0);
        assert_eq!(primitive(&strip, 1e-9), None);
        // ... while two chords over 270 degrees fold by 135 inside one face.
        let groove = cylinder_strip(0.5, 2, 1.5 * std::f64::consts::PI);
        let Some(Shape::Cylinder { radius, .. }) = primitive(&groove, 1e-9) else {
            panic!("{:?}", primitive(&groove, 1e-9))
        };
        assert!((radius - 0.5).abs() < 1e-9, "{radius}");
        // Just below the bound it stays unconfirmed.
        let narrow = cylinder_strip(0.5, 2, 0.99 * MIN_WIDE_ARC_DEGREES.to_radians());
        assert_eq!(primitive(&narrow, 1e-9), None);
        // Four do.
        let strip = cylinder_strip(0.5, 3, 1.5);
        assert!(matches!(
            primitive(&strip, 1e-9),
            Some(Shape::Cylinder { .. })
        ));
        // A vertex 1e-6 off the surface is beyond a 1e-9 tolerance.
        let mut bent = cylinder_strip(0.5, 8, std::f64::consts::TAU);
        bent.positions[3] *= 1.0 + 2e-6;
        assert_eq!(primitive(&bent, 1e-9), None);
        assert!(primitive(&bent, 1e-5).is_some());
    }

    #[test]
    fn a_point_near_a_plane_and_a_cylinder_goes_to_their_circle() {
        let plane = Shape::Plane {
            normal: DVec3::X,
            offset: 1.0,
        };
        let cylinder = Shape::Cylinder {
            point: DVec3::ZERO,
            axis: DVec3::X,
            radius: 0.5,
        };
        let q = project_onto_all(&[plane, cylinder], DVec3::new(1.1, 0.3, 0.2), 1e-9).unwrap();
        assert!((q.x - 1.0).abs() < 1e-12, "{q}");
        assert!((q.y.hypot(q.z) - 0.5).abs() < 1e-12, "{q}");
        // Parallel planes have no common point.
        let other = Shape::Plane {
            normal: DVec3::X,
            offset: 2.0,
        };
        assert_eq!(project_onto_all(&[plane, other], DVec3::ZERO, 1e-9), None);
    }
}
