//! Self-intersections of a mesh: every pair of faces that touch or cross,
//! found with a BVH over face boxes and decided by exact predicates.
//!
//! Non-adjacent pairs count when the closed triangles share any point.
//! Adjacent pairs (sharing a vertex or an edge by index) count only when
//! they meet beyond what they share: a fold flat onto each other across the
//! shared edge, or a face crossing its neighbour around the shared vertex.
//! Faces whose corners coincide by index (duplicates) count as overlapping.
//!
//! Each pair is also classified as *crossing* (an edge of one face passes
//! strictly through the interior of the other) or only *touching* (vertex or
//! edge contact, coplanar overlap). Parts of an assembly that rest on each
//! other or share a seat touch; parts that interpenetrate cross.

use super::error::{MetricsError, check_mesh};
use crate::mesh::{Topology, TriMesh};
use crate::spatial::Bvh;
use crate::spatial::tri_tri::{
    edge_adjacent_overlap, is_degenerate, triangles_cross, triangles_intersect,
    vertex_adjacent_overlap,
};
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// What the face groups of a [`SelfIntersections`] are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Grouping {
    /// Edge-connected components of the mesh.
    Components,
    /// Part ids given by the caller (e.g. an assembly's `.partid`).
    Parts,
}

/// Intersecting pairs whose two faces lie in the same group.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupCount {
    /// The component index or part id.
    pub group: u32,
    /// Intersecting face pairs inside the group.
    pub pairs: usize,
    /// Those of them that cross (not only touch).
    pub crossing_pairs: usize,
    /// Distinct faces of the group in those pairs.
    pub faces: usize,
}

/// Intersecting pairs between two different groups.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroupPairCount {
    /// The two groups, smaller first.
    pub groups: [u32; 2],
    /// Intersecting face pairs with one face in each group.
    pub pairs: usize,
    /// Those of them that cross (not only touch).
    pub crossing_pairs: usize,
    /// Distinct faces (of both groups) in those pairs.
    pub faces: usize,
}

/// All intersecting face pairs of a mesh, with counts per group and between groups.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SelfIntersections {
    /// Number of intersecting face pairs (touching or crossing).
    pub num_pairs: usize,
    /// How many of them cross (an edge strictly through the other's interior).
    pub num_crossing_pairs: usize,
    /// Number of distinct faces in at least one intersecting pair.
    pub num_faces: usize,
    /// How many of the pairs share a vertex or an edge (overlap beyond it).
    pub num_adjacent_pairs: usize,
    /// Faces with collinear corners, which are not tested (exact test).
    pub num_degenerate_faces: usize,
    /// What the groups are.
    pub grouping: Grouping,
    /// Number of distinct groups in the mesh.
    pub num_groups: usize,
    /// Groups with intersections inside them (ascending group), zero counts left out.
    pub within_groups: Vec<GroupCount>,
    /// Group pairs that intersect each other (ascending), zero counts left out.
    pub between_groups: Vec<GroupPairCount>,
    /// The intersecting faces, ascending.
    pub faces: Vec<u32>,
    /// The intersecting pairs `[f, g]` with `f < g`, ascending (not written to JSON).
    #[serde(skip)]
    pub pairs: Vec<[u32; 2]>,
    /// For each of `pairs`: whether it crosses (not written to JSON).
    #[serde(skip)]
    pub crossing: Vec<bool>,
}

impl SelfIntersections {
    /// Pairs inside one group, summed over groups.
    pub fn pairs_within(&self) -> usize {
        self.within_groups.iter().map(|g| g.pairs).sum()
    }

    /// Pairs between different groups, summed over group pairs.
    pub fn pairs_between(&self) -> usize {
        self.between_groups.iter().map(|g| g.pairs).sum()
    }

    /// Number of group pairs with at least one crossing face pair
    /// (interpenetrating parts or components).
    pub fn crossing_group_pairs(&self) -> usize {
        self.between_groups
            .iter()
            .filter(|g| g.crossing_pairs > 0)
            .count()
    }
}

/// Finds all intersecting face pairs of `mesh` (topology `topo`).
///
/// `parts` (one id per face, e.g. an assembly's `.partid`) groups the faces;
/// without it the groups are the edge-connected components of `topo`.
/// Errors: bad indices or coordinates, or a `parts` length other than the face count.
pub fn self_intersections(
    mesh: &TriMesh,
    topo: &Topology,
    parts: Option<&[u32]>,
) -> Result<SelfIntersections, MetricsError> {
    check_mesh(mesh)?;
    let n = mesh.num_faces();
    let (labels, grouping) = match parts {
        Some(p) if p.len() != n => {
            return Err(MetricsError::LabelCountMismatch {
                labels: p.len(),
                faces: n,
            });
        }
        Some(p) => (p, Grouping::Parts),
        None if topo.face_components().len() == n => (topo.face_components(), Grouping::Components),
        None => {
            return Err(MetricsError::LabelCountMismatch {
                labels: topo.face_components().len(),
                faces: n,
            });
        }
    };
    let tris: Vec<[DVec3; 3]> = (0..n).map(|f| mesh.triangle(f)).collect();
    let degenerate: Vec<bool> = tris.par_iter().map(is_degenerate).collect();
    let boxes: Vec<(DVec3, DVec3)> = tris
        .iter()
        .map(|t| (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
        .collect();
    let bvh = Bvh::build(&boxes, 4);

    let mut found: Vec<([u32; 2], bool)> = (0..n)
        .into_par_iter()
        .fold(
            || (Vec::new(), Vec::new()),
            |(mut stack, mut found): (Vec<u32>, Vec<([u32; 2], bool)>), f| {
                if !degenerate[f] {
                    candidates(&bvh, boxes[f], &mut stack, |g| {
                        if g > f
                            && !degenerate[g]
                            && boxes_overlap(boxes[f], boxes[g])
                            && faces_intersect(&mesh.faces[f], &mesh.faces[g], &tris[f], &tris[g])
                        {
                            let cross = triangles_cross(&tris[f], &tris[g]);
                            found.push(([f as u32, g as u32], cross));
                        }
                    });
                }
                (stack, found)
            },
        )
        .map(|(_, found)| found)
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    found.sort_unstable();
    let (pairs, crossing): (Vec<[u32; 2]>, Vec<bool>) = found.into_iter().unzip();

    let mut faces: Vec<u32> = pairs.iter().flatten().copied().collect();
    faces.sort_unstable();
    faces.dedup();
    let num_adjacent_pairs = pairs
        .iter()
        .filter(|[f, g]| {
            let (a, b) = (mesh.faces[*f as usize], mesh.faces[*g as usize]);
            a.iter().any(|i| b.contains(i))
        })
        .count();

    // Per group and per group pair: pair counts and distinct faces.
    let mut within: BTreeMap<u32, (usize, usize, Vec<u32>)> = BTreeMap::new();
    let mut between: BTreeMap<[u32; 2], (usize, usize, Vec<u32>)> = BTreeMap::new();
    for (&[f, g], &cross) in pairs.iter().zip(&crossing) {
        let (lf, lg) = (labels[f as usize], labels[g as usize]);
        let entry = if lf == lg {
            within.entry(lf).or_default()
        } else {
            between.entry([lf.min(lg), lf.max(lg)]).or_default()
        };
        entry.0 += 1;
        entry.1 += usize::from(cross);
        entry.2.extend([f, g]);
    }
    let distinct = |mut v: Vec<u32>| {
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    let mut groups: Vec<u32> = labels.to_vec();
    groups.sort_unstable();
    groups.dedup();

    Ok(SelfIntersections {
        num_pairs: pairs.len(),
        num_crossing_pairs: crossing.iter().filter(|&&c| c).count(),
        num_faces: faces.len(),
        num_adjacent_pairs,
        num_degenerate_faces: degenerate.iter().filter(|&&d| d).count(),
        grouping,
        num_groups: groups.len(),
        within_groups: within
            .into_iter()
            .map(|(group, (pairs, crossing_pairs, faces))| GroupCount {
                group,
                pairs,
                crossing_pairs,
                faces: distinct(faces),
            })
            .collect(),
        between_groups: between
            .into_iter()
            .map(|(groups, (pairs, crossing_pairs, faces))| GroupPairCount {
                groups,
                pairs,
                crossing_pairs,
                faces: distinct(faces),
            })
            .collect(),
        faces,
        pairs,
        crossing,
    })
}

/// Closed box overlap (touching boxes overlap, since touching faces count).
#[inline]
fn boxes_overlap(a: (DVec3, DVec3), b: (DVec3, DVec3)) -> bool {
    a.0.cmple(b.1).all() && b.0.cmple(a.1).all()
}

/// Calls `visit(item)` for every item of every BVH leaf whose box overlaps `query`.
fn candidates(
    bvh: &Bvh,
    query: (DVec3, DVec3),
    stack: &mut Vec<u32>,
    mut visit: impl FnMut(usize),
) {
    bvh.for_each_overlapping(query.0, query.1, stack, |slot| {
        visit(bvh.order[slot] as usize)
    });
}

/// The exact test for one face pair, chosen by what the faces share by index.
fn faces_intersect(fa: &[u32; 3], fb: &[u32; 3], a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    // For each corner of `a`, the corner of `b` with the same vertex index.
    let shared: [Option<usize>; 3] = fa.map(|i| fb.iter().position(|&j| j == i));
    match shared.iter().flatten().count() {
        0 => triangles_intersect(a, b),
        1 => {
            let Some(ia) = shared.iter().position(Option::is_some) else {
                return false;
            };
            let Some(ib) = shared[ia] else { return false };
            // Rotate both so the shared vertex comes first (rotation keeps the point set).
            let ra = [a[ia], a[(ia + 1) % 3], a[(ia + 2) % 3]];
            let rb = [b[ib], b[(ib + 1) % 3], b[(ib + 2) % 3]];
            vertex_adjacent_overlap(&ra, &rb)
        }
        2 => {
            let Some(xa) = shared.iter().position(Option::is_none) else {
                return false;
            };
            let Some(yb) = (0..3).find(|&j| !fa.contains(&fb[j])) else {
                return false;
            };
            let (u, v) = (a[(xa + 1) % 3], a[(xa + 2) % 3]);
            edge_adjacent_overlap(u, v, a[xa], b[yb])
        }
        // The same three vertices: the faces coincide (neither is degenerate here).
        _ => true,
    }
}
