//! The Gaussian-smoothed winding number field (paper IV-A, supp. A.1, A.3).

mod far_field;
mod kernel;
mod quadrature;
mod reference;
mod slice;
mod smoothed_expansion;
mod solid_angle;
mod swn;
mod triangle;

pub use kernel::Kernel;
pub use quadrature::{DUNAVANT_6, DUNAVANT_7, MAX_GAUSS_ORDER, TriangleRule, gauss_legendre};
pub use reference::{ReferenceOptions, reference_value};
pub use slice::{Axis, SliceGrid, slice_axis_aligned, slice_plane, square_in_plane};
pub use solid_angle::solid_angle;
pub use swn::{FieldError, FieldOptions, FieldSample, FieldWorkspace, SmoothedWindingNumber};
pub use triangle::{
    AngularRule, TriangleFrame, TriangleIntegrals, corner_gradients, triangle_gradient_integrals,
    triangle_integrals,
};
