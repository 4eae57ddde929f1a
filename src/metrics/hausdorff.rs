//! Two-sided Hausdorff distance between two meshes of any connectivity,
//! from point samples of each surface and exact point-to-surface distances.
//!
//! Sampling of a mesh (stated in the result): every vertex used by a face,
//! every face barycentre, and `ceil(area_f * density)` uniform random points
//! on each face `f`, with `density = min_random / total area`, so there are at
//! least `min_random` random points. The random points are a deterministic
//! function of the seed and the face index. A sampled one-sided distance
//! never exceeds the true one; the gap shrinks with the sample spacing
//! (about `1 / sqrt(density)`) times how fast the distance varies along the
//! surface.

use super::error::{MetricsError, check_mesh};
use crate::mesh::TriMesh;
use crate::spatial::SurfaceLocator;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// How densely the surfaces are sampled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HausdorffOptions {
    /// Least number of random surface points per mesh (besides vertices and
    /// barycentres). Default 100,000.
    pub min_random: usize,
    /// Seed of the random points. Default 1.
    pub seed: u64,
}

impl Default for HausdorffOptions {
    fn default() -> Self {
        Self {
            min_random: 100_000,
            seed: 1,
        }
    }
}

/// The samples taken on one surface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sampling {
    /// Vertices used by a face.
    pub vertices: usize,
    /// Face barycentres (faces with non-zero area).
    pub barycentres: usize,
    /// Uniform random points.
    pub random: usize,
    /// Random points per unit area (model units^-2).
    pub random_per_unit_area: f64,
    /// The requested least number of random points.
    pub min_random: usize,
    /// Seed of the random points.
    pub seed: u64,
}

/// Distances from the samples of one surface to the other surface (model units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OneSided {
    /// The samples.
    pub sampling: Sampling,
    /// Largest sample distance: the sampled one-sided Hausdorff distance.
    pub max: f64,
    /// Mean sample distance (samples unweighted).
    pub mean: f64,
    /// Root mean square sample distance.
    pub rms: f64,
    /// The sample where the maximum is reached.
    pub max_at: [f64; 3],
}

/// The two-sided Hausdorff distance of meshes `a` and `b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Hausdorff {
    /// `max(a_to_b.max, b_to_a.max)`, model units.
    pub distance: f64,
    /// Samples of `a` measured against the surface of `b`.
    pub a_to_b: OneSided,
    /// Samples of `b` measured against the surface of `a`.
    pub b_to_a: OneSided,
}

/// splitmix64: a tiny, well-mixed generator, enough for sample positions.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1).
fn unit(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Sample points of `mesh` as described in the module docs, with their description.
pub fn surface_samples(mesh: &TriMesh, options: &HausdorffOptions) -> (Vec<DVec3>, Sampling) {
    let mut used = vec![false; mesh.num_vertices()];
    for tri in &mesh.faces {
        for &v in tri {
            if let Some(u) = used.get_mut(v as usize) {
                *u = true;
            }
        }
    }
    let mut points: Vec<DVec3> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, u)| **u)
        .map(|(p, _)| *p)
        .collect();
    let vertices = points.len();
    let faces: Vec<usize> = (0..mesh.num_faces())
        .filter(|&f| {
            mesh.faces[f]
                .iter()
                .all(|&i| (i as usize) < mesh.num_vertices())
                && mesh.face_area(f) > 0.0
        })
        .collect();
    points.extend(faces.iter().map(|&f| mesh.face_centroid(f)));
    let barycentres = faces.len();
    let area: f64 = faces.iter().map(|&f| mesh.face_area(f)).sum();
    let density = if area > 0.0 {
        options.min_random as f64 / area
    } else {
        0.0
    };
    let random: Vec<DVec3> = faces
        .par_iter()
        .flat_map_iter(|&f| {
            let [a, b, c] = mesh.triangle(f);
            let n = (mesh.face_area(f) * density).ceil() as usize;
            let mut state = options.seed ^ (f as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
            (0..n).map(move |_| {
                // Uniform on the triangle: sqrt of one uniform, linear in the other.
                let r1 = unit(&mut state).sqrt();
                let r2 = unit(&mut state);
                a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2)
            })
        })
        .collect();
    let sampling = Sampling {
        vertices,
        barycentres,
        random: random.len(),
        random_per_unit_area: density,
        min_random: options.min_random,
        seed: options.seed,
    };
    points.extend(random);
    (points, sampling)
}

/// Distances from the samples of `from` to the surface of `to`.
fn one_sided(from: &TriMesh, to: &SurfaceLocator, options: &HausdorffOptions) -> OneSided {
    let (points, sampling) = surface_samples(from, options);
    let d: Vec<f64> = points
        .par_iter()
        .map(|&p| to.closest(p).map_or(f64::INFINITY, |c| c.distance))
        .collect();
    let (imax, max) =
        d.iter().copied().enumerate().fold(
            (0, 0.0f64),
            |(i, m), (j, x)| if x > m { (j, x) } else { (i, m) },
        );
    let n = d.len().max(1) as f64;
    OneSided {
        sampling,
        max,
        mean: d.iter().sum::<f64>() / n,
        rms: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
        max_at: points.get(imax).map_or([f64::NAN; 3], |p| p.to_array()),
    }
}

/// Two-sided sampled Hausdorff distance between `a` and `b` (model units).
///
/// Errors: a mesh with bad indices or coordinates, or without faces.
pub fn hausdorff(
    a: &TriMesh,
    b: &TriMesh,
    options: &HausdorffOptions,
) -> Result<Hausdorff, MetricsError> {
    check_mesh(a)?;
    check_mesh(b)?;
    if a.faces.is_empty() || b.faces.is_empty() {
        return Err(MetricsError::EmptyMesh);
    }
    let (la, lb) = (SurfaceLocator::new(a), SurfaceLocator::new(b));
    let a_to_b = one_sided(a, &lb, options);
    let b_to_a = one_sided(b, &la, options);
    Ok(Hausdorff {
        distance: a_to_b.max.max(b_to_a.max),
        a_to_b,
        b_to_a,
    })
}
