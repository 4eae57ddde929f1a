//! The energies of one offset step: field terms (backward, forward) and shape terms.

pub mod backward;
pub mod forward;
pub mod quadric;
pub mod sharp;
