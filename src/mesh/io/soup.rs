//! Polygon soup collected by the parsers, then triangulated into a [`TriMesh`].
//!
//! Parsers only record what the file says (positions, polygons, the line each
//! polygon came from and a patch id); index checks and triangulation happen
//! here once, so every format reports bad indices and polygons the same way.

use std::path::Path;

use glam::DVec3;

use crate::mesh::{MeshError, TriMesh, Warning};

/// Whether the per-polygon patch ids become the mesh's patches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum KeepPatches {
    /// The format had no patch information.
    No,
    /// Keep them only when more than one distinct id occurs (groups, colours:
    /// a single group carries no segmentation).
    IfSeveral,
    /// Always keep them (explicit patch ids).
    Yes,
}

/// Positions and polygons as read from a file, before triangulation.
#[derive(Debug, Default)]
pub(crate) struct PolygonSoup {
    /// Vertex positions in file order.
    pub positions: Vec<DVec3>,
    /// Corners of all polygons, concatenated (0-based vertex indices).
    corners: Vec<u32>,
    /// Start of each polygon in `corners`, plus one final end offset.
    starts: Vec<usize>,
    /// Source line of each polygon (0 when the format has no lines).
    lines: Vec<u32>,
    /// Patch id of each polygon.
    patches: Vec<u32>,
}

impl PolygonSoup {
    /// An empty soup.
    pub fn new() -> Self {
        PolygonSoup {
            starts: vec![0],
            ..Default::default()
        }
    }

    /// Number of polygons recorded so far.
    pub fn num_polygons(&self) -> usize {
        self.starts.len() - 1
    }

    /// Records one polygon with its source line (0 = unknown) and patch id.
    pub fn push_polygon(&mut self, corners: &[u32], line: usize, patch: u32) {
        self.corners.extend_from_slice(corners);
        self.starts.push(self.corners.len());
        self.lines.push(u32::try_from(line).unwrap_or(0));
        self.patches.push(patch);
    }

    /// The polygons as recorded (before triangulation), as vertex index lists.
    pub fn polygons(&self) -> Vec<Vec<u32>> {
        self.starts
            .windows(2)
            .map(|w| self.corners[w[0]..w[1]].to_vec())
            .collect()
    }

    /// Replaces the per-polygon patch ids (e.g. after renumbering groups).
    pub fn patches_mut(&mut self) -> &mut [u32] {
        &mut self.patches
    }

    /// Checks indices and triangulates: triangles as they are, quads along
    /// the shorter diagonal (better triangles on planar CAD quads), larger
    /// polygons as a fan from their first corner. Patch ids are kept as
    /// `keep` says.
    pub fn into_mesh(
        self,
        path: &Path,
        keep: KeepPatches,
    ) -> Result<(TriMesh, Vec<Warning>), MeshError> {
        let n = self.positions.len();
        let mut faces =
            Vec::with_capacity(self.corners.len().saturating_sub(2 * self.num_polygons()));
        let mut patches = Vec::with_capacity(faces.capacity());
        let (mut quads, mut polys, mut max_sides) = (0usize, 0usize, 0usize);
        for p in 0..self.num_polygons() {
            let poly = &self.corners[self.starts[p]..self.starts[p + 1]];
            if let Some(&bad) = poly.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::IndexOutOfRange {
                    path: path.to_path_buf(),
                    face: p,
                    index: i64::from(bad),
                    num_vertices: n,
                    line: (self.lines[p] > 0).then_some(self.lines[p] as usize),
                });
            }
            let patch = self.patches[p];
            match poly {
                [a, b, c] => faces.push([*a, *b, *c]),
                [a, b, c, d] => {
                    quads += 1;
                    let pos = |i: u32| self.positions[i as usize];
                    // Split along the shorter diagonal.
                    if pos(*a).distance_squared(pos(*c)) <= pos(*b).distance_squared(pos(*d)) {
                        faces.push([*a, *b, *c]);
                        faces.push([*a, *c, *d]);
                    } else {
                        faces.push([*a, *b, *d]);
                        faces.push([*b, *c, *d]);
                    }
                    patches.push(patch);
                }
                _ if poly.len() < 3 => {
                    return Err(MeshError::Parse {
                        path: path.to_path_buf(),
                        line: (self.lines[p] > 0).then_some(self.lines[p] as usize),
                        msg: format!(
                            "face {p} has only {} vertices; a face needs at least 3",
                            poly.len()
                        ),
                    });
                }
                _ => {
                    polys += 1;
                    max_sides = max_sides.max(poly.len());
                    for k in 1..poly.len().saturating_sub(1) {
                        faces.push([poly[0], poly[k], poly[k + 1]]);
                        if k > 1 {
                            patches.push(patch);
                        }
                    }
                }
            }
            patches.push(patch);
        }
        let mut warnings = Vec::new();
        if quads > 0 {
            warnings.push(Warning::QuadsSplit { count: quads });
        }
        if polys > 0 {
            warnings.push(Warning::PolygonsTriangulated {
                count: polys,
                max_sides,
            });
        }
        let mut mesh = TriMesh::new(self.positions, faces);
        let several = patches.windows(2).any(|w| w[0] != w[1]);
        if keep == KeepPatches::Yes || (keep == KeepPatches::IfSeveral && several) {
            mesh.patches = Some(patches);
        }
        Ok((mesh, warnings))
    }
}

/// Maps keys (group names, colours) to dense ids in order of first use.
#[derive(Debug, Default)]
pub(crate) struct Interner<K: std::hash::Hash + Eq> {
    ids: std::collections::HashMap<K, u32>,
}

impl<K: std::hash::Hash + Eq> Interner<K> {
    /// The id of `key`, assigning the next free one on first use.
    pub fn id(&mut self, key: K) -> u32 {
        let next = self.ids.len() as u32;
        *self.ids.entry(key).or_insert(next)
    }

    /// Number of distinct keys seen.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// All keys with their ids.
    pub fn entries(&self) -> impl Iterator<Item = (&K, u32)> {
        self.ids.iter().map(|(k, v)| (k, *v))
    }
}
