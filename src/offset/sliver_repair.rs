//! Local repair of the slivers a step leaves (ours).
//!
//! The untangle guard holds some vertices back while their neighbours take
//! the whole step, and two free vertices can end up nearly on top of each
//! other (joint at +2%: an edge of 0.012 shrank to 0.001, a 0.6-degree
//! triangle, in the last step, after which no relaxation runs). Here the
//! faces below an angle are found, the vertices around them (a few rings)
//! get more relaxation passes with the same roles as
//! [`relax_and_project`](super::relax::relax_and_project)
//! (free vertices in their tangent plane and back onto the surface, feature
//! lines sliding, corners fixed), the free vertices of the slivers left are
//! moved to raise their smallest angles (`angle_smoothing.rs`), and the
//! result is kept for each connected cluster of the region whose worst angle
//! got better without more faces falling below the angle (else the angle
//! smoothing is tried alone there). A trial never turns a face over: the vertices of a face it
//! turns go back first. The caller then runs the untangle guard on the
//! change, so a repair never adds an intersection or a flipped face.

use super::angle_smoothing::raise_smallest_angles;
use super::relax::{LineSpacing, VertexRole, relax_region_and_project};
use crate::mesh::{Topology, TriMesh};
use crate::metrics::triangle_angles;
use glam::DVec3;
use serde::Serialize;

/// The repairs after each step's guard (the repair stage): more relaxation
/// and a shape solve where the guard held vertices, the sliver repair.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RepairOptions {
    /// Further Jacobi passes of that relaxation, after each step's own,
    /// for the vertices the untangle guard has held in an earlier step and
    /// their surroundings ([`crate::offset::HELD_RELAX_RINGS`] rings): where a step was
    /// shortened (a swallowed notch, a crease overrunning the faces ahead
    /// of it) the mesh is squeezed and folded, and the step's own passes
    /// do not spread it again; more passes everywhere turn the chords of
    /// curved rims and cost their dihedral angles (the prepared
    /// featuretype export at +2% with ten passes everywhere: counterbore
    /// rims 0.15 -> 0.41 degrees of the mean). 0 turns it off. Default 7
    /// (ten passes there; see docs/RESULTS.md for what it changed).
    pub held_relax_passes: usize,
    /// Levenberg–Marquardt iterations per step of the shape solve over the
    /// vertices the untangle guard has held and their
    /// [`crate::offset::HELD_SHAPE_RINGS`] ring (`offset/held_shape.rs`): there the hinge
    /// energy places them, with rows that keep each face a scaled copy of
    /// its input face, guarded like the step (not with `sharp` off, and
    /// the user's fixed parts stay). 0 turns it off.
    /// Default 20 (featuretype at +2%: dihedral mean 1.256 -> 0.913
    /// degrees, the nut at -2% 4.135 -> 0.790; see docs/RESULTS.md for
    /// the gallery).
    pub held_shape_iterations: usize,
    /// After each step (with `relax` on), faces whose smallest angle is below
    /// this many degrees get their neighbourhood relaxed again, guarded like
    /// the step (`offset/sliver_repair.rs`); 0 turns it off. Default 10.
    pub sliver_angle: f64,
}

impl Default for RepairOptions {
    fn default() -> Self {
        Self {
            held_relax_passes: 7,
            held_shape_iterations: 20,
            sliver_angle: 10.0,
        }
    }
}

/// What [`repair_slivers`] looks for and how far it reaches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliverRepairOptions {
    /// Faces whose smallest angle is below this (degrees) are repaired.
    /// Default 10, the metrics issue's minimum angle.
    pub min_angle_deg: f64,
    /// Rings of neighbours around a sliver's vertices that move with them.
    /// Default 3. On joint at +2% the final minimum angle was 7.4 degrees with
    /// 2 rings and 6 passes in one round, 9.0 with 4 rounds, and 10.5 with
    /// 3 rings and 8 passes (0.6 without the repair).
    pub rings: usize,
    /// Relaxation passes over the region per round. Default 8.
    pub passes: usize,
    /// Most times the repair is repeated around the slivers that remain, as
    /// long as each time improves the worst angle. Default 4.
    pub rounds: usize,
}

impl Default for SliverRepairOptions {
    fn default() -> Self {
        Self {
            min_angle_deg: 10.0,
            rings: 3,
            passes: 8,
            rounds: 4,
        }
    }
}

/// What [`repair_slivers`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SliverReport {
    /// Faces below the angle before the repair.
    pub slivers: usize,
    /// Faces below the angle after it (before the untangle guard).
    pub remaining: usize,
    /// Vertices moved.
    pub moved_vertices: usize,
    /// Smallest angle of the mesh before and after (degrees).
    pub min_angle_before_deg: f64,
    /// See `min_angle_before_deg`.
    pub min_angle_after_deg: f64,
}

/// Most rounds of putting back the vertices of the faces a repair turned over.
const SETTLE_ROUNDS: usize = 8;

/// Smallest interior angle of face `f` (degrees; 0 for a degenerate face).
pub(super) fn face_min_angle(mesh: &TriMesh, f: usize) -> f64 {
    triangle_angles(&mesh.triangle(f)).map_or(0.0, |a| a[0].min(a[1]).min(a[2]))
}

/// Relaxes the neighbourhoods of `mesh`'s slivers in place (see the module
/// documentation). `topo` is `mesh`'s topology, `roles` one per vertex;
/// `reference`, a mesh with the same connectivity (the input), gives the
/// normals a face must not newly turn against (`None`: its own normals
/// before the repair).
pub fn repair_slivers(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    reference: Option<&TriMesh>,
    options: &SliverRepairOptions,
) -> SliverReport {
    let start = mesh.positions.clone();
    let reference = reference.filter(|r| r.faces == mesh.faces);
    let mut report = repair_round(mesh, topo, roles, reference, options);
    for _ in 1..options.rounds {
        if report.remaining == 0 || report.moved_vertices == 0 {
            break;
        }
        let next = repair_round(mesh, topo, roles, reference, options);
        if next.moved_vertices == 0 {
            break;
        }
        report.remaining = next.remaining;
        report.min_angle_after_deg = next.min_angle_after_deg;
    }
    report.moved_vertices = start
        .iter()
        .zip(&mesh.positions)
        .filter(|(a, b)| a != b)
        .count();
    report
}

/// One round of [`repair_slivers`].
fn repair_round(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    reference: Option<&TriMesh>,
    options: &SliverRepairOptions,
) -> SliverReport {
    let angles: Vec<f64> = (0..mesh.num_faces())
        .map(|f| face_min_angle(mesh, f))
        .collect();
    let min_before = angles.iter().copied().fold(f64::INFINITY, f64::min);
    let slivers: Vec<usize> = (0..angles.len())
        .filter(|&f| angles[f] < options.min_angle_deg)
        .collect();
    let mut report = SliverReport {
        slivers: slivers.len(),
        remaining: slivers.len(),
        min_angle_before_deg: min_before,
        min_angle_after_deg: min_before,
        ..SliverReport::default()
    };
    if slivers.is_empty() || roles.len() != mesh.num_vertices() {
        return report;
    }
    let mut region = vec![false; mesh.num_vertices()];
    for &f in &slivers {
        for &v in &mesh.faces[f] {
            region[v as usize] = true;
        }
    }
    topo.grow_rings(&mut region, options.rings);
    // The region's connected clusters are kept or dropped one by one: each
    // moves only its own vertices, and one cluster that cannot be mended
    // must not veto the others (sh2 at +2%: 426 slivers in a dozen strips,
    // 211 left after four rounds).
    let (cluster, clusters) = clusters_of(topo, &region);
    // The faces whose shape the moves can change, each with its cluster:
    // their worst angle, and how many are below the angle.
    let touched: Vec<(usize, usize)> = (0..mesh.num_faces())
        .filter_map(|f| {
            let v = mesh.faces[f].iter().find(|&&v| region[v as usize])?;
            Some((f, cluster[*v as usize] as usize))
        })
        .collect();
    let quality = |m: &TriMesh| {
        let mut q = vec![(f64::INFINITY, 0usize); clusters];
        for &(f, c) in &touched {
            let a = face_min_angle(m, f);
            q[c] = (
                q[c].0.min(a),
                q[c].1 + usize::from(a < options.min_angle_deg),
            );
        }
        q
    };
    let before = quality(mesh);
    // Raising the worst angle by spreading the deficit over more faces is
    // no repair (wing at -2%: 6.57 -> 6.64 degrees, but 6 -> 13 slivers, and
    // the moved vertices sent the run into a stall).
    // Nor is one that turns a face over: the untangle guard would then hold
    // the whole region back, sliver included (shell1 at +2%: a 0.02-degree
    // sliver whose repair to 16.3 degrees turned one neighbour over, and the
    // guard put back all 9 vertices it had moved). Each touched face's
    // reference normal, where the face faces along it now:
    let facing: Vec<(usize, usize, DVec3)> = touched
        .iter()
        .filter_map(|&(f, c)| {
            let now = mesh.face_cross(f);
            let r = reference.map_or(now, |r| r.face_cross(f));
            (r.dot(now) > 0.0).then_some((f, c, r))
        })
        .collect();
    let turned = |m: &TriMesh| -> Vec<(usize, usize)> {
        facing
            .iter()
            .filter(|&&(f, _, r)| m.face_cross(f).dot(r) <= 0.0)
            .map(|&(f, c, _)| (f, c))
            .collect()
    };
    // Per cluster: whether the trial made it better.
    let better = |m: &TriMesh| -> Vec<bool> {
        let mut ok: Vec<bool> = quality(m)
            .iter()
            .zip(&before)
            .map(|(&(worst, below), &(worst0, below0))| worst > worst0 && below <= below0)
            .collect();
        for (_, c) in turned(m) {
            ok[c] = false;
        }
        ok
    };
    // Where a trial turns faces over, their vertices go back to where they
    // were, until none is turned (a put-back can turn a neighbour): one
    // turned face among a step's hundreds of slivers would otherwise veto
    // its cluster's repair (featuretype at +2%: none from step 3 on, min
    // angle 0.04).
    let settle = |trial: &mut TriMesh| {
        for _ in 0..SETTLE_ROUNDS {
            let faces = turned(trial);
            if faces.is_empty() {
                return;
            }
            for (f, _) in faces {
                for v in mesh.faces[f] {
                    trial.positions[v as usize] = mesh.positions[v as usize];
                }
            }
        }
    };
    let touched_faces: Vec<usize> = touched.iter().map(|p| p.0).collect();
    // The relaxation, then angle-based smoothing of the slivers' vertices
    // that remain; else the smoothing alone.
    let mut relaxed = mesh.clone();
    relax_region_and_project(
        &mut relaxed,
        topo,
        roles,
        Some(&region),
        options.passes,
        LineSpacing::Even,
    );
    smooth_sliver_vertices(
        &mut relaxed,
        topo,
        roles,
        &touched_faces,
        options.min_angle_deg,
    );
    settle(&mut relaxed);
    let relaxed_ok = better(&relaxed);
    let mut smoothed = mesh.clone();
    let smoothed_ok = if relaxed_ok.iter().all(|&ok| ok) {
        vec![false; clusters]
    } else {
        smooth_sliver_vertices(
            &mut smoothed,
            topo,
            roles,
            &touched_faces,
            options.min_angle_deg,
        );
        settle(&mut smoothed);
        better(&smoothed)
    };
    if !relaxed_ok.iter().chain(&smoothed_ok).any(|&ok| ok) {
        return report;
    }
    let mut trial = mesh.clone();
    for v in (0..region.len()).filter(|&v| region[v]) {
        let c = cluster[v] as usize;
        if relaxed_ok[c] {
            trial.positions[v] = relaxed.positions[v];
        } else if smoothed_ok[c] {
            trial.positions[v] = smoothed.positions[v];
        }
    }
    report.moved_vertices = mesh
        .positions
        .iter()
        .zip(&trial.positions)
        .filter(|(a, b)| a != b)
        .count();
    *mesh = trial;
    report.remaining = (0..mesh.num_faces())
        .filter(|&f| face_min_angle(mesh, f) < options.min_angle_deg)
        .count();
    report.min_angle_after_deg = (0..mesh.num_faces())
        .map(|f| face_min_angle(mesh, f))
        .fold(f64::INFINITY, f64::min);
    report
}

/// The cluster of every vertex in `region` (connected through edges between
/// region vertices; `u32::MAX` outside it), and the number of clusters.
fn clusters_of(topo: &Topology, region: &[bool]) -> (Vec<u32>, usize) {
    let mut cluster = vec![u32::MAX; region.len()];
    let mut count = 0u32;
    let mut stack = Vec::new();
    for seed in 0..region.len() {
        if !region[seed] || cluster[seed] != u32::MAX {
            continue;
        }
        cluster[seed] = count;
        stack.push(seed);
        while let Some(v) = stack.pop() {
            for &u in topo.vertex_neighbors(v) {
                let u = u as usize;
                if region[u] && cluster[u] == u32::MAX {
                    cluster[u] = count;
                    stack.push(u);
                }
            }
        }
        count += 1;
    }
    (cluster, count as usize)
}

/// [`raise_smallest_angles`] on the vertices of the faces among `faces`
/// whose smallest angle is below `min_angle_deg`, twice (a vertex's move
/// changes its neighbours' best places).
fn smooth_sliver_vertices(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    faces: &[usize],
    min_angle_deg: f64,
) {
    for _ in 0..2 {
        let mut vertices: Vec<usize> = faces
            .iter()
            .filter(|&&f| face_min_angle(mesh, f) < min_angle_deg)
            .flat_map(|&f| mesh.faces[f].map(|v| v as usize))
            .collect();
        vertices.sort_unstable();
        vertices.dedup();
        if raise_smallest_angles(mesh, topo, roles, &vertices) == 0 {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;
    use crate::offset::relax::vertex_roles;

    /// The vertex of the box's top face (z = 1) at `(x, y)`.
    fn top(mesh: &TriMesh, x: f64, y: f64) -> usize {
        mesh.positions
            .iter()
            .position(|p| (p.x - x).abs() < 1e-9 && (p.y - y).abs() < 1e-9 && p.z == 1.0)
            .unwrap()
    }

    /// The repair with its default options and no reference mesh.
    fn repair(mesh: &mut TriMesh, topo: &Topology, roles: &[VertexRole]) -> SliverReport {
        repair_slivers(mesh, topo, roles, None, &SliverRepairOptions::default())
    }

    #[test]
    fn two_free_vertices_pushed_together_are_pulled_apart_and_nothing_else_moves() {
        let mut mesh = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 8);
        let topo = Topology::new(&mesh);
        let is_feature: Vec<bool> = (0..topo.num_edges())
            .map(|e| {
                let [a, b] = topo.edge(e);
                let (p, q) = (mesh.positions[a as usize], mesh.positions[b as usize]);
                // The cube's edges: both ends on two faces' planes.
                let on = |x: DVec3| x.abs().cmpeq(DVec3::ONE).bitmask().count_ones() >= 2;
                on(p) && on(q)
            })
            .collect();
        let roles = vertex_roles(&mesh.positions, &topo, &is_feature);
        // Two neighbouring free vertices of the top face, squeezed together.
        let (a, b) = (top(&mesh, 0.0, 0.0), top(&mesh, 0.25, 0.0));
        assert!(topo.vertex_neighbors(a).contains(&(b as u32)));
        // Beyond three rings (and the rounds' regrowth): the bottom face.
        let far = mesh
            .positions
            .iter()
            .position(|p| p.z == -1.0 && p.x.abs() < 0.3 && p.y.abs() < 0.3)
            .unwrap();
        let far_before = mesh.positions[far];
        mesh.positions[b] = DVec3::new(0.02, 0.0, 1.0);
        let report = repair(&mut mesh, &topo, &roles);
        assert!(
            report.slivers > 0 && report.moved_vertices > 0,
            "{report:?}"
        );
        assert!(report.min_angle_before_deg < 5.0, "{report:?}");
        assert!(report.min_angle_after_deg >= 10.0, "{report:?}");
        assert!(mesh.positions[a].distance(mesh.positions[b]) > 0.1);
        // On the face's plane still, and the rest of the cube untouched.
        assert!(
            (mesh.positions[a].z - 1.0).abs() < 1e-12 && (mesh.positions[b].z - 1.0).abs() < 1e-12
        );
        assert_eq!(mesh.positions[far], far_before);
    }

    /// Folded past its neighbour, a vertex's faces are turned against the
    /// input: unfolding them is a repair. Against the folded faces' own
    /// normals it turns them over, so it is not made.
    #[test]
    fn a_repair_may_unfold_faces_but_not_turn_faces_over() {
        let input = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 8);
        let topo = Topology::new(&input);
        let roles = vertex_roles(&input.positions, &topo, &vec![false; topo.num_edges()]);
        // The free vertex at (0.25, 0) pushed just past its neighbour at the origin.
        let mut folded = input.clone();
        folded.positions[top(&input, 0.25, 0.0)] = DVec3::new(-0.01, 0.002, 1.0);
        let turned = |m: &TriMesh| {
            (0..m.num_faces())
                .filter(|&f| m.face_cross(f).dot(input.face_cross(f)) <= 0.0)
                .count()
        };
        assert!(turned(&folded) > 0);
        let options = SliverRepairOptions::default();

        let mut unfolded = folded.clone();
        let report = repair_slivers(&mut unfolded, &topo, &roles, Some(&input), &options);
        assert!(report.moved_vertices > 0, "{report:?}");
        assert_eq!(turned(&unfolded), 0, "{report:?}");
        assert!(report.min_angle_after_deg >= 10.0, "{report:?}");

        // Against its own normals no face may turn: what is repaired, is
        // repaired around the fold, which stays.
        let mut kept = folded.clone();
        let report = repair_slivers(&mut kept, &topo, &roles, None, &options);
        assert!(
            (0..kept.num_faces()).all(|f| kept.face_cross(f).dot(folded.face_cross(f)) > 0.0),
            "{report:?}"
        );
        assert!(turned(&kept) > 0, "{report:?}");
    }

    /// A sliver that cannot be mended (its face's vertices are all fixed)
    /// does not stop the repair of another one elsewhere.
    #[test]
    fn each_cluster_of_slivers_is_repaired_on_its_own() {
        let mut mesh = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 8);
        let topo = Topology::new(&mesh);
        // The bottom face fixed, the rest free.
        let roles: Vec<VertexRole> = mesh
            .positions
            .iter()
            .map(|p| {
                if p.z == -1.0 {
                    VertexRole::Fixed
                } else {
                    VertexRole::Free
                }
            })
            .collect();
        let (a, b) = (top(&mesh, 0.0, 0.0), top(&mesh, 0.25, 0.0));
        mesh.positions[b] = DVec3::new(0.02, 0.0, 1.0);
        // The worse sliver, on the fixed face.
        let bottom = |x: f64| {
            mesh.positions
                .iter()
                .position(|p| (p.x - x).abs() < 1e-9 && p.y.abs() < 1e-9 && p.z == -1.0)
                .unwrap()
        };
        let (c, d) = (bottom(0.0), bottom(0.25));
        mesh.positions[d] = DVec3::new(0.005, 0.0, -1.0);
        let bottom_before: Vec<DVec3> = mesh
            .positions
            .iter()
            .filter(|p| p.z == -1.0)
            .copied()
            .collect();
        let worst_fixed = (0..mesh.num_faces())
            .filter(|&f| {
                mesh.faces[f]
                    .iter()
                    .all(|&v| mesh.positions[v as usize].z == -1.0)
            })
            .map(|f| face_min_angle(&mesh, f))
            .fold(f64::INFINITY, f64::min);
        let report = repair(&mut mesh, &topo, &roles);
        assert!(report.moved_vertices > 0, "{report:?}");
        assert!(
            mesh.positions[a].distance(mesh.positions[b]) > 0.1,
            "{report:?}"
        );
        let bottom_after: Vec<DVec3> = mesh
            .positions
            .iter()
            .filter(|p| p.z == -1.0)
            .copied()
            .collect();
        assert_eq!(bottom_after, bottom_before);
        assert!(mesh.positions[c].distance(mesh.positions[d]) < 0.01);
        assert!(
            report.remaining > 0 && report.min_angle_after_deg == worst_fixed,
            "{report:?}"
        );
        // The top's slivers are gone.
        let top_worst = (0..mesh.num_faces())
            .filter(|&f| {
                mesh.faces[f]
                    .iter()
                    .all(|&v| mesh.positions[v as usize].z == 1.0)
            })
            .map(|f| face_min_angle(&mesh, f))
            .fold(f64::INFINITY, f64::min);
        assert!(top_worst >= 10.0, "{top_worst} {report:?}");
    }

    #[test]
    fn a_mesh_without_slivers_is_left_alone() {
        let mut mesh = box_mesh(DVec3::splat(-1.0), DVec3::splat(1.0), 4);
        let topo = Topology::new(&mesh);
        let roles = vec![VertexRole::Free; mesh.num_vertices()];
        let before = mesh.positions.clone();
        let report = repair(&mut mesh, &topo, &roles);
        assert_eq!((report.slivers, report.moved_vertices), (0, 0));
        assert_eq!(mesh.positions, before);
    }
}
