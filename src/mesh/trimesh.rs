//! The triangle mesh type shared by every algorithm.

use glam::DVec3;
use rayon::prelude::*;

/// A triangle mesh: vertex positions, triangles as vertex-index triples, and
/// optional per-face patch ids (B-rep faces, OBJ groups, painted patches).
///
/// Connectivity queries live in [`crate::mesh::Topology`]; this type only holds
/// geometry so that an offset step can swap positions without touching faces.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, in model units.
    pub positions: Vec<DVec3>,
    /// Triangles; each entry indexes `positions`, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// One patch id per face (same length as `faces`), when the source had patches.
    pub patches: Option<Vec<u32>>,
}

impl TriMesh {
    /// Builds a mesh without patch ids.
    pub fn new(positions: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            faces,
            patches: None,
        }
    }

    /// Adds `other`'s vertices and faces after this mesh's own (its faces'
    /// indices shifted past this mesh's vertices), as a separate part: no
    /// vertex is shared. Patch ids are kept where both meshes have them (or
    /// this one has no faces yet), else dropped.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.positions.len() as u32;
        self.patches = match (self.faces.is_empty(), self.patches.take(), &other.patches) {
            (true, _, theirs) => theirs.clone(),
            (false, Some(mut ours), Some(theirs)) => {
                ours.extend(theirs);
                Some(ours)
            }
            _ => None,
        };
        self.positions.extend(&other.positions);
        self.faces
            .extend(other.faces.iter().map(|f| f.map(|v| v + base)));
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// The three corner positions of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [DVec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Area-weighted normal of face `f`: its direction is the unit normal, its
    /// length twice the area.
    #[inline]
    pub fn face_cross(&self, f: usize) -> DVec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(c - a)
    }

    /// Every face's [`TriMesh::face_cross`], in face order.
    pub fn face_crosses(&self) -> Vec<DVec3> {
        (0..self.num_faces())
            .into_par_iter()
            .map(|f| self.face_cross(f))
            .collect()
    }

    /// Area of face `f`.
    #[inline]
    pub fn face_area(&self, f: usize) -> f64 {
        0.5 * self.face_cross(f).length()
    }

    /// Unit normal of face `f` (zero for a degenerate face).
    #[inline]
    pub fn face_normal(&self, f: usize) -> DVec3 {
        self.face_cross(f).normalize_or_zero()
    }

    /// Area-weighted unit normal of every vertex (the sum of its faces'
    /// [`face_cross`](Self::face_cross), normalised), in vertex order; `None`
    /// for a vertex without faces or whose faces' normals cancel.
    pub fn vertex_normals(&self) -> Vec<Option<DVec3>> {
        let mut sums = vec![DVec3::ZERO; self.positions.len()];
        for f in 0..self.faces.len() {
            let n = self.face_cross(f);
            for &v in &self.faces[f] {
                sums[v as usize] += n;
            }
        }
        sums.into_iter().map(DVec3::try_normalize).collect()
    }

    /// Barycentre of face `f`.
    #[inline]
    pub fn face_centroid(&self, f: usize) -> DVec3 {
        let [a, b, c] = self.triangle(f);
        (a + b + c) / 3.0
    }

    /// Axis-aligned bounding box as (min, max); `None` for a mesh without vertices.
    pub fn bounding_box(&self) -> Option<(DVec3, DVec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
        )
    }

    /// Length of the bounding box's longest side (the "major axis"); 0 when empty.
    pub fn major_axis(&self) -> f64 {
        self.bounding_box()
            .map(|(lo, hi)| (hi - lo).max_element())
            .unwrap_or(0.0)
    }

    /// Sum of all face areas.
    pub fn total_area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.face_area(f)).sum()
    }

    /// Mean edge length over face corners (each interior edge counted twice).
    pub fn mean_edge_length(&self) -> f64 {
        if self.faces.is_empty() {
            return 0.0;
        }
        let sum: f64 = (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.triangle(f);
                (b - a).length() + (c - b).length() + (a - c).length()
            })
            .sum();
        sum / (3 * self.faces.len()) as f64
    }
}

impl TriMesh {
    /// Signed enclosed volume (divergence theorem); positive for a closed,
    /// outward-oriented mesh. Measured about the bounding-box centre so that
    /// parts far from the origin do not lose digits.
    pub fn signed_volume(&self) -> f64 {
        let origin = self
            .bounding_box()
            .map_or(DVec3::ZERO, |(lo, hi)| 0.5 * (lo + hi));
        self.faces
            .iter()
            .map(|&[a, b, c]| {
                let p = |i: u32| self.positions[i as usize] - origin;
                p(a).dot(p(b).cross(p(c)))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Length of the bounding-box diagonal; 0 when empty.
    pub fn bbox_diagonal(&self) -> f64 {
        self.bounding_box()
            .map(|(lo, hi)| (hi - lo).length())
            .unwrap_or(0.0)
    }
}

impl crate::spatial::IndexedTriangles for TriMesh {
    fn positions(&self) -> &[DVec3] {
        &self.positions
    }
    fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn append_shifts_the_faces_and_keeps_patches_only_when_both_have_them() {
        let a = TriMesh {
            positions: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
            faces: vec![[0, 1, 2]],
            patches: Some(vec![7]),
        };
        let mut both = TriMesh::default();
        both.append(&a);
        both.append(&a);
        assert_eq!(both.num_vertices(), 6);
        assert_eq!(both.faces, vec![[0, 1, 2], [3, 4, 5]]);
        assert_eq!(both.patches, Some(vec![7, 7]));
        both.append(&TriMesh::new(a.positions.clone(), a.faces.clone()));
        assert_eq!(both.faces[2], [6, 7, 8]);
        assert_eq!(both.patches, None);
    }
}
