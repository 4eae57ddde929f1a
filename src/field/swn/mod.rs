//! The smoothed winding number field of a triangle mesh: value, spatial
//! gradient and vertex gradients, accelerated by a BVH whose nodes carry
//! far-field expansions (`far_field.rs`).

use super::far_field::{FarField, Moments, NUM_FAR_J, face_moments, shift_moments};
use super::kernel::Kernel;
use super::smoothed_expansion::SmoothedFarField;
use super::triangle::{AngularRule, TriangleFrame, corner_gradients, triangle_gradient_integrals};
use crate::mesh::TriMesh;
use crate::spatial::{Bvh, BvhNode, group_order};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

mod treecode;
use super::far_field::LANES;

/// Tuning of the field evaluation. The defaults meet an absolute error of 1e-4
/// against the adaptive reference on the gallery models (see `tests/field_accuracy.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldOptions {
    /// A cluster is summarised by its expansion (`far_field.rs`, fourth order)
    /// when its centre is farther than `beta` times its radius (the largest
    /// distance from its centre to a corner of its faces). The paper (A.3) uses
    /// 1.75 box diagonals with a first-order expansion; measured on fandisk at
    /// sigma 0.005 that errs by 2.5e-3. The truncation errs as `beta^-5`.
    /// Measured with the other defaults, max error over 1,047 barycentres and
    /// 4,188 points 1 and 3 sigma off them on 00007974_5 (the gallery's worst):
    /// 8.7e-5 at 3, 5.2e-5 at 3.25; joint's barycentres took 1.1 times as
    /// long at 3.25 as at 3 (one thread, five interleaved runs). The second order needed 3 box
    /// diagonals and took 1.2 times as long as the fourth; the third order
    /// erred by 1.6e-4 at a cut sphere's centre at 4. Default 3.25.
    pub beta: f64,
    /// Radius, in units of sigma, beyond which the smoothed kernel is replaced by
    /// the plain winding-number kernel. Their difference, relative, is 1.1e-3
    /// at 4, 4.3e-4 at 4.25, 1.9e-4 at 4.5 and 1.5e-5 at 5; what it adds up to
    /// depends on how much surface faces a point from that distance. Measured
    /// (beta 3, angular order 5) on 00007974_5's points above: 9.2e-5 at 4,
    /// 8.1e-5 at 4.5 (the rest is `beta`'s), a point 3 sigma outside a thin
    /// wall erring by 9.2e-5 at 4 and 1.0e-5 at 4.5. Default 4.25: with
    /// `beta` 3.25 as good as 4.5 there (5.2e-5), and the near faces, the
    /// costliest part of a query, are 13% fewer.
    pub near_sigmas: f64,
    /// Gauss–Legendre order of each angular piece of a near triangle. At 4 a
    /// point 3 sigma off 00007974_5 erred by 1.2e-4; at 5 the pieces err
    /// below the other two options' share (on that model the max error is the
    /// same at 5, 7 and 12). Default 5.
    pub angular_order: usize,
    /// Maximum number of faces in a BVH leaf. Default 4.
    pub leaf_size: usize,
    /// Inside the near radius, a cluster whose radius is at most this many
    /// sigmas is summarised by its smoothed expansion
    /// (`smoothed_expansion.rs`) wherever the query is (for gradients, one
    /// half as wide), and, for values, any cluster beyond `beta` radii; 0
    /// integrates every face inside the near radius one by one. Why: a
    /// finely tessellated fillet puts a thousand faces inside one query's
    /// near radius (00007974_5 prepared: half its 76,610 faces have edges
    /// under a third of sigma). Default 0.5: at 1,
    /// prepared 00007974_5's barycentres erred by 2.0e-4, at 0.5 by 3.7e-5
    /// (3.2e-5 without expansions), and the values took 4.1 s instead of
    /// 22.3 s (2 threads).
    pub near_expansion_sigmas: f64,
}

impl Default for FieldOptions {
    fn default() -> Self {
        Self {
            beta: 3.25,
            near_sigmas: 4.25,
            angular_order: 5,
            leaf_size: 4,
            near_expansion_sigmas: 0.5,
        }
    }
}

impl FieldOptions {
    /// Options for the offset engine's residuals, a few times less accurate
    /// than the default and faster: `beta` 2.5, angular order 4, near radius
    /// 4 sigma, near expansions up to 1 sigma. Measured: all of joint's
    /// barycentres in 0.22 s instead of 0.30 s (2 threads), max error 2.0e-4
    /// over 402 of them; over the gallery
    /// probes of `tests/field_accuracy.rs` at most 1.6e-4 (00007974_5),
    /// elsewhere 5.7e-5 to 1.2e-4 (6.2e-4 on fandisk before the edge pieces
    /// of `triangle.rs` were bounded in `ln |t|`). The near radius of 4
    /// instead of 5 sigma saved 23% and left every one of those maxima within
    /// 7% of its value; on joint's offset benchmark the result was the same
    /// to four digits. Near expansions up to 1 sigma instead of 0.5: on
    /// prepared 00007974_5 the values in 1.7 s instead of 2.0 s (4.1 s at the
    /// default options) at 2.3e-4 (2.6e-4 without expansions), on its -2%
    /// offset in 1.4 s instead of 2.6 s at 6.4e-5. The gradients (clusters
    /// up to 0.5 sigma) took 5.5 s instead of 17.7 s on the prepared part.
    ///
    /// Why: the engine accepts a step when its field residuals are within
    /// `0.02 o_hat + 1e-4` (4e-3 at the default o_hat) of their targets, and
    /// an error of 1e-3 in W moves the 1/2 level set by about 1e-3 * 2.5 sigma,
    /// far below the offset distances it controls. The backward scheme's
    /// Jacobian (vertex gradients with a rule of its own) does not depend on
    /// these options; the forward scheme's, the spatial gradient of this
    /// field, is cut at the 4 sigma near radius, where the Gaussian is 3.4e-4
    /// of its peak.
    pub fn offsetting() -> Self {
        Self {
            beta: 2.5,
            angular_order: 4,
            near_sigmas: 4.0,
            near_expansion_sigmas: 1.0,
            ..Self::default()
        }
    }
}

/// Why a field cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FieldError {
    /// Sigma must be a positive, finite length.
    #[error(
        "sigma = {0} is not a positive finite length; pass e.g. --sigma 0.005 (relative to the major axis)"
    )]
    BadSigma(f64),
    /// The mesh has no faces with non-zero area.
    #[error("the mesh has no triangle with non-zero area; load a mesh with faces")]
    EmptyMesh,
    /// An option is out of range.
    #[error("field option {name} = {value} is out of range ({expect})")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Given value.
        value: f64,
        /// What is accepted.
        expect: &'static str,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {0} has a non-finite coordinate; the mesh must be validated first")]
    NonFinite(usize),
}

/// Points evaluated together in one traversal by the batch functions: large
/// enough to amortise node reads, small enough that the group's box stays
/// well inside the multipole acceptance radius.
const GROUP_SIZE: usize = 16;

/// Per-face data in BVH leaf order, so that a leaf reads contiguous memory.
#[derive(Clone, Copy, Debug)]
struct Face {
    /// Corners, normal and edge data.
    frame: TriangleFrame,
    area: f64,
    centroid: DVec3,
    /// Largest distance from the centroid to a corner.
    radius: f64,
    ids: [u32; 3],
    /// Edges whose disc remainder cancels against a coplanar neighbour's
    /// (bit `i` for edge `i`; [`coplanar_shared_edges`]).
    cancelled: u8,
    /// Those of `cancelled` the values' walk leaves out: all of them without
    /// near expansions; with them, those whose neighbour is in the same
    /// leaf, since that walk may take a leaf near the query as an expansion
    /// (both faces are integrated or neither).
    cancelled_values: u8,
    /// Those of `cancelled` the gradients' walk leaves out: the neighbour is
    /// in the same leaf, or neither face is below a node that walk takes as
    /// an expansion at any distance (always so without near expansions), so
    /// both are integrated wherever they are near. Why: that walk takes
    /// almost no cluster as an expansion, and limited to the same leaf
    /// joint's value-and-gradient rate fell to 0.7 of what this gives (98k
    /// against 140k per second).
    cancelled_gradient: u8,
}

/// Scratch buffers for allocation-free queries; one per thread.
#[derive(Default, Debug)]
pub struct FieldWorkspace {
    stack: Vec<u32>,
    grads: Vec<(u32, DVec3)>,
}

impl FieldWorkspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A field value with its spatial gradient.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FieldSample {
    /// `W(q)`.
    pub value: f64,
    /// `dW/dq = -sum_i dW/dv_i` (paper A5).
    pub gradient: DVec3,
}

/// The Gaussian-smoothed winding number `W_sigma` of one mesh, ready to query.
///
/// Build once per mesh geometry (`new`), then evaluate at many points. Works for
/// closed, open and self-intersecting meshes alike.
#[derive(Clone, Debug)]
pub struct SmoothedWindingNumber {
    kernel: Kernel,
    pub(super) options: FieldOptions,
    pub(super) rule: AngularRule,
    pub(super) bvh: Bvh,
    faces: Vec<Face>,
    /// Taylor polynomial of each node's plain winding number about its
    /// centre, the centre of the node's box.
    clusters: Vec<FarField>,
    /// Per node, the square of `beta` times the largest distance from its
    /// centre to a corner of its faces: its expansion may be used beyond that.
    /// Why apart from the expansion: the traversal tests many more nodes than
    /// it accepts, and the centre comes from the node's box, already read.
    reach2: Vec<f64>,
    /// Per node, its index in `near_fields`, or [`NO_EXPANSION`].
    near_index: Vec<u32>,
    /// Smoothed expansions of the nodes small enough to be taken inside the
    /// near radius, each with where it may be taken.
    near_fields: Vec<(SmoothedFarField, NearReach)>,
    num_vertices: usize,
}

/// [`SmoothedWindingNumber::near_index`] of a node without a smoothed expansion.
const NO_EXPANSION: u32 = u32::MAX;

/// The gradients' expansion is taken at any distance for clusters of this
/// share of `FieldOptions::near_expansion_sigmas`. Why: the Gaussian is less
/// of a polynomial over a cluster than the smoothed potential; at a radius
/// of 0.28 sigma its expansion errs by under 1e-3 of the largest gradient
/// (`smoothed_expansion.rs`' test), and the error grows as the fifth power.
const GRADIENT_EXPANSION_SHARE: f64 = 0.5;

/// Where a node's smoothed expansion may stand for its faces inside the
/// near radius, besides beyond `beta` radii (values only).
#[derive(Clone, Copy, Debug)]
struct NearReach {
    /// Values at any distance (radius within `near_expansion_sigmas`).
    values: bool,
    /// Gradients too (radius within [`GRADIENT_EXPANSION_SHARE`] of it).
    gradients: bool,
}

impl NearReach {
    /// At any distance, for values or (`want_gradient`) for both.
    #[inline(always)]
    fn anywhere(&self, want_gradient: bool) -> bool {
        if want_gradient {
            self.gradients
        } else {
            self.values
        }
    }
}

impl SmoothedWindingNumber {
    /// Precomputes the hierarchy of `mesh` for smoothing width `sigma` (model units).
    ///
    /// Faces with zero area are ignored (they contribute nothing).
    pub fn new(mesh: &TriMesh, sigma: f64, options: FieldOptions) -> Result<Self, FieldError> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(FieldError::BadSigma(sigma));
        }
        check_options(&options)?;
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(FieldError::NonFinite(i));
        }
        let mut faces: Vec<Face> = Vec::with_capacity(mesh.faces.len());
        for (f, ids) in mesh.faces.iter().enumerate() {
            if ids.iter().any(|&i| i as usize >= mesh.positions.len()) {
                continue;
            }
            let v = mesh.triangle(f);
            let Some((frame, area)) = TriangleFrame::from_corners(v) else {
                continue;
            };
            let centroid = (v[0] + v[1] + v[2]) / 3.0;
            let radius = v
                .iter()
                .map(|p| (*p - centroid).length())
                .fold(0.0, f64::max);
            faces.push(Face {
                frame,
                area,
                centroid,
                radius,
                ids: *ids,
                cancelled: 0,
                cancelled_values: 0,
                cancelled_gradient: 0,
            });
        }
        if faces.is_empty() {
            return Err(FieldError::EmptyMesh);
        }
        let boxes: Vec<(DVec3, DVec3)> = faces
            .iter()
            .map(|f| {
                let v = &f.frame.v;
                (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]))
            })
            .collect();
        let bvh = Bvh::build(&boxes, options.leaf_size);
        let mut faces: Vec<Face> = bvh.order.iter().map(|&i| faces[i as usize]).collect();
        let mut leaf_of = vec![0u32; faces.len()];
        for (i, node) in bvh.nodes.iter().enumerate() {
            if node.is_leaf() {
                leaf_of[node.first as usize..(node.first + node.count) as usize].fill(i as u32);
            }
        }
        let moments = node_moments(&bvh, &faces);
        // Both expansions accept a node by its exact radius. A bottom-up bound
        // (child offset + child radius) is cheaper but on joint it made the
        // treecode read 821 instead of 611 expansions per query, 14% of the
        // evaluation time, for the same truncation error.
        let radii: Vec<f64> = bvh
            .nodes
            .par_iter()
            .map(|node| {
                let (first, last) = leaf_range(&bvh, node);
                let centre = node.centre();
                faces[first..last]
                    .iter()
                    .flat_map(|f| f.frame.v)
                    .map(|v| (v - centre).length())
                    .fold(0.0, f64::max)
            })
            .collect();
        let clusters = bvh
            .nodes
            .par_iter()
            .zip(&moments)
            .zip(&radii)
            .map(|((node, m), &radius)| FarField::new(node.centre(), m, radius, options.beta))
            .collect();
        let reach2 = radii.iter().map(|r| (options.beta * r).powi(2)).collect();
        // A cluster inside the near radius is taken as its smoothed
        // expansion when it is small (`near_expansion_sigmas`) or farther
        // than `beta` radii, so no larger one ever is: such a cluster's
        // reach, `beta r`, exceeds the near radius plus `r`.
        let anywhere = options.near_expansion_sigmas * sigma;
        let anywhere_gradient = GRADIENT_EXPANSION_SHARE * anywhere;
        let largest = anywhere.max(options.near_sigmas * sigma / (options.beta - 1.0).max(1e-9));
        let mut near_index = vec![NO_EXPANSION; bvh.nodes.len()];
        let mut near_fields = Vec::new();
        if anywhere > 0.0 {
            // Below a node taken at any distance, gradients too, the walk
            // never goes.
            let mut under_anywhere = vec![false; bvh.nodes.len()];
            for (i, node) in bvh.nodes.iter().enumerate() {
                if !node.is_leaf() {
                    let below = under_anywhere[i] || radii[i] <= anywhere_gradient;
                    under_anywhere[node.first as usize] = below;
                    under_anywhere[node.first as usize + 1] = below;
                }
            }
            for (i, (node, m)) in bvh.nodes.iter().zip(&moments).enumerate() {
                if radii[i] <= largest && !under_anywhere[i] {
                    near_index[i] = near_fields.len() as u32;
                    near_fields.push((
                        SmoothedFarField::new(node.centre(), m, sigma),
                        NearReach {
                            values: radii[i] <= anywhere,
                            gradients: radii[i] <= anywhere_gradient,
                        },
                    ));
                }
            }
        }
        // The faces the gradients' walk may take as an expansion.
        let mut in_gradient_expansion = vec![false; faces.len()];
        for (node, &k) in bvh.nodes.iter().zip(&near_index) {
            if k != NO_EXPANSION && near_fields[k as usize].1.gradients {
                let (first, last) = leaf_range(&bvh, node);
                in_gradient_expansion[first..last].fill(true);
            }
        }
        let cancelled = coplanar_shared_edges(
            &faces,
            &leaf_of,
            !near_fields.is_empty(),
            &in_gradient_expansion,
        );
        for (face, [all, values, gradient]) in faces.iter_mut().zip(cancelled) {
            face.cancelled = all;
            face.cancelled_values = values;
            face.cancelled_gradient = gradient;
        }
        let rule = AngularRule::new(sigma, options.near_sigmas, options.angular_order).ok_or(
            FieldError::BadOption {
                name: "angular_order",
                value: options.angular_order as f64,
                expect: "1..=16",
            },
        )?;
        Ok(Self {
            kernel: Kernel::new(sigma),
            options,
            rule,
            bvh,
            faces,
            clusters,
            reach2,
            near_index,
            near_fields,
            num_vertices: mesh.positions.len(),
        })
    }

    /// The smoothing width in model units.
    pub fn sigma(&self) -> f64 {
        self.kernel.sigma()
    }

    /// The options the field was built with.
    pub fn options(&self) -> &FieldOptions {
        &self.options
    }

    /// Number of clusters with a smoothed expansion for use inside the near
    /// radius (`FieldOptions::near_expansion_sigmas`); 0 when it is off.
    pub fn num_near_expansions(&self) -> usize {
        self.near_fields.len()
    }

    /// Number of vertices of the mesh the field was built from.
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// `W(q)`.
    pub fn value(&self, q: DVec3, ws: &mut FieldWorkspace) -> f64 {
        self.evaluate(q, false, ws).value
    }

    /// `W(q)` and `dW/dq`.
    pub fn sample(&self, q: DVec3, ws: &mut FieldWorkspace) -> FieldSample {
        self.evaluate(q, true, ws)
    }

    /// `W` at every point, in parallel.
    pub fn values(&self, points: &[DVec3]) -> Vec<f64> {
        self.batch(points, false)
            .into_iter()
            .map(|s| s.value)
            .collect()
    }

    /// `W` and `dW/dq` at every point, in parallel.
    pub fn samples(&self, points: &[DVec3]) -> Vec<FieldSample> {
        self.batch(points, true)
    }

    /// Evaluates all points: cut into compact groups of neighbours
    /// ([`group_order`]) that share one traversal, groups spread over threads.
    fn batch(&self, points: &[DVec3], want_gradient: bool) -> Vec<FieldSample> {
        let order = group_order(points, &[GROUP_SIZE, LANES]);
        let sorted: Vec<DVec3> = order.iter().map(|&i| points[i as usize]).collect();
        let mut values = vec![FieldSample::default(); points.len()];
        values
            .par_chunks_mut(GROUP_SIZE)
            .zip(sorted.par_chunks(GROUP_SIZE))
            .for_each_init(Vec::new, |stack, (out, pts)| {
                self.evaluate_group(pts, out, want_gradient, stack)
            });
        let mut result = vec![FieldSample::default(); points.len()];
        for (&i, v) in order.iter().zip(values) {
            result[i as usize] = v;
        }
        result
    }

    /// `dW(q)/dv_i` for every vertex `i` with a non-negligible derivative (paper A1, A4),
    /// sorted by vertex index; the slice lives in `ws` until its next use.
    ///
    /// Only faces within the near radius of `q` contribute: beyond it the
    /// Gaussian in A1 is below 1e-10 of its peak.
    pub fn vertex_gradients<'w>(&self, q: DVec3, ws: &'w mut FieldWorkspace) -> &'w [(u32, DVec3)] {
        let FieldWorkspace { stack, grads } = ws;
        grads.clear();
        let near = self.rule.near;
        self.bvh.for_each_near(q, near, stack, |slot| {
            let face = &self.faces[slot];
            if !self.is_near(face, q) {
                return;
            }
            let t = triangle_gradient_integrals(&self.kernel, &self.rule, &face.frame, q);
            if t.gauss == 0.0 {
                return;
            }
            for (i, g) in corner_gradients(&face.frame.v, face.frame.n, face.area, &t)
                .into_iter()
                .enumerate()
            {
                grads.push((face.ids[i], g));
            }
        });
        grads.sort_unstable_by_key(|(v, _)| *v);
        let mut out = 0;
        for k in 0..grads.len() {
            if out > 0 && grads[out - 1].0 == grads[k].0 {
                let g = grads[k].1;
                grads[out - 1].1 += g;
            } else {
                grads[out] = grads[k];
                out += 1;
            }
        }
        grads.truncate(out);
        grads
    }

    /// The smoothed expansion of node `i`, with whether it may be taken at
    /// any distance, if the node is small enough to have one.
    #[inline(always)]
    fn near_expansion(&self, i: usize) -> Option<&(SmoothedFarField, NearReach)> {
        let k = self.near_index[i];
        (k != NO_EXPANSION).then(|| &self.near_fields[k as usize])
    }

    /// Whether any point of `face` may lie within the near radius of `q`.
    #[inline]
    fn is_near(&self, face: &Face, q: DVec3) -> bool {
        let near = self.rule.near;
        let reach = near + face.radius;
        face.frame.n.dot(q - face.frame.v[0]).abs() < near
            && (q - face.centroid).length_squared() < reach * reach
    }

    fn evaluate(&self, q: DVec3, want_gradient: bool, ws: &mut FieldWorkspace) -> FieldSample {
        let mut out = [FieldSample::default()];
        self.evaluate_group(&[q], &mut out, want_gradient, &mut ws.stack);
        out[0]
    }
}

/// The moments of every BVH node about its box centre
/// ([`BvhNode::centre`]),
/// children before parents: of the leaves from their faces, of inner nodes by
/// shifting their children's moments (O(n) in all).
///
/// Why the box centre and not the area-weighted centroid: the expansion errs
/// as `(radius / distance)^5`, with the radius measured from the centre, and
/// the box centre's is the smaller one on a surface's clusters. At the same
/// `beta` the field was 8% faster on joint (one thread, four interleaved runs)
/// and erred as much (4.9e-5 against 5.2e-5 on 00007974_5's points of
/// `FieldOptions::beta`).
fn node_moments(bvh: &Bvh, faces: &[Face]) -> Vec<Moments> {
    let mut moments: Vec<Moments> = bvh
        .nodes
        .par_iter()
        .map(|node| {
            if !node.is_leaf() {
                return [0.0; 3 * NUM_FAR_J];
            }
            let run = &faces[node.first as usize..(node.first + node.count) as usize];
            face_moments(
                run.iter().map(|f| (&f.frame.v, f.frame.n, f.area)),
                node.centre(),
            )
        })
        .collect();
    // Children have larger indices than their parent.
    for (i, node) in bvh.nodes.iter().enumerate().rev() {
        if node.is_leaf() {
            continue;
        }
        let (l, r) = (node.first as usize, node.first as usize + 1);
        let centre = node.centre();
        let mut sum = [0.0; 3 * NUM_FAR_J];
        for child in [l, r] {
            shift_moments(&moments[child], bvh.nodes[child].centre(), centre, &mut sum);
        }
        moments[i] = sum;
    }
    moments
}

/// Largest difference of two unit normals for which their triangles count as
/// coplanar. Why this size: the remainders of their shared edge then differ
/// by about this much times their size (below 1e-9 of W), and rounding leaves
/// the normals of exactly coplanar, well-shaped triangles within 1e-15.
const COPLANAR_NORMALS: f64 = 1e-9;

/// Per face, the edges (bit `i` for edge `i`, from corner `i` to `i + 1`)
/// that exactly one other face shares, run the other way round, with the same
/// normal: the near field may leave out both of their disc remainders
/// ([`super::triangle::triangle_integrals_sharing`]). On joint 55% of the edges between two
/// faces are such, on fandisk 31%: a CAD part's flat faces. Also, apart,
/// those the values' walk may leave out (their two faces share a leaf,
/// `leaf_of` per face, unless there are no `near_expansions`) and those the
/// gradients' walk may (the same leaf, or neither face in a cluster that
/// walk takes as an expansion, `in_gradient_expansion` per face).
fn coplanar_shared_edges(
    faces: &[Face],
    leaf_of: &[u32],
    near_expansions: bool,
    in_gradient_expansion: &[bool],
) -> Vec<[u8; 3]> {
    // (undirected edge, face, edge number, whether it runs from low to high id)
    let mut ends: Vec<((u32, u32), u32, u8, bool)> = faces
        .iter()
        .enumerate()
        .flat_map(|(f, face)| {
            (0..3u8).map(move |i| {
                let (a, b) = (face.ids[i as usize], face.ids[(i as usize + 1) % 3]);
                ((a.min(b), a.max(b)), f as u32, i, a < b)
            })
        })
        .collect();
    ends.par_sort_unstable_by_key(|e| e.0);
    // Per face: all cancelled edges, those the values' walk and those the
    // gradients' walk may leave out.
    let mut bits = vec![[0u8; 3]; faces.len()];
    for run in ends.chunk_by(|a, b| a.0 == b.0) {
        let [(key, f, i, up), (_, g, j, other_up)] = *run else {
            continue;
        };
        let (f, g) = (f as usize, g as usize);
        let (nf, ng) = (faces[f].frame.n, faces[g].frame.n);
        if key.0 != key.1 && up != other_up && (nf - ng).length() <= COPLANAR_NORMALS {
            let same_leaf = leaf_of[f] == leaf_of[g];
            let integrated = !in_gradient_expansion[f] && !in_gradient_expansion[g];
            for (k, take) in [true, same_leaf || !near_expansions, same_leaf || integrated]
                .into_iter()
                .enumerate()
            {
                if take {
                    bits[f][k] |= 1 << i;
                    bits[g][k] |= 1 << j;
                }
            }
        }
    }
    bits
}

/// The contiguous run of faces (in leaf order) below `node`.
fn leaf_range(bvh: &Bvh, node: &BvhNode) -> (usize, usize) {
    let mut lo = node;
    while !lo.is_leaf() {
        lo = &bvh.nodes[lo.first as usize];
    }
    let mut hi = node;
    while !hi.is_leaf() {
        hi = &bvh.nodes[hi.first as usize + 1];
    }
    (lo.first as usize, (hi.first + hi.count) as usize)
}

fn check_options(o: &FieldOptions) -> Result<(), FieldError> {
    if !(o.beta.is_finite() && o.beta >= 1.0) {
        return Err(FieldError::BadOption {
            name: "beta",
            value: o.beta,
            expect: ">= 1",
        });
    }
    if !(o.near_sigmas.is_finite() && o.near_sigmas >= 3.0) {
        return Err(FieldError::BadOption {
            name: "near_sigmas",
            value: o.near_sigmas,
            expect: ">= 3",
        });
    }
    if o.leaf_size == 0 {
        return Err(FieldError::BadOption {
            name: "leaf_size",
            value: 0.0,
            expect: ">= 1",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{solid_angle, triangle_integrals};
    use crate::mesh::box_mesh;

    /// Leaving out the remainders of coplanar shared edges changes the field
    /// (value and spatial gradient) by no more than the quadrature's error:
    /// with the expansions off, it is the plain sum of the faces' full integrals (the near ones; solid
    /// angles beyond the near radius), at points on, near and off
    /// a subdivided box's faces, edges and corners. Why not to rounding: the
    /// two sides of an edge cut it into pieces from their own ends, so their
    /// quadratures err differently (by 7e-8 on the box's edge, where the
    /// field, now 1/4 to 6e-17, is exact). A remainder left out that does not
    /// cancel is a thousand times larger at the points 0.7 and 1.5 sigma off.
    #[test]
    fn coplanar_shared_edges_cancel() {
        let mut mesh = box_mesh(DVec3::ZERO, DVec3::new(1.0, 0.6, 0.4), 6);
        // A fold: one corner of the top face lifted, so that some shared
        // edges are not coplanar and keep their remainders.
        let top = mesh
            .positions
            .iter()
            .position(|p| (*p - DVec3::new(0.5, 0.3, 0.4)).length() < 0.06)
            .unwrap_or(0);
        mesh.positions[top].z += 0.01;
        let sigma = 0.02;
        let options = FieldOptions {
            beta: 1e9,
            ..FieldOptions::default()
        };
        let field = SmoothedWindingNumber::new(&mesh, sigma, options).unwrap();
        let cancelled: u32 = field.faces.iter().map(|f| f.cancelled.count_ones()).sum();
        let kept = 3 * field.faces.len() as u32 - cancelled;
        assert!(
            cancelled > 0 && kept > 0,
            "{cancelled} edges cancelled, {kept} kept"
        );
        let mut points = Vec::new();
        for f in (0..mesh.faces.len()).step_by(7) {
            let v = mesh.triangle(f);
            let c = (v[0] + v[1] + v[2]) / 3.0;
            let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
            points.extend([
                c,
                0.5 * (v[0] + v[1]),
                v[2],
                c + 1.5 * sigma * n,
                c - 0.7 * sigma * n,
            ]);
        }
        let samples = field.samples(&points);
        for (q, w) in points.iter().zip(samples) {
            let mut sum = FieldSample::default();
            for f in &field.faces {
                if field.is_near(f, *q) {
                    let t =
                        triangle_integrals(&field.kernel, &field.rule, &f.frame, *q, true, None);
                    sum.value += t.value;
                    sum.gradient -= f.frame.n * t.gauss;
                } else {
                    sum.value += solid_angle(&f.frame.v, *q) / (4.0 * PI);
                }
            }
            assert!(
                (w.value - sum.value).abs() < 1e-6,
                "q = {q}: {w:?} against {sum:?}"
            );
            // Gradients are of order 1 / sigma.
            let tolerance = 1e-6 / sigma;
            assert!(
                (w.gradient - sum.gradient).length() < tolerance,
                "q = {q}: {w:?} against {sum:?}"
            );
        }
    }
}
