//! Uniform normalization to the unit in which all offset parameters are given.

use glam::DVec3;

use super::TriMesh;

/// Maps model coordinates to a frame where the bounding box is centred at the
/// origin and its major (longest) axis has length 1.
///
/// `scale` is the model length of one normalized unit (the major axis), so
/// `unit = (model - center) / scale` and `model = center + unit * scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalization {
    /// Bounding-box centre, model units.
    pub center: DVec3,
    /// Model length of one normalized unit (the major axis length).
    pub scale: f64,
}

impl Default for Normalization {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Normalization {
    /// The identity map.
    pub const IDENTITY: Normalization = Normalization {
        center: DVec3::ZERO,
        scale: 1.0,
    };

    /// The normalization of `mesh`'s bounding box; identity scale when the box
    /// is a point (or the mesh is empty), so it never divides by zero.
    pub fn from_mesh(mesh: &TriMesh) -> Normalization {
        let Some((lo, hi)) = mesh.bounding_box() else {
            return Self::IDENTITY;
        };
        let major = (hi - lo).max_element();
        Normalization {
            center: 0.5 * (lo + hi),
            scale: if major > 0.0 && major.is_finite() {
                major
            } else {
                1.0
            },
        }
    }

    /// Model point to normalized coordinates.
    #[inline]
    pub fn to_unit(&self, p: DVec3) -> DVec3 {
        (p - self.center) / self.scale
    }

    /// Normalized point back to model coordinates.
    #[inline]
    pub fn to_model(&self, q: DVec3) -> DVec3 {
        self.center + q * self.scale
    }

    /// Normalized length (distance, offset) to model units.
    #[inline]
    pub fn to_model_length(&self, l: f64) -> f64 {
        l * self.scale
    }

    /// Model length to normalized units.
    #[inline]
    pub fn to_unit_length(&self, l: f64) -> f64 {
        l / self.scale
    }

    /// Moves `mesh` into normalized coordinates.
    pub fn apply(&self, mesh: &mut TriMesh) {
        for p in &mut mesh.positions {
            *p = self.to_unit(*p);
        }
    }

    /// Moves a normalized `mesh` back to model coordinates.
    pub fn undo(&self, mesh: &mut TriMesh) {
        for p in &mut mesh.positions {
            *p = self.to_model(*p);
        }
    }
}
