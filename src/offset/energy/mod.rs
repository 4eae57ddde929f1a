//! The energies of one offset step: field terms (backward, forward) and shape terms.

pub mod backward;
pub mod forward;
pub mod quadric;
pub mod sharp;

/// Gauss–Legendre order of the angular quadrature in the field rows' Jacobians.
pub(crate) const JACOBIAN_ORDER: usize = 4;
pub(crate) mod step_problem;
pub mod unknowns;
