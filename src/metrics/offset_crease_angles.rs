//! The dihedral angle that the exact offset has where the output puts each
//! crease (ours), the reference of the dihedral deviation "against the
//! offset".
//!
//! Why not the input's angle: an exact offset keeps a crease's angle only
//! where both faces beside it are planar. Where one is curved, the crease
//! moves to another place on it, with another normal. sh2's half-cylinder
//! ridges (radius 3) meet their plate at 90 degrees; offset outward by 2.07,
//! the plate rises by 2.07 and cuts the grown cylinder (radius 5.07) where its
//! normal is 66 degrees from the plate's, so the exact offset's crease is 66
//! degrees and an output that matches it shows a "deviation" of 24 degrees
//! against the input. Convex creases beside a curved face move the same way.
//!
//! The reference, per output face `f` beside the crease: the mean of the
//! input's face normals at the closest points of `f`'s own patch to seven
//! points spread over `f` (its centroid, three points towards its corners,
//! three towards its edge midpoints), among the faces on `f`'s side: those
//! whose normal is nearer `f`'s input normal than its neighbour's across the
//! crease. The patch alone does not tell the sides: a crease that ends inside
//! a smooth region (fandisk's) has one patch around both of them. In a
//! mitered offset's wedge the closest point is the crease or a corner itself,
//! which several faces share; of those, the face whose normal is nearest
//! `f`'s wins. The exact offset of a patch is parallel
//! to it, so this is the normal the offset surface has under `f`: exactly the
//! plane's for a planar patch, whatever `f` does, and the secant normal of
//! the offset surface under `f` for a curved one. The crease's reference
//! angle is the signed angle between the two faces' reference normals.
//! A crease that is rounded or tilted still shows: the patch under a tilted
//! face has the same normals as before. What the reference forgives is only
//! the curvature of the patch the face lies over; where the crease slid
//! along a curved patch is for the distance figures to show.

use super::error::{MetricsError, check_same_connectivity};
use super::signed_angle::{edge_frame, signed_angle_deg};
use crate::mesh::{Topology, TriMesh, segment_by_features};
use crate::spatial::SurfaceLocator;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Barycentric coordinates of the points of an output face whose closest
/// patch normals are averaged: the centroid, three towards the corners and
/// three towards the edge midpoints. Seven points, because a face beside a
/// crease often spans two or three facets of a coarse curved patch.
const FACE_SAMPLES: [[f64; 3]; 7] = [
    [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
    [0.6, 0.2, 0.2],
    [0.2, 0.6, 0.2],
    [0.2, 0.2, 0.6],
    [0.45, 0.45, 0.1],
    [0.1, 0.45, 0.45],
    [0.45, 0.1, 0.45],
];

/// Closest points within this share of the major axis of each other are a
/// tie: far above rounding (two faces' closest points on their shared edge
/// agree to 1e-15 of the coordinates), far below any distance that matters.
const TIE_SLACK: f64 = 1e-9;

/// For each of `edges` (interior edges of `topo`, the topology of `input`
/// and of `output`), the signed dihedral angle in degrees (the convention
/// of [`super::signed_dihedral_angle`], about the edge as it runs in
/// `input`) that the exact offset of `input` has where `output` puts the
/// crease (module doc). `patches` has one id per face (`input.patches`, or
/// [`segment_by_features`] when the input has none); a face without one
/// has no reference. `None` for a boundary edge, a degenerate face, or a
/// patch whose normals cancel.
///
/// Errors: the meshes do not share connectivity, or one is malformed.
pub fn offset_crease_angles(
    input: &TriMesh,
    output: &TriMesh,
    topo: &Topology,
    patches: &[u32],
    edges: &[u32],
) -> Result<Vec<Option<f64>>, MetricsError> {
    check_same_connectivity(input, output)?;
    // One locator per patch that borders a measured edge.
    let mut members: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for &e in edges {
        if let Some(faces) = topo.edge_faces(e as usize).get(..2) {
            for &f in faces {
                if let Some(&p) = patches.get(f as usize) {
                    members.entry(p).or_default();
                }
            }
        }
    }
    for (f, p) in patches.iter().enumerate() {
        if let Some(m) = members.get_mut(p) {
            m.push(f as u32);
        }
    }
    let locators: BTreeMap<u32, SurfaceLocator> = members
        .into_par_iter()
        .map(|(p, faces)| (p, SurfaceLocator::of_faces(input, &faces)))
        .collect();
    let slack = TIE_SLACK * input.major_axis();
    // The reference normal of output face `f` beside a crease whose other
    // face is `g`.
    let reference_normal = |f: usize, g: usize| -> Option<DVec3> {
        let locator = locators.get(patches.get(f)?)?;
        let (own, other) = (input.face_normal(f), input.face_normal(g));
        let on_own_side = |h: usize| {
            let n = input.face_normal(h);
            n.dot(own) >= n.dot(other)
        };
        let [a, b, c] = output.triangle(f);
        let sum: DVec3 = FACE_SAMPLES
            .iter()
            .filter_map(|w| {
                let q = w[0] * a + w[1] * b + w[2] * c;
                let nearest = locator.closest_where(q, on_own_side)?;
                // Ties (the closest point is an edge or a corner that several
                // faces share): the face nearest `f`'s own normal.
                let mut normal = input.face_normal(nearest.face);
                locator.for_each_within(q, nearest.distance + slack, |cp| {
                    let n = input.face_normal(cp.face);
                    if on_own_side(cp.face) && n.dot(own) > normal.dot(own) {
                        normal = n;
                    }
                });
                Some(normal)
            })
            .sum();
        let n = sum.normalize_or_zero();
        (n != DVec3::ZERO).then_some(n)
    };
    Ok(edges
        .par_iter()
        .map(|&e| {
            // About the input's edge: the moved planes of two planar faces meet
            // along it (parallel to `n_f x n_g`), wherever the output's edge turned.
            let (f, g, dir) = edge_frame(input, topo, e as usize)?;
            if f.max(g) >= output.num_faces() {
                return None;
            }
            signed_angle_deg(reference_normal(f, g)?, reference_normal(g, f)?, dir)
        })
        .collect())
}

/// The patch id of every face of `input` as the reference takes them: its
/// own patch ids, else the regions between feature edges at
/// `feature_angle_deg` (the feature edges the deviation measures).
pub fn reference_patches(input: &TriMesh, topo: &Topology, feature_angle_deg: f64) -> Vec<u32> {
    match &input.patches {
        Some(p) if p.len() == input.num_faces() => p.clone(),
        _ => segment_by_features(input, topo, feature_angle_deg),
    }
}
