//! Carrying the surface along with its creases (ours): the tangential part
//! of a step's start for the vertices off the feature lines.
//!
//! The mitered start moves a smooth vertex along its normal only, while the
//! creases around its patch move sideways too: offset inward, a bolt hole's
//! rims both slide into the hole along its axis (by `d` each: the prepared
//! flange's holes, 8 high, are 4.8 high at -2%, d = 1.6), so the cylinder's
//! first row of vertices is left behind and only the relaxation's few passes
//! a step drag it along. There the first row ended 0.14 from its rim
//! instead of 0.3 (its 0.5 squeezed evenly), and the faces between tilted
//! by up to 6 degrees against the plane. Here every free vertex also takes
//! the tangential part of the harmonic extension of what the other vertices
//! move beyond a normal move: a patch is stretched or squeezed smoothly
//! between its moving borders.

use crate::mesh::Topology;
use crate::offset::relax::VertexRole;
use glam::DVec3;
use rayon::prelude::*;

/// Conjugate-gradient iterations at most for the extension.
const MAX_ITERATIONS: usize = 2000;

/// Relative residual at which the extension stops: the moves it carries
/// are a step's, so 1e-4 of them is far below what the field resolves.
const TOLERANCE: f64 = 1e-4;

/// What [`carry_tangential`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TangentialStart {
    /// Free vertices given a tangential move.
    pub moved: usize,
    /// Conjugate-gradient iterations used (the largest of the three axes).
    pub iterations: usize,
    /// The largest tangential move.
    pub max_move: f64,
}

/// Adds to each free vertex of `start` (per `roles`, the relaxation's roles
/// over `topo`) the tangential part, about `normals[v]` (unit vertex
/// normals of the mesh at `positions`, the step's), of the harmonic
/// extension over the free vertices (cotangent weights) of what the others
/// move beyond a normal move: `excess(v, b)` for a free vertex `v` and its
/// neighbour `b` that is not free, `b`'s move minus the step's distance
/// along the normal of its sheet on `v`'s side. Why beyond a normal move:
/// on a curved patch the borders' normal moves point other ways than the
/// interior's normals, and carrying them would shift the interior sideways
/// by their difference. Free vertices of a component with no other vertex
/// keep their start.
pub fn carry_tangential(
    topo: &Topology,
    roles: &[VertexRole],
    positions: &[DVec3],
    normals: &[Option<DVec3>],
    excess: &dyn Fn(usize, usize) -> DVec3,
    start: &mut [DVec3],
) -> TangentialStart {
    let n = start.len().min(topo.num_vertices());
    let free: Vec<bool> = (0..n)
        .map(|v| roles.get(v) == Some(&VertexRole::Free))
        .collect();
    let extension = harmonic_extension(topo, positions, &free, excess);
    let mut report = TangentialStart {
        iterations: extension.1,
        ..Default::default()
    };
    for v in 0..n {
        let (true, Some(h), Some(Some(normal))) = (free[v], extension.0[v], normals.get(v)) else {
            continue;
        };
        let tangential = h - *normal * h.dot(*normal);
        start[v] += tangential;
        report.moved += 1;
        report.max_move = report.max_move.max(tangential.length());
    }
    report
}

/// The harmonic extension into the `free` vertices of the values
/// `value(v, b)` that each free `v` sees at its neighbours `b` that are not
/// free (cotangent weights at `positions`, [`edge_weight`]), by conjugate
/// gradients per axis with a Jacobi preconditioner; `None` at a free vertex
/// whose component holds no fixed vertex. Sums run in vertex order, so the
/// result does not depend on the thread count.
fn harmonic_extension(
    topo: &Topology,
    positions: &[DVec3],
    free: &[bool],
    value: &dyn Fn(usize, usize) -> DVec3,
) -> (Vec<Option<DVec3>>, usize) {
    let n = free.len();
    // Free vertices reached from a fixed one (the others have no boundary
    // value and would make the system singular).
    let mut anchored = vec![false; n];
    let mut stack: Vec<usize> = (0..n)
        .filter(|&v| !free[v] && topo.vertex_neighbors(v).iter().any(|&w| free[w as usize]))
        .collect();
    while let Some(v) = stack.pop() {
        for &w in topo.vertex_neighbors(v) {
            let w = w as usize;
            if w < n && free[w] && !anchored[w] {
                anchored[w] = true;
                stack.push(w);
            }
        }
    }
    let unknowns: Vec<usize> = (0..n).filter(|&v| anchored[v]).collect();
    let mut index = vec![usize::MAX; n];
    for (i, &v) in unknowns.iter().enumerate() {
        index[v] = i;
    }
    // Each unknown's neighbours, with their unknown index (or none) and
    // the edge's weight, in `vertex_neighbors` order.
    let neighbours: Vec<Vec<(usize, usize, f64)>> = unknowns
        .iter()
        .map(|&v| {
            topo.vertex_neighbors(v)
                .iter()
                .map(|&w| {
                    let w = w as usize;
                    let weight = topo
                        .find_edge(v as u32, w as u32)
                        .map_or(MIN_WEIGHT, |e| edge_weight(topo, positions, e));
                    (w, index.get(w).copied().unwrap_or(usize::MAX), weight)
                })
                .collect()
        })
        .collect();
    let diagonal: Vec<f64> = neighbours
        .iter()
        .map(|n| n.iter().map(|&(_, _, w)| w).sum())
        .collect();
    // Each row on its own (no sum across rows), so in parallel and still the
    // same on any thread count.
    let apply = |x: &[f64], out: &mut [f64]| {
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let mut s = diagonal[i] * x[i];
            for &(_, j, w) in &neighbours[i] {
                if j != usize::MAX {
                    s -= w * x[j];
                }
            }
            *o = s;
        });
    };
    let m = unknowns.len();
    let mut solution = vec![DVec3::ZERO; m];
    let mut iterations = 0;
    let boundary: Vec<DVec3> = unknowns
        .iter()
        .zip(&neighbours)
        .map(|(&v, n)| {
            n.iter()
                .filter(|&&(w, _, _)| !free[w])
                .map(|&(w, _, weight)| value(v, w) * weight)
                .sum()
        })
        .collect();
    for axis in 0..3 {
        let b: Vec<f64> = boundary.iter().map(|x| x[axis]).collect();
        let (x, used) = conjugate_gradients(&apply, &b, &diagonal);
        iterations = iterations.max(used);
        for (s, xi) in solution.iter_mut().zip(x) {
            s[axis] = xi;
        }
    }
    let mut out = vec![None; n];
    for (i, &v) in unknowns.iter().enumerate() {
        out[v] = Some(solution[i]);
    }
    (out, iterations)
}

/// The cotangent weight of edge `e` at `positions`, `(cot a + cot b) / 2`
/// over the corners facing it, at least [`MIN_WEIGHT`]. Why not uniform
/// weights: they spread a patch's vertices as if its edges were all alike,
/// so on a graded mesh the extension of an even squeeze is not even.
fn edge_weight(topo: &Topology, positions: &[DVec3], e: usize) -> f64 {
    let [a, b] = topo.edge(e);
    let mut sum = 0.0;
    for &f in topo.edge_faces(e) {
        let Some(c) = topo.opposite_vertex(f as usize, e) else {
            continue;
        };
        let (Some(&pa), Some(&pb), Some(&pc)) = (
            positions.get(a as usize),
            positions.get(b as usize),
            positions.get(c as usize),
        ) else {
            continue;
        };
        let (u, w) = (pa - pc, pb - pc);
        let sin = u.cross(w).length();
        if sin > 0.0 {
            sum += 0.5 * u.dot(w) / sin;
        }
    }
    sum.max(MIN_WEIGHT)
}

/// Smallest edge weight: an obtuse pair of corners (negative cotangents)
/// must not make the system indefinite.
const MIN_WEIGHT: f64 = 1e-3;

/// Solves `A x = b` for the symmetric positive definite `A` given by
/// `apply`, preconditioned by its diagonal `diagonal`, from `x = 0`.
fn conjugate_gradients(
    apply: &dyn Fn(&[f64], &mut [f64]),
    b: &[f64],
    diagonal: &[f64],
) -> (Vec<f64>, usize) {
    let m = b.len();
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
    let mut x = vec![0.0; m];
    let mut r = b.to_vec();
    let b_norm = dot(b, b).sqrt();
    if b_norm == 0.0 {
        return (x, 0);
    }
    let mut z: Vec<f64> = r.iter().zip(diagonal).map(|(r, d)| r / d).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; m];
    for it in 0..MAX_ITERATIONS {
        apply(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            return (x, it);
        }
        let alpha = rz / pap;
        for i in 0..m {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        if dot(&r, &r).sqrt() <= TOLERANCE * b_norm {
            return (x, it + 1);
        }
        for i in 0..m {
            z[i] = r[i] / diagonal[i];
        }
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..m {
            p[i] = z[i] + beta * p[i];
        }
    }
    (x, MAX_ITERATIONS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{TriMesh, icosphere};
    use crate::offset::relax::vertex_roles;

    /// An `n` x `n` grid of unit squares in z = 0, each split along the same
    /// diagonal, so that every interior vertex has six neighbours and a linear
    /// function is harmonic for the uniform graph Laplacian.
    fn grid(n: u32) -> TriMesh {
        let id = |i: u32, j: u32| i * (n + 1) + j;
        let positions = (0..=n)
            .flat_map(|i| (0..=n).map(move |j| DVec3::new(j as f64, i as f64, 0.0)))
            .collect();
        let faces = (0..n)
            .flat_map(|i| {
                (0..n).flat_map(move |j| {
                    [
                        [id(i, j), id(i, j + 1), id(i + 1, j + 1)],
                        [id(i, j), id(i + 1, j + 1), id(i + 1, j)],
                    ]
                })
            })
            .collect();
        TriMesh::new(positions, faces)
    }

    /// Carries `mesh`'s interior (its vertices off the boundary) along with
    /// a boundary moved by `border`, the interior lifted by `lift` along z as
    /// a mitered start lifts a smooth vertex; the carried start and the report.
    fn carry_with_border(
        mesh: &TriMesh,
        border: impl Fn(DVec3) -> DVec3,
        lift: f64,
    ) -> (Vec<DVec3>, TangentialStart) {
        let topo = Topology::new(mesh);
        let boundary: Vec<bool> = (0..topo.num_edges())
            .map(|e| topo.is_boundary_edge(e))
            .collect();
        let roles = vertex_roles(&mesh.positions, &topo, &boundary);
        let mut start: Vec<DVec3> = mesh
            .positions
            .iter()
            .zip(&roles)
            .map(|(p, r)| match r {
                VertexRole::Free => *p + DVec3::Z * lift,
                _ => border(*p),
            })
            .collect();
        let moved = start.clone();
        let excess = |_v: usize, b: usize| moved[b] - mesh.positions[b] - DVec3::Z * lift;
        let normals = mesh.vertex_normals();
        let report = carry_tangential(
            &topo,
            &roles,
            &mesh.positions,
            &normals,
            &excess,
            &mut start,
        );
        (start, report)
    }

    /// The farthest any vertex of `start` is from `map` of its place in `mesh`.
    fn farthest_from(mesh: &TriMesh, start: &[DVec3], map: impl Fn(DVec3) -> DVec3) -> f64 {
        mesh.positions
            .iter()
            .zip(start)
            .map(|(p, s)| (map(*p) - *s).length())
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_patch_squeezed_by_its_border_follows_it_evenly() {
        // The border squeezes the patch to 0.6 of its width about x = 6 and
        // lifts it by 0.1.
        let mesh = grid(12);
        let squeeze = |p: DVec3| DVec3::new(6.0 + 0.6 * (p.x - 6.0), p.y, 0.1);
        let (start, report) = carry_with_border(&mesh, squeeze, 0.1);
        assert_eq!(report.moved, 11 * 11);
        // The border's linear map, up to the solver's tolerance (measured
        // 7.6e-5 of moves up to 2).
        let worst = farthest_from(&mesh, &start, squeeze);
        assert!(worst < 1e-3, "{worst}");
        // The interior columns x = 1 and x = 11 move by 0.4 * 5.
        assert!((report.max_move - 2.0).abs() < 1e-3, "{report:?}");
    }

    #[test]
    fn a_graded_patch_follows_an_even_squeeze_evenly() {
        // Columns that narrow towards x = 0 (x = 12 (j / 12)^2): uniform
        // weights would pull the narrow columns apart; the cotangent
        // weights are exact for a linear map of a planar mesh.
        let mut mesh = grid(12);
        for p in &mut mesh.positions {
            p.x = 12.0 * (p.x / 12.0).powi(2);
        }
        let squeeze = |p: DVec3| DVec3::new(0.5 * p.x, p.y, 0.0);
        let (start, _) = carry_with_border(&mesh, squeeze, 0.0);
        // Measured 8.3e-4 (the diagonals' cotangents are 0, held at
        // MIN_WEIGHT); with uniform weights 0.93.
        let worst = farthest_from(&mesh, &start, squeeze);
        assert!(worst < 2e-3, "{worst}");
    }

    #[test]
    fn the_normal_part_of_the_border_moves_is_not_carried() {
        // The border lifted by 0.3, the interior by 0.1: what the border moves
        // beyond the interior is all along the normal, so nothing changes.
        let mesh = grid(6);
        let (start, report) = carry_with_border(&mesh, |p| p + DVec3::Z * 0.3, 0.1);
        assert!(report.max_move < 1e-12, "{report:?}");
        let lifted = |p: DVec3| {
            let border = p.x == 0.0 || p.x == 6.0 || p.y == 0.0 || p.y == 6.0;
            p + DVec3::Z * if border { 0.3 } else { 0.1 }
        };
        assert!(farthest_from(&mesh, &start, lifted) < 1e-12);
    }

    #[test]
    fn a_surface_without_creases_keeps_its_start() {
        let sphere = icosphere(2, 1.0);
        let topo = Topology::new(&sphere);
        let roles = vertex_roles(&sphere.positions, &topo, &vec![false; topo.num_edges()]);
        let grown: Vec<DVec3> = sphere.positions.iter().map(|p| *p * 1.1).collect();
        let mut start = grown.clone();
        let excess = |_v: usize, _b: usize| DVec3::X;
        let report = carry_tangential(
            &topo,
            &roles,
            &sphere.positions,
            &sphere.vertex_normals(),
            &excess,
            &mut start,
        );
        assert_eq!(report, TangentialStart::default());
        assert_eq!(start, grown);
    }
}
