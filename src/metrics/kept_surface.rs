//! Where the exact offset keeps the input's surface (ours): the vertices
//! whose offset point along their normal lies on the exact offset.
//!
//! An input point `p` with unit normal `n` goes to `q = p + t n` in the
//! exact offset by `t` only where the ball of radius `|t|` about `q` touches
//! the input at `p` alone, i.e. no other part of the input comes closer to
//! `q` than `|t|` (the medial-axis test). A wall thinner than `2|t|` offset
//! inward, a groove narrower than `2|t|` offset outward and the band within
//! `|t|` of a crease that the offset moves past fail it: the exact offset
//! has no surface there for the vertex, and a mesh that keeps its
//! connectivity has to park it elsewhere (squeezed against a neighbouring
//! sheet, or held back by the untangle guard where the squeeze would
//! cross). Why measure it: a row's smooth distance over the vertices that
//! pass says whether the offset reached the target wherever the exact
//! offset had surface for it; the vertices that fail say how much of the
//! input the offset had to fold away. The same test on a crease's miter
//! point is [`super::kept_creases`].

use super::kept_creases::KEPT_CREASE_TOLERANCE;
use crate::mesh::TriMesh;
use crate::spatial::SurfaceLocator;
use glam::DVec3;
use rayon::prelude::*;

/// Per vertex of `input`: whether its offset point `p + target n` (`n` its
/// area-weighted unit normal, `target` in model units, signed: > 0 along the
/// normals) is no closer than `(1 - KEPT_CREASE_TOLERANCE) |target|` to
/// `input`. Why the tolerance: on a tessellated curved face the vertex
/// normal is not quite the surface's, and the neighbouring chords come a few
/// tenths of a percent of `|target|` closer than the surface would. A vertex
/// without a normal (no faces, or faces that cancel) and a zero or
/// non-finite `target` count as not kept.
pub fn kept_vertices(input: &TriMesh, target: f64) -> Vec<bool> {
    kept_vertices_with(input, &SurfaceLocator::new(input), target)
}

/// [`kept_vertices`] with `locator`, built over `input`, reused.
pub(crate) fn kept_vertices_with(
    input: &TriMesh,
    locator: &SurfaceLocator,
    target: f64,
) -> Vec<bool> {
    input
        .vertex_normals()
        .par_iter()
        .zip(&input.positions)
        .map(|(&normal, &p)| is_kept(locator, p, normal, target))
        .collect()
}

/// The test of [`kept_vertices`] for one vertex at `p` with unit normal
/// `normal` (`None`: it has none), against the input `locator` serves.
pub(crate) fn is_kept(
    locator: &SurfaceLocator,
    p: DVec3,
    normal: Option<DVec3>,
    target: f64,
) -> bool {
    if target == 0.0 || !target.is_finite() {
        return false;
    }
    let reach = (1.0 - KEPT_CREASE_TOLERANCE) * target.abs();
    normal.is_some_and(|n| {
        locator
            .closest(p + n * target)
            .is_some_and(|c| c.distance >= reach)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{box_mesh, icosphere};
    use glam::DVec3;

    #[test]
    fn a_sphere_keeps_every_vertex_until_the_offset_reaches_its_centre() {
        let sphere = icosphere(3, 1.0);
        for t in [0.3, -0.3, -0.9, 2.0] {
            assert!(kept_vertices(&sphere, t).iter().all(|k| *k), "t = {t}");
        }
        // Past the centre the offset point is closer to the far side.
        assert!(kept_vertices(&sphere, -1.2).iter().all(|k| !*k));
        assert!(kept_vertices(&sphere, 0.0).iter().all(|k| !*k));
    }

    #[test]
    fn a_thin_slab_offset_inward_keeps_none_of_its_big_faces() {
        // 4 x 4 x 0.2: inward by 0.15 every offset point is 0.05 from the
        // other side; outward by 0.15 only the band within 0.15 of the
        // slab's (concave from outside: none) creases could fail, and none do.
        let slab = box_mesh(DVec3::new(-2.0, -2.0, -0.1), DVec3::new(2.0, 2.0, 0.1), 8);
        let normals = slab.vertex_normals();
        let big_face = |v: usize| {
            normals[v].is_some_and(|n| n.z.abs() > 0.999)
                && slab.positions[v].x.abs() < 1.9
                && slab.positions[v].y.abs() < 1.9
        };
        let inward = kept_vertices(&slab, -0.15);
        let outward = kept_vertices(&slab, 0.15);
        let interior: Vec<usize> = (0..slab.num_vertices()).filter(|&v| big_face(v)).collect();
        assert!(interior.len() > 50, "{} interior vertices", interior.len());
        assert!(interior.iter().all(|&v| !inward[v]));
        assert!(interior.iter().all(|&v| outward[v]));
        // Inward by 0.05 the slab keeps them (0.1 left to the other side).
        let shallow = kept_vertices(&slab, -0.05);
        assert!(interior.iter().all(|&v| shallow[v]));
    }

    #[test]
    fn inward_the_band_beside_a_convex_crease_is_not_kept() {
        // A cube of side 2 offset inward by 0.3: a vertex on a face keeps
        // its offset point exactly where it lies at least 0.3 from the
        // face's edges (the eroded cube's face is 0.3 smaller each side).
        let cube = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 10);
        let kept = kept_vertices(&cube, -0.3);
        let normals = cube.vertex_normals();
        let mut checked = 0;
        for (v, p) in cube.positions.iter().enumerate() {
            let Some(n) = normals[v] else { continue };
            if n.abs().max_element() < 0.999 {
                continue;
            }
            // Distance from the face's border: 1 minus the largest
            // in-plane coordinate.
            let in_plane = (p.abs() - p.abs() * n.abs()).max_element();
            let to_border = 1.0 - in_plane;
            if (to_border - 0.3).abs() < 0.05 {
                continue;
            }
            assert_eq!(kept[v], to_border > 0.3, "vertex {v} at {p}");
            checked += 1;
        }
        assert!(checked > 300, "{checked} face vertices");
    }
}
