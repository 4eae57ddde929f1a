//! Shape solve over the vertices the untangle guard has held (ours): where
//! the guard keeps vertices back, the field's target is out of reach (a
//! swallowed notch, faces a moving crease overruns), so their positions are
//! chosen by the hinge energy (E_sharp: feature hinges at their input
//! angle, smooth ones at the step start's), with rows that keep each face
//! a scaled and moved copy of its input face and a weak pull to where they
//! are; a face the solve squeezes below a floor gets its corners back. The relaxation there only evens the faces out; in a swallowed notch
//! it left the walls folded into a spike (featuretype at +2%: 15.4 degrees
//! mean over the S-shaped step's 40 swallowed floor-crease edges, 2.6 with
//! this solve).

use crate::least_squares::{JacobianPattern, SolveError};
use crate::least_squares::{LeastSquares, LmOptions, levenberg_marquardt};
use crate::mesh::{Topology, TriMesh};
use crate::offset::energy::sharp::{self, Hinge};
use crate::offset::params::SharpResidual;
use crate::offset::sliver_repair::face_min_angle;
use glam::DVec3;
use serde::Serialize;

/// Options of [`solve_held_shape`].
#[derive(Clone, Copy, Debug)]
pub struct HeldShapeOptions {
    /// Levenberg–Marquardt iterations. Default 20.
    pub iterations: usize,
    /// Weight of a vertex's pull to its start, per mean edge length of the
    /// region, against a hinge's angle error in radians. Default 0.01.
    pub stay_weight: f64,
    /// Weight of a face's departure from a scaled copy of its rest face
    /// (what is left of its edges after the best scaling of the rest edges,
    /// over the rest size; a turned face departs too, by about the sine of
    /// the turn), against a hinge's angle error in radians: the hinges
    /// alone are indifferent to a face squeezed to no width. Default 0.1.
    pub shape_weight: f64,
    /// A face the solve leaves with a smaller angle than this (degrees)
    /// and than it had before gets its corners back, for a few rounds
    /// (0: never). Default 1: without it the solve squeezed faces the
    /// sliver repair could not mend (fandisk at -2%: min angle 2.9 ->
    /// 0.002 degrees); at 10, the sliver repair's angle, it undid much of
    /// what the solve is for (the nut at -2%: dihedral mean 2.740 instead
    /// of 0.790, featuretype at +2% 1.099).
    pub min_angle_deg: f64,
}

impl Default for HeldShapeOptions {
    fn default() -> Self {
        Self {
            iterations: 20,
            stay_weight: 0.01,
            shape_weight: 0.1,
            min_angle_deg: 1.0,
        }
    }
}

/// What [`solve_held_shape`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct HeldShapeReport {
    /// Vertices that could move.
    pub vertices: usize,
    /// Hinges with a corner among them.
    pub hinges: usize,
    /// Sum of the squared hinge residuals (radians or cosines) before.
    pub hinge_energy_before: f64,
    /// The same after, the put-back included (before the step's guard).
    pub hinge_energy_after: f64,
    /// Levenberg–Marquardt iterations run.
    pub iterations: usize,
    /// Vertices put back because a face of theirs fell below
    /// [`HeldShapeOptions::min_angle_deg`].
    pub put_back: usize,
}

/// Moves the vertices flagged in `region` (one flag per vertex of `mesh`)
/// so that the hinges touching them come closer to their rest values and
/// their faces stay near scaled copies of the rest faces; the other
/// vertices stay. Then a face left below
/// [`HeldShapeOptions::min_angle_deg`] (and below its angle before) gets
/// its corners back.
///
/// - `mesh`: the positions to change; `topo`: its connectivity.
/// - `rest`: the `|V|` positions whose face shapes the faces keep up to
///   scale (the input's).
/// - `hinges`: the hinges of `mesh` with their rest values (those without a
///   corner in `region` are skipped); `kind` says how they are measured.
///
/// Errors: a linear solve failed.
pub fn solve_held_shape(
    mesh: &mut TriMesh,
    topo: &Topology,
    rest: &[DVec3],
    hinges: &[Hinge],
    kind: SharpResidual,
    region: &[bool],
    options: &HeldShapeOptions,
) -> Result<HeldShapeReport, SolveError> {
    if options.iterations == 0 {
        return Ok(HeldShapeReport::default());
    }
    let Some(mut problem) = HeldShape::new(mesh, topo, rest, hinges, kind, region, options) else {
        return Ok(HeldShapeReport::default());
    };
    let (vertices, start, length) = (
        problem.vertices.clone(),
        problem.start.clone(),
        problem.length,
    );
    let mut x: Vec<f64> = start.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let lm = LmOptions {
        max_iterations: options.iterations,
        radius: 0.5 * length,
        max_radius: 0.5 * length,
        keep_jacobian_gain: f64::INFINITY,
        ..LmOptions::default()
    };
    let report = levenberg_marquardt(&mut problem, &mut x, &lm, &mut |_| true)?;
    let before_mesh = mesh.clone();
    for (k, &v) in vertices.iter().enumerate() {
        mesh.positions[v as usize] = DVec3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
    }
    let put_back = put_back_squeezed(mesh, &before_mesh, topo, &vertices, options.min_angle_deg);
    let mut hinge_energy = |at: &[DVec3]| {
        let mut r = Vec::new();
        let x: Vec<f64> = at.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        problem.residuals(&x, &mut r);
        r.iter()
            .take(problem.hinges.len())
            .map(|r| r * r)
            .sum::<f64>()
    };
    let now: Vec<DVec3> = vertices
        .iter()
        .map(|&v| mesh.positions[v as usize])
        .collect();
    let (before, after) = (hinge_energy(&start), hinge_energy(&now));
    Ok(HeldShapeReport {
        vertices: vertices.len(),
        hinges: problem.hinges.len(),
        hinge_energy_before: before,
        hinge_energy_after: after,
        iterations: report.iterations,
        put_back,
    })
}

/// Most rounds of [`put_back_squeezed`]: each can squeeze a neighbour of a
/// face it mends.
const PUT_BACK_ROUNDS: usize = 8;

/// Puts the corners of every face around `vertices` whose smallest angle
/// fell below `min_angle_deg` and below its own in `before` back where
/// `before` has them, for up to [`PUT_BACK_ROUNDS`] rounds; returns how
/// many vertices went back.
fn put_back_squeezed(
    mesh: &mut TriMesh,
    before: &TriMesh,
    topo: &Topology,
    vertices: &[u32],
    min_angle_deg: f64,
) -> usize {
    if min_angle_deg <= 0.0 {
        return 0;
    }
    let mut faces: Vec<usize> = vertices
        .iter()
        .flat_map(|&v| topo.vertex_faces(v as usize).iter().map(|&f| f as usize))
        .collect();
    faces.sort_unstable();
    faces.dedup();
    let mut back = vec![false; mesh.num_vertices()];
    for _ in 0..PUT_BACK_ROUNDS {
        let squeezed: Vec<usize> = faces
            .iter()
            .copied()
            .filter(|&f| {
                let now = face_min_angle(mesh, f);
                now < min_angle_deg && now < face_min_angle(before, f)
            })
            .collect();
        if squeezed.is_empty() {
            break;
        }
        for f in squeezed {
            for v in mesh.faces[f] {
                let v = v as usize;
                if mesh.positions[v] != before.positions[v] {
                    mesh.positions[v] = before.positions[v];
                    back[v] = true;
                }
            }
        }
    }
    back.iter().filter(|&&b| b).count()
}

/// A face's shape rows: its three edge vectors (`b - a`, `c - b`, `a - c`)
/// less their best multiple of the rest edges, over the rest size; linear
/// in the corners, so the rows are a constant matrix.
struct FaceShape {
    corners: [u32; 3],
    /// Row `3 e + i` (edge `e`, coordinate `i`) against corner `k`'s
    /// coordinate `j`: `d[3 e + i][3 k + j]`.
    d: [[f64; 9]; 9],
}

impl FaceShape {
    /// `None` for a face degenerate at rest or with an index past `rest`.
    fn new(corners: [u32; 3], rest: &[DVec3], weight: f64) -> Option<Self> {
        let p = corners.map(|v| rest.get(v as usize).copied());
        let [Some(a), Some(b), Some(c)] = p else {
            return None;
        };
        let e: Vec<f64> = [b - a, c - b, a - c]
            .iter()
            .flat_map(|v| v.to_array())
            .collect();
        let e2: f64 = e.iter().map(|x| x * x).sum();
        if e2 <= 0.0 || !e2.is_finite() {
            return None;
        }
        // Projection off the rest edges, then the edge operator: edge m
        // runs from corner m to corner m + 1.
        let scale = weight / e2.sqrt();
        let mut d = [[0.0; 9]; 9];
        for (r, row) in d.iter_mut().enumerate() {
            for m in 0..3 {
                for i in 0..3 {
                    let col = 3 * m + i;
                    let p = f64::from(u8::from(r == col)) - e[r] * e[col] / e2;
                    // Edge m = corner (m + 1) - corner m.
                    row[3 * ((m + 1) % 3) + i] += scale * p;
                    row[3 * m + i] -= scale * p;
                }
            }
        }
        Some(Self { corners, d })
    }

    /// The rows' values with the corners at `positions` (one per vertex).
    fn rows(&self, positions: &[DVec3]) -> [f64; 9] {
        let x = self.corners.map(|v| positions[v as usize]);
        self.d
            .map(|row| (0..9).map(|c| row[c] * x[c / 3][c % 3]).sum::<f64>())
    }
}

/// Hinge rows, shape rows, then three stay rows per region vertex.
struct HeldShape {
    /// Every vertex's position; the region's are overwritten from `x`.
    positions: Vec<DVec3>,
    /// The region's vertices, in unknown order.
    vertices: Vec<u32>,
    /// Per vertex, its unknowns' index in `vertices` (`u32::MAX`: fixed).
    column: Vec<u32>,
    /// The hinges with a corner in the region.
    hinges: Vec<Hinge>,
    /// The faces with a corner in the region.
    shapes: Vec<FaceShape>,
    kind: SharpResidual,
    /// The region's positions before the solve.
    start: Vec<DVec3>,
    /// Mean length of the edges with an end in the region.
    length: f64,
    /// Weight of a stay row per unit of move.
    stay: f64,
}

impl HeldShape {
    /// The problem over the vertices flagged in `region` (see
    /// [`solve_held_shape`]); `None` when none is.
    fn new(
        mesh: &TriMesh,
        topo: &Topology,
        rest: &[DVec3],
        hinges: &[Hinge],
        kind: SharpResidual,
        region: &[bool],
        options: &HeldShapeOptions,
    ) -> Option<Self> {
        let inside = |v: u32| region.get(v as usize).copied().unwrap_or(false);
        let vertices: Vec<u32> = (0..mesh.num_vertices() as u32)
            .filter(|&v| inside(v))
            .collect();
        if vertices.is_empty() {
            return None;
        }
        let mut column = vec![u32::MAX; mesh.num_vertices()];
        for (k, &v) in vertices.iter().enumerate() {
            column[v as usize] = k as u32;
        }
        let hinges: Vec<Hinge> = hinges
            .iter()
            .filter(|h| [h.a, h.b, h.c, h.d].into_iter().any(inside))
            .copied()
            .collect();
        let shapes: Vec<FaceShape> = mesh
            .faces
            .iter()
            .filter(|f| f.iter().any(|&v| inside(v)))
            .filter_map(|&f| FaceShape::new(f, rest, options.shape_weight))
            .collect();
        let (mut length, mut count) = (0.0, 0usize);
        for e in 0..topo.num_edges() {
            let [a, b] = topo.edge(e);
            if inside(a) || inside(b) {
                length += (mesh.positions[a as usize] - mesh.positions[b as usize]).length();
                count += 1;
            }
        }
        // A region of coincident vertices has no scale of its own: unit length.
        let length = Some(length / count.max(1) as f64)
            .filter(|l| *l > 0.0 && l.is_finite())
            .unwrap_or(1.0);
        let start = vertices
            .iter()
            .map(|&v| mesh.positions[v as usize])
            .collect();
        Some(Self {
            positions: mesh.positions.clone(),
            vertices,
            column,
            hinges,
            shapes,
            kind,
            start,
            length,
            stay: options.stay_weight / length,
        })
    }

    fn load(&mut self, x: &[f64]) {
        for (k, &v) in self.vertices.iter().enumerate() {
            self.positions[v as usize] = DVec3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2]);
        }
    }

    fn free(&self, v: u32) -> Option<u32> {
        self.column
            .get(v as usize)
            .copied()
            .filter(|&c| c != u32::MAX)
    }
}

impl LeastSquares for HeldShape {
    fn groups(&self) -> Vec<std::ops::Range<usize>> {
        (0..self.vertices.len()).map(|k| 3 * k..3 * k + 3).collect()
    }

    fn pattern(&self) -> JacobianPattern {
        let mut p = JacobianPattern::new(3 * self.vertices.len());
        for h in &self.hinges {
            p.push_row(
                [h.a, h.b, h.c, h.d]
                    .into_iter()
                    .filter_map(|v| self.free(v))
                    .flat_map(|c| [3 * c, 3 * c + 1, 3 * c + 2]),
            );
        }
        for f in &self.shapes {
            for _ in 0..9 {
                p.push_row(
                    f.corners
                        .iter()
                        .filter_map(|&v| self.free(v))
                        .flat_map(|c| [3 * c, 3 * c + 1, 3 * c + 2]),
                );
            }
        }
        for c in 0..3 * self.vertices.len() as u32 {
            p.push_row([c]);
        }
        p
    }

    fn residuals(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.load(x);
        out.clear();
        out.extend(
            self.hinges
                .iter()
                .map(|h| sharp::residual(h, &self.positions, self.kind)),
        );
        for f in &self.shapes {
            out.extend(f.rows(&self.positions));
        }
        for (k, s) in self.start.iter().enumerate() {
            for (i, si) in s.to_array().into_iter().enumerate() {
                out.push(self.stay * (x[3 * k + i] - si));
            }
        }
    }

    fn jacobian(&mut self, x: &[f64], out: &mut Vec<f64>) {
        self.load(x);
        out.clear();
        for h in &self.hinges {
            let g = sharp::gradient(h, &self.positions, self.kind);
            for (v, g) in [h.a, h.b, h.c, h.d].into_iter().zip(g) {
                if self.free(v).is_some() {
                    out.extend([g.x, g.y, g.z]);
                }
            }
        }
        for f in &self.shapes {
            for row in &f.d {
                for (k, &v) in f.corners.iter().enumerate() {
                    if self.free(v).is_some() {
                        out.extend(&row[3 * k..3 * k + 3]);
                    }
                }
            }
        }
        out.extend(std::iter::repeat_n(self.stay, 3 * self.vertices.len()));
    }

    fn damping_rows(&self) -> usize {
        self.hinges.len()
    }

    fn converged(&self, _r: &[f64]) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;

    /// A unit box of `n` segments per edge with its topology and hinges
    /// (rest: the box's own angles and faces).
    struct BoxCase {
        mesh: TriMesh,
        topo: Topology,
        hinges: Vec<Hinge>,
    }

    impl BoxCase {
        fn new(n: u32) -> Self {
            let mesh = box_mesh(DVec3::splat(-0.5), DVec3::splat(0.5), n);
            let topo = Topology::new(&mesh);
            let hinges = sharp::hinges(&mesh, &topo, SharpResidual::Angle);
            Self { mesh, topo, hinges }
        }

        /// [`solve_held_shape`] on `mesh` (a moved copy of the box).
        fn solve(
            &self,
            mesh: &mut TriMesh,
            region: &[bool],
            options: &HeldShapeOptions,
        ) -> HeldShapeReport {
            let rest = &self.mesh.positions;
            let kind = SharpResidual::Angle;
            solve_held_shape(mesh, &self.topo, rest, &self.hinges, kind, region, options).unwrap()
        }
    }

    fn nearest(mesh: &TriMesh, p: DVec3) -> usize {
        (0..mesh.num_vertices())
            .min_by(|&a, &b| {
                (mesh.positions[a].distance(p)).total_cmp(&mesh.positions[b].distance(p))
            })
            .unwrap()
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        let case = BoxCase::new(3);
        let (mut mesh, topo) = (case.mesh.clone(), &case.topo);
        // Off the box, so that no hinge sits at its rest.
        for (k, p) in mesh.positions.iter_mut().enumerate() {
            let t = k as f64;
            *p += 0.02 * DVec3::new(t.sin(), (1.7 * t).cos(), (2.3 * t).sin());
        }
        let mut region = vec![false; mesh.num_vertices()];
        region[nearest(&mesh, DVec3::new(0.5, 0.5, 0.5))] = true;
        region[nearest(&mesh, DVec3::new(0.5, 0.17, 0.5))] = true;
        topo.grow_rings(&mut region, 1);
        let options = HeldShapeOptions {
            stay_weight: 0.05,
            shape_weight: 0.3,
            ..HeldShapeOptions::default()
        };
        let rest = &case.mesh.positions;
        let kind = SharpResidual::Angle;
        let mut problem =
            HeldShape::new(&mesh, topo, rest, &case.hinges, kind, &region, &options).unwrap();
        assert!(!problem.shapes.is_empty() && !problem.hinges.is_empty());
        let x: Vec<f64> = problem.start.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let pattern = problem.pattern();
        let mut jac = Vec::new();
        problem.jacobian(&x, &mut jac);
        assert_eq!(jac.len(), pattern.nnz());
        let mut r0 = Vec::new();
        problem.residuals(&x, &mut r0);
        assert_eq!(r0.len(), pattern.num_rows());
        let h = 1e-7;
        let mut worst: f64 = 0.0;
        for c in 0..x.len() {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[c] += h;
            xm[c] -= h;
            let (mut rp, mut rm) = (Vec::new(), Vec::new());
            problem.residuals(&xp, &mut rp);
            problem.residuals(&xm, &mut rm);
            for row in 0..pattern.num_rows() {
                let fd = (rp[row] - rm[row]) / (2.0 * h);
                let analytic = (pattern.row_ptr[row]..pattern.row_ptr[row + 1])
                    .find(|&k| pattern.cols[k] as usize == c)
                    .map_or(0.0, |k| jac[k]);
                worst = worst.max((fd - analytic).abs());
            }
        }
        // Hinge rows are O(1 / edge) per unit move; central differences at
        // 1e-7 are good to about 1e-6 there.
        assert!(worst < 1e-5, "largest mismatch {worst}");
    }

    #[test]
    fn a_bent_box_edge_gets_its_angles_back_and_only_the_region_moves() {
        let case = BoxCase::new(6);
        let (mut mesh, topo, hinges) = (case.mesh.clone(), &case.topo, &case.hinges);
        // A vertex inside the box edge x = y = 0.5, pushed out diagonally:
        // the edge's dihedral angles there and on its faces break.
        let v = nearest(&mesh, DVec3::new(0.5, 0.5, 0.0));
        mesh.positions[v] += DVec3::new(0.04, 0.04, 0.0);
        let energy = |m: &TriMesh| {
            hinges
                .iter()
                .map(|h| sharp::residual(h, &m.positions, SharpResidual::Angle).powi(2))
                .sum::<f64>()
        };
        let mut region = vec![false; mesh.num_vertices()];
        region[v] = true;
        topo.grow_rings(&mut region, 1);
        let before = mesh.clone();
        let report = case.solve(&mut mesh, &region, &HeldShapeOptions::default());
        assert!(
            energy(&mesh) < 0.01 * energy(&before),
            "{} -> {}",
            energy(&before),
            energy(&mesh)
        );
        assert!(report.hinge_energy_after < 0.01 * report.hinge_energy_before);
        assert_eq!(report.vertices, region.iter().filter(|&&r| r).count());
        for (u, _) in region.iter().enumerate().filter(|(_, inside)| !**inside) {
            assert_eq!(mesh.positions[u], before.positions[u], "vertex {u} moved");
        }
        // No iterations: nothing moves.
        let mut off = before.clone();
        let options = HeldShapeOptions {
            iterations: 0,
            ..HeldShapeOptions::default()
        };
        case.solve(&mut off, &region, &options);
        assert_eq!(off.positions, before.positions);
    }

    #[test]
    fn a_face_squeezed_flat_in_its_plane_widens_again_with_the_shape_rows() {
        // Within a flat face every hinge is at rest, so only the shape rows
        // see a vertex pushed almost onto its neighbours' chord.
        let case = BoxCase::new(6);
        let (mut mesh, topo, rest) = (case.mesh.clone(), &case.topo, &case.mesh.positions);
        let v = nearest(&mesh, DVec3::new(0.0, 0.0, 0.5));
        let ring = topo.vertex_neighbors(v).to_vec();
        let spacing = rest[v].distance(rest[ring[0] as usize]);
        mesh.positions[v] += DVec3::new(0.9 * spacing, 0.0, 0.0);
        let min_angle = |m: &TriMesh| {
            topo.vertex_faces(v)
                .iter()
                .map(|&f| face_min_angle(m, f as usize))
                .fold(f64::INFINITY, f64::min)
        };
        let mut region = vec![false; mesh.num_vertices()];
        region[v] = true;
        let squeezed = min_angle(&mesh);
        for (weight, widens) in [(0.0, false), (0.1, true)] {
            let mut m = mesh.clone();
            let options = HeldShapeOptions {
                shape_weight: weight,
                ..HeldShapeOptions::default()
            };
            case.solve(&mut m, &region, &options);
            let after = min_angle(&m);
            assert_eq!(
                after > squeezed + 10.0,
                widens,
                "weight {weight}: {squeezed} -> {after}"
            );
        }
    }

    #[test]
    fn a_face_the_solve_squeezes_gets_its_corners_back_and_a_fair_move_stays() {
        let case = BoxCase::new(6);
        let (before, topo) = (case.mesh.clone(), &case.topo);
        let v = nearest(&before, DVec3::new(0.0, 0.0, 0.5));
        let u = nearest(&before, DVec3::new(1.0 / 3.0, -1.0 / 3.0, 0.5));
        let spacing =
            before.positions[v].distance(before.positions[topo.vertex_neighbors(v)[0] as usize]);
        let mut mesh = before.clone();
        // `v` almost onto a neighbour's chord, `u` a little within its ring.
        mesh.positions[v] += DVec3::new(0.9 * spacing, 0.0, 0.0);
        mesh.positions[u] += DVec3::new(0.05 * spacing, 0.0, 0.0);
        let moved = mesh.clone();
        assert_eq!(
            put_back_squeezed(&mut mesh, &before, topo, &[v as u32, u as u32], 10.0),
            1
        );
        assert_eq!(mesh.positions[v], before.positions[v]);
        assert_eq!(mesh.positions[u], moved.positions[u]);
        // With no floor, both stay.
        let mut kept = moved.clone();
        assert_eq!(
            put_back_squeezed(&mut kept, &before, topo, &[v as u32, u as u32], 0.0),
            0
        );
        assert_eq!(kept.positions, moved.positions);
    }

    #[test]
    fn the_shape_rows_vanish_on_scaled_copies_and_measure_the_rest() {
        let rest = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.2, 0.1),
            DVec3::new(0.3, 0.8, -0.2),
        ];
        let weight = 0.7;
        let f = FaceShape::new([0, 1, 2], &rest, weight).unwrap();
        let shift = DVec3::new(3.0, -1.0, 2.0);
        for p in [rest, rest.map(|q| 0.25 * q + shift)] {
            let r = f.rows(&p);
            assert!(r.iter().all(|v| v.abs() < 1e-12), "{r:?}");
        }
        // Elsewhere: the edges less their best multiple of the rest edges,
        // written out here, over the rest size.
        let p = [
            DVec3::new(0.1, -0.3, 0.2),
            DVec3::new(0.9, 0.5, 0.0),
            DVec3::new(0.2, 0.4, 0.6),
        ];
        let edges = |c: [DVec3; 3]| [c[1] - c[0], c[2] - c[1], c[0] - c[2]];
        let (e, q) = (edges(rest), edges(p));
        let e2: f64 = e.iter().map(|v| v.length_squared()).sum();
        let best: f64 = e.iter().zip(&q).map(|(a, b)| a.dot(*b)).sum::<f64>() / e2;
        let expected: Vec<f64> = e
            .iter()
            .zip(&q)
            .flat_map(|(a, b)| ((*b - best * *a) * weight / e2.sqrt()).to_array())
            .collect();
        let r = f.rows(&p);
        for (got, want) in r.iter().zip(&expected) {
            assert!((got - want).abs() < 1e-12, "{r:?} against {expected:?}");
        }
        assert!(expected.iter().any(|v| v.abs() > 0.05));
    }

    #[test]
    fn a_face_already_thin_goes_back_only_where_the_solve_made_it_thinner() {
        let case = BoxCase::new(6);
        let topo = &case.topo;
        let v = nearest(&case.mesh, DVec3::new(0.0, 0.0, 0.5));
        // The grid's spacing: `v` slides towards its neighbour at +x.
        let spacing = 1.0 / 6.0;
        // Before the solve `v` already squeezes faces below the floor.
        let mut before = case.mesh.clone();
        before.positions[v] += DVec3::new(0.9 * spacing, 0.0, 0.0);
        for (further, goes_back) in [(0.05, true), (-0.3, false)] {
            let mut mesh = before.clone();
            mesh.positions[v] += DVec3::new(further * spacing, 0.0, 0.0);
            let moved = mesh.positions[v];
            let back = put_back_squeezed(&mut mesh, &before, topo, &[v as u32], 10.0);
            assert_eq!(back == 1, goes_back, "moved by {further}");
            let want = if goes_back {
                before.positions[v]
            } else {
                moved
            };
            assert_eq!(mesh.positions[v], want);
        }
    }
}
