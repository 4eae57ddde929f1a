//! Spatial queries over triangles and segments: the BVH, the one traversal
//! every query shares, closest points, ray casts, projection and exact
//! triangle-triangle tests. Below both
//! [`crate::mesh`] and [`crate::field`]; it knows no mesh type, only
//! positions and indexed faces ([`IndexedTriangles`]).

mod bvh;
mod closest_point;
mod project;
mod raycast;
mod surface_locator;
mod traverse;
pub mod tri_tri;

pub use bvh::{Bvh, BvhNode, group_order};
pub use closest_point::{
    IndexedTriangles, closest_point_on_segment, closest_point_on_triangle,
    closest_point_on_triangle_robust, point_triangle_distance,
};
pub use project::{SegmentProjector, TriangleProjector};
pub use raycast::{RayCaster, RayHit, ray_triangle};
pub use surface_locator::{ClosestPoint, SurfaceLocator};
pub use traverse::Traversal;
