//! Element quality: the smallest triangle angle, and faces whose normal
//! turned against the normal of the same face in the input.

use super::error::{MetricsError, check_mesh, check_same_connectivity};
use super::stats::percentile_sorted;
use crate::mesh::TriMesh;
use glam::DVec3;
use serde::Serialize;

/// Triangle angles of a mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AngleQuality {
    /// Smallest interior angle over all non-degenerate faces, degrees
    /// (NaN when there is none).
    pub min_angle_deg: f64,
    /// The face with the smallest angle.
    pub min_angle_face: Option<u32>,
    /// 5th percentile of the per-face smallest angle, degrees.
    pub p05_min_angle_deg: f64,
    /// Largest interior angle, degrees (near 180 = a sliver).
    pub max_angle_deg: f64,
    /// Faces with zero area (their angles are undefined and not counted).
    pub degenerate_faces: usize,
}

/// The three interior angles of a triangle, degrees; `None` when a side has zero length.
pub fn triangle_angles(t: &[DVec3; 3]) -> Option<[f64; 3]> {
    let angle = |p: DVec3, q: DVec3, r: DVec3| {
        let (u, v) = (q - p, r - p);
        // atan2 keeps small angles accurate, where acos of a cosine near 1 does not.
        u.cross(v).length().atan2(u.dot(v)).to_degrees()
    };
    let sides = [t[1] - t[0], t[2] - t[1], t[0] - t[2]];
    if sides.iter().any(|s| s.length_squared() == 0.0) {
        return None;
    }
    Some([
        angle(t[0], t[1], t[2]),
        angle(t[1], t[2], t[0]),
        angle(t[2], t[0], t[1]),
    ])
}

/// Angle statistics of `mesh`. Errors: bad indices or coordinates.
pub fn angle_quality(mesh: &TriMesh) -> Result<AngleQuality, MetricsError> {
    angle_quality_where(mesh, |_| true)
}

/// Angle statistics of the faces `f` of `mesh` for which `keep(f)` holds.
/// Errors: bad indices or coordinates.
pub fn angle_quality_where(
    mesh: &TriMesh,
    keep: impl Fn(usize) -> bool,
) -> Result<AngleQuality, MetricsError> {
    check_mesh(mesh)?;
    let mut min_per_face = Vec::with_capacity(mesh.num_faces());
    let (mut min, mut min_face, mut max, mut degenerate) = (f64::INFINITY, None, 0.0f64, 0);
    for f in (0..mesh.num_faces()).filter(|&f| keep(f)) {
        let t = mesh.triangle(f);
        match triangle_angles(&t) {
            Some(a) if mesh.face_cross(f).length_squared() > 0.0 => {
                let lo = a[0].min(a[1]).min(a[2]);
                if lo < min {
                    min = lo;
                    min_face = Some(f as u32);
                }
                max = max.max(a[0].max(a[1]).max(a[2]));
                min_per_face.push(lo);
            }
            _ => degenerate += 1,
        }
    }
    min_per_face.sort_unstable_by(f64::total_cmp);
    Ok(AngleQuality {
        min_angle_deg: if min.is_finite() { min } else { f64::NAN },
        min_angle_face: min_face,
        p05_min_angle_deg: percentile_sorted(&min_per_face, 5.0),
        max_angle_deg: if min_per_face.is_empty() {
            f64::NAN
        } else {
            max
        },
        degenerate_faces: degenerate,
    })
}

/// Faces of the output whose normal points against the input's normal of the same face.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlippedFaces {
    /// Number of flipped faces (`n_out . n_in < 0`).
    pub count: usize,
    /// Faces degenerate in either mesh (no normal to compare), not counted as flipped.
    pub degenerate: usize,
    /// The flipped faces, ascending.
    pub faces: Vec<u32>,
}

/// Faces `f` with `n_out(f) . n_in(f) < 0`. Errors: the meshes do not share connectivity.
pub fn flipped_faces(input: &TriMesh, output: &TriMesh) -> Result<FlippedFaces, MetricsError> {
    check_same_connectivity(input, output)?;
    let mut faces = Vec::new();
    let mut degenerate = 0;
    for f in 0..input.num_faces() {
        let (a, b) = (input.face_cross(f), output.face_cross(f));
        if a.length_squared() == 0.0 || b.length_squared() == 0.0 {
            degenerate += 1;
        } else if a.dot(b) < 0.0 {
            faces.push(f as u32);
        }
    }
    Ok(FlippedFaces {
        count: faces.len(),
        degenerate,
        faces,
    })
}
