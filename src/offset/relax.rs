//! Tangential relaxation (paper A.5): improve triangle shapes after a step
//! without changing the shape: free vertices move in their tangent plane,
//! vertices on a feature line slide along it, corners stay.

use crate::mesh::{Topology, TriMesh};
use crate::spatial::TriangleProjector;
use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

/// The tangential relaxation after each step's solve (the relax stage, A.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct RelaxOptions {
    /// Relax at all. Default true.
    pub enabled: bool,
    /// Jacobi passes of that relaxation per step (the paper does not say how
    /// many). Default 3: one pass let the vertices next to a feature line be
    /// overrun where an inward offset trims faces (fandisk at -2%: dihedral
    /// deviation 3.40 degrees mean, against 1.46 with three passes).
    pub passes: usize,
}

impl Default for RelaxOptions {
    fn default() -> Self {
        Self {
            enabled: true,
            passes: 3,
        }
    }
}

/// How a vertex may move during relaxation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VertexRole {
    /// No feature edge: tangential smoothing.
    Free,
    /// Exactly two feature edges, to neighbours `.0` and `.1`: slide along
    /// the line, towards `.2` of the way from `.0` to `.1` (where the vertex
    /// projected onto that chord in the mesh the roles were made from), or
    /// evenly where `.2` is `None`: next to a corner or a line's end, which
    /// moves with its corner's miter, not the line's, so that the offset
    /// does not keep the share there (the nut at +2% with the share kept
    /// there too: the chamfer's arcs 26-32 degrees off beside the hex
    /// corners, 0.858 mean instead of 0.612).
    Line(u32, u32, Option<f64>),
    /// One or more than two feature edges (a corner or a line end): fixed.
    Fixed,
}

/// Where [`relax`] moves a vertex inside a feature line along its chord.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineSpacing {
    /// To the share its [`VertexRole::Line`] keeps (the input's spacing):
    /// the step's relaxation, which is to undo what the step did to the
    /// line's spacing, not to change the input's.
    Input,
    /// To the length-weighted middle of its two edges, which evens the
    /// spacing out: the sliver repair, whose job is to change the shapes.
    /// With the input's spacing there too (and at the lines' ends, which now
    /// even out), the nut at +2% kept faces of 0.25 degrees by its chamfer
    /// from step 5 on (10.0 evened out).
    Even,
}

/// Roles of all vertices from the feature edges (`is_feature[e]`; boundary edges
/// should be marked too so open boundaries keep their shape).
///
/// - `positions`: the `|V|` positions whose spacing along each feature line
///   the relaxation keeps (the input's: see [`relax`]).
/// - `topo`: the connectivity; `is_feature`: one flag per edge of `topo`.
pub fn vertex_roles(positions: &[DVec3], topo: &Topology, is_feature: &[bool]) -> Vec<VertexRole> {
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); topo.num_vertices()];
    for (e, &f) in is_feature.iter().enumerate() {
        if f {
            let [a, b] = topo.edge(e);
            incident[a as usize].push(b);
            incident[b as usize].push(a);
        }
    }
    let inside_a_line = |n: u32| incident.get(n as usize).is_some_and(|i| i.len() == 2);
    incident
        .iter()
        .enumerate()
        .map(|(v, n)| match n.as_slice() {
            [] => VertexRole::Free,
            [p, q] => {
                let rest = (inside_a_line(*p) && inside_a_line(*q))
                    .then(|| rest_share(positions, v, *p, *q));
                VertexRole::Line(*p, *q, rest)
            }
            _ => VertexRole::Fixed,
        })
        .collect()
}

/// Where `v` projects onto the chord from `a` to `b`, as a share of the
/// chord from `a`; a half where the positions are missing or `a` and `b`
/// coincide. So the positions are a fixed point of [`relax`], and so is any
/// scaled and moved copy of them.
fn rest_share(positions: &[DVec3], v: usize, a: u32, b: u32) -> f64 {
    let (Some(p), Some(pa), Some(pb)) = (
        positions.get(v),
        positions.get(a as usize),
        positions.get(b as usize),
    ) else {
        return 0.5;
    };
    let chord = *pb - *pa;
    let length2 = chord.length_squared();
    if length2 > 0.0 {
        (*p - *pa).dot(chord) / length2
    } else {
        0.5
    }
}

/// `passes` Jacobi passes of [`relax`], after which the free vertices are put
/// back on the surface they started from, and the vertices inside a feature
/// line onto its arc (`onto_circle_through`). Why: a tangent-plane step leaves a
/// curved surface by about `t^2 kappa / 2` for a move `t`; over several passes
/// and steps that drift showed in the offset distance (fandisk at +2% with
/// three passes: the smooth distance's p95 rose from 1.009 to 1.020 of the
/// target). The surface is the pre-relaxation mesh with Phong tessellation at
/// its free vertices (a private `StartSurface`): the flat triangles alone would
/// trade the drift for their own chordal error (a coarse sphere's radial
/// spread grew to 1.6% of the offset).
pub fn relax_and_project(mesh: &mut TriMesh, topo: &Topology, roles: &[VertexRole], passes: usize) {
    relax_region_and_project(mesh, topo, roles, None, passes, LineSpacing::Input);
}

/// [`relax_and_project`] moving only the vertices inside `region` (one flag
/// per vertex; `None`: all); the surface they go back onto is the whole
/// pre-relaxation mesh, curved as for the whole-mesh relaxation.
pub fn relax_region_and_project(
    mesh: &mut TriMesh,
    topo: &Topology,
    roles: &[VertexRole],
    region: Option<&[bool]>,
    passes: usize,
    spacing: LineSpacing,
) {
    if passes == 0 {
        return;
    }
    let surface = StartSurface::new(mesh, roles);
    let start = mesh.positions.clone();
    let inside = |v: usize| region.is_none_or(|r| r.get(v).copied().unwrap_or(false));
    let moving: Vec<VertexRole> = roles
        .iter()
        .enumerate()
        .map(|(v, &r)| if inside(v) { r } else { VertexRole::Fixed })
        .collect();
    for _ in 0..passes {
        relax(mesh, topo, &moving, spacing);
    }
    mesh.positions
        .par_iter_mut()
        .enumerate()
        .for_each_init(Vec::new, |stack, (v, p)| match moving.get(v) {
            Some(VertexRole::Free) => {
                if let Some(q) = surface.closest(*p, stack) {
                    *p = q;
                }
            }
            // Next to a corner or a line's end the line need not be an arc
            // (the nut at +2% without this guard: 0.86 degrees mean instead
            // of 0.70, min angle 1.7 instead of 3.3).
            Some(&VertexRole::Line(a, b, _))
                if [a, b]
                    .iter()
                    .all(|&n| matches!(roles.get(n as usize), Some(VertexRole::Line(..)))) =>
            {
                let [pa, pv, pb] = [a as usize, v, b as usize].map(|i| start[i]);
                *p = onto_circle_through(pa, pv, pb, *p);
            }
            _ => {}
        });
}

/// Puts the free ones among `vertices` of `mesh` back onto the surface of
/// `before` (the same mesh before they moved), curved as the relaxation's
/// surface is (Phong tessellation at free vertices).
pub(super) fn project_free_onto(
    before: &TriMesh,
    roles: &[VertexRole],
    mesh: &mut TriMesh,
    vertices: &[usize],
) {
    let surface = StartSurface::new(before, roles);
    let mut stack = Vec::new();
    for &v in vertices {
        if roles.get(v) != Some(&VertexRole::Free) || v >= mesh.num_vertices() {
            continue;
        }
        if let Some(q) = surface.closest(mesh.positions[v], &mut stack) {
            mesh.positions[v] = q;
        }
    }
}

/// `p` moved onto the circle through `a`, `v` and `b` (within their plane);
/// `p` itself where the three are collinear to rounding or the line turns
/// at `v` by more than [`MAX_ARC_TURN`].
///
/// Why: a vertex on a feature line slides along the chord of its
/// neighbours, which leaves a curved line by about `t^2 kappa / 2` for a
/// move `t`; over several passes and steps the round feature lines of a CAD
/// part bent away from their arcs, and the faces on both sides turned with
/// them. The circle through the vertex and its neighbours before the passes
/// is exact on the arcs CAD lines mostly are, and a straight line stays
/// straight. Measured (+2%, three passes): the prepared flange's dihedral
/// deviation 0.79 degrees mean instead of 1.51 (min angle 6.6 instead of
/// 4.3); fandisk and the nut as before (0.45 and 0.71 against 0.44 and
/// 0.70). Without the two guards (here and next to corners, see
/// `relax_region_and_project`) fandisk's min angle fell from 10.2 to 0.3.
fn onto_circle_through(a: DVec3, v: DVec3, b: DVec3, p: DVec3) -> DVec3 {
    let (u, w) = (a - v, b - v);
    let n = u.cross(w);
    let n2 = n.length_squared();
    // Collinear (or a repeated point): the chord is the line.
    if n2 <= 1e-18 * u.length_squared() * w.length_squared() {
        return p;
    }
    // A line that turns by more than MAX_ARC_TURN at v is a kink, not an arc.
    if -u.dot(w) < MAX_ARC_TURN.to_radians().cos() * (u.length() * w.length()) {
        return p;
    }
    // Circumcentre of (a, v, b), relative to v.
    let c = (w.length_squared() * n.cross(u) + u.length_squared() * w.cross(n)) / (2.0 * n2);
    let centre = v + c;
    let radius = c.length();
    let normal = n / n2.sqrt();
    let d = p - centre;
    let in_plane = d - normal * d.dot(normal);
    match in_plane.try_normalize() {
        Some(dir) => centre + dir * radius,
        None => p,
    }
}

/// Largest turn (degrees) of a feature line at a vertex that
/// [`onto_circle_through`] treats as part of an arc; a sharper turn is a
/// kink of the line.
const MAX_ARC_TURN: f64 = 45.0;

/// Phong tessellation's shape factor: 1/2 makes a sphere's edge midpoints
/// exact to second order in the edge's angle (1 overshoots by as much as the
/// flat chord falls short).
const PHONG_SHAPE: f64 = 0.5;

/// A mesh as a smooth surface: its triangles, curved by Phong tessellation
/// (Boubekeur and Alexa 2008) with the vertex normals of free vertices. A
/// corner on a feature line or a corner point keeps its triangle flat, so
/// the surface does not bulge across creases.
struct StartSurface {
    triangles: TriangleProjector,
    /// Per face, its corners and their normals (`None`: a feature corner).
    corners: Vec<[(DVec3, Option<DVec3>); 3]>,
}

impl StartSurface {
    fn new(mesh: &TriMesh, roles: &[VertexRole]) -> Self {
        let normals: Vec<Option<DVec3>> = mesh
            .vertex_normals()
            .into_iter()
            .enumerate()
            .map(|(v, n)| n.filter(|_| roles.get(v) == Some(&VertexRole::Free)))
            .collect();
        let corners = mesh
            .faces
            .iter()
            .map(|f| f.map(|v| (mesh.positions[v as usize], normals[v as usize])))
            .collect();
        let triangles = TriangleProjector::new(
            mesh.faces
                .iter()
                .map(|f| f.map(|v| mesh.positions[v as usize]))
                .collect(),
        );
        Self { triangles, corners }
    }

    /// The point of the surface over the flat closest point to `p`: each corner
    /// with a normal pulls the flat point onto its tangent plane, weighted by
    /// its barycentric coordinate.
    fn closest(&self, p: DVec3, stack: &mut Vec<u32>) -> Option<DVec3> {
        let (f, q) = self.triangles.closest(p, stack)?;
        let c = &self.corners[f];
        let (a, b, d) = (c[0].0, c[1].0, c[2].0);
        let n = (b - a).cross(d - a);
        let area2 = n.length_squared();
        if area2 <= 0.0 {
            return Some(q);
        }
        let w = [
            (b - q).cross(d - q).dot(n) / area2,
            (d - q).cross(a - q).dot(n) / area2,
            (a - q).cross(b - q).dot(n) / area2,
        ];
        let curved = c
            .iter()
            .zip(w)
            .map(|(&(corner, normal), w)| {
                let on_plane = normal.map_or(q, |n| q - n * (q - corner).dot(n));
                w * (q + PHONG_SHAPE * (on_plane - q))
            })
            .sum();
        Some(curved)
    }
}

/// One Jacobi pass of tangential relaxation of `mesh` in place.
///
/// With [`LineSpacing::Input`] a vertex inside a feature line moves along the
/// chord of its two line neighbours to where it projected onto that chord
/// in the mesh its role was made from (the input), not to the middle of
/// its edges. Why: the two feature lines at the ends of a wall (a hole's
/// two rims, a pocket's rim and its floor crease) evened out their spacing
/// each on its own, which turned the wall's faces between them. On
/// featuretype at +2% a hole's bottom rim turned by up to 15 degrees around
/// its axis against the input's angles (12 now), and the rim of a pocket
/// whose corner radius the offset takes to nothing (0.1, the distance)
/// deviated by 3.7 degrees on average (1.8 now). An exact offset maps a line
/// smoothly, so to first order it keeps the shares; a scaled and moved copy
/// of the input keeps them exactly. Measured: README, "feature lines keep
/// the input's spacing".
pub fn relax(mesh: &mut TriMesh, topo: &Topology, roles: &[VertexRole], spacing: LineSpacing) {
    let x = &mesh.positions;
    let faces = &mesh.faces;
    let area_centroid: Vec<(f64, DVec3, DVec3)> = faces
        .iter()
        .map(|f| {
            let (a, b, c) = (x[f[0] as usize], x[f[1] as usize], x[f[2] as usize]);
            let n = (b - a).cross(c - a);
            (0.5 * n.length(), (a + b + c) / 3.0, n)
        })
        .collect();
    let new: Vec<DVec3> = (0..x.len())
        .into_par_iter()
        .map(|v| {
            let p = x[v];
            match roles.get(v).copied().unwrap_or(VertexRole::Fixed) {
                VertexRole::Fixed => p,
                VertexRole::Line(a, b, rest) => {
                    let (pa, pb) = (x[a as usize], x[b as usize]);
                    let target = match (spacing, rest) {
                        (LineSpacing::Input, Some(rest)) => pa + rest * (pb - pa),
                        _ => {
                            let (la, lb) = ((pa - p).length(), (pb - p).length());
                            if la + lb <= 0.0 {
                                return p;
                            }
                            (la * 0.5 * (p + pa) + lb * 0.5 * (p + pb)) / (la + lb)
                        }
                    };
                    let dir = (pb - pa).normalize_or_zero();
                    p + dir * (target - p).dot(dir)
                }
                VertexRole::Free => {
                    let mut area = 0.0;
                    let mut sum = DVec3::ZERO;
                    let mut normal = DVec3::ZERO;
                    for &f in topo.vertex_faces(v) {
                        let (a, c, n) = area_centroid[f as usize];
                        area += a;
                        sum += a * c;
                        normal += n;
                    }
                    let n = normal.normalize_or_zero();
                    if area <= 0.0 || n == DVec3::ZERO {
                        return p;
                    }
                    let target = sum / area;
                    target - n * (target - p).dot(n)
                }
            }
        })
        .collect();
    mesh.positions = new;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;

    #[test]
    fn relaxed_vertices_are_put_back_on_the_surface_they_left() {
        // A coarse sphere with tangentially jittered vertices, all on the sphere.
        let mut sphere = crate::mesh::icosphere(3, 1.0);
        for (i, p) in sphere.positions.iter_mut().enumerate() {
            let t = (i as f64 * 12.9898).sin() * 0.05;
            *p = (*p + DVec3::new(t, -0.7 * t, 0.3 * t)).normalize();
        }
        let topo = Topology::new(&sphere);
        let roles = vertex_roles(&sphere.positions, &topo, &vec![false; topo.num_edges()]);
        // Vertices start on the unit sphere; how far off it they end.
        let off_sphere = |m: &TriMesh| -> f64 {
            m.positions
                .iter()
                .map(|p| (p.length() - 1.0).abs())
                .fold(0.0, f64::max)
        };
        let mut plain = sphere.clone();
        for _ in 0..3 {
            relax(&mut plain, &topo, &roles, LineSpacing::Input);
        }
        let mut projected = sphere.clone();
        relax_and_project(&mut projected, &topo, &roles, 3);
        // Tangent-plane steps leave the sphere; the projection puts every vertex
        // back on it, up to the tessellation's error.
        let mean_off = |m: &TriMesh| -> f64 {
            let sum: f64 = m.positions.iter().map(|p| (p.length() - 1.0).abs()).sum();
            sum / m.positions.len() as f64
        };
        // Measured: max 9.4e-3 -> 5.9e-3, mean 9.3e-4 -> 7.0e-4 (a flat
        // projection: mean 2.5e-3, worse than none). The remaining error is the
        // area-weighted vertex normals' on this jittered mesh.
        assert!(
            off_sphere(&projected) < 0.7 * off_sphere(&plain),
            "{} vs {}",
            off_sphere(&projected),
            off_sphere(&plain)
        );
        assert!(
            mean_off(&projected) < 0.8 * mean_off(&plain),
            "{} vs {}",
            mean_off(&projected),
            mean_off(&plain)
        );
        // And the relaxation still did its work: the vertices moved.
        let moved = projected
            .positions
            .iter()
            .zip(&sphere.positions)
            .map(|(p, q)| p.distance(*q))
            .fold(0.0, f64::max);
        assert!(moved > 5e-2, "{moved}");
    }

    /// A tube of three rings of `n` vertices at `z` 0, 0.1 and 0.2, the
    /// `i`th at angle `angle(i)` on the circle of radius 1; its end rings as
    /// feature lines.
    fn tube(n: usize, angle: impl Fn(usize) -> f64) -> (TriMesh, Topology, Vec<bool>) {
        let mut positions = Vec::new();
        for ring in 0..3 {
            for i in 0..n {
                let t = angle(i);
                positions.push(DVec3::new(t.cos(), t.sin(), ring as f64 * 0.1));
            }
        }
        let mut faces = Vec::new();
        for ring in 0..2u32 {
            for i in 0..n as u32 {
                let j = (i + 1) % n as u32;
                let (a, b) = (ring * n as u32 + i, ring * n as u32 + j);
                let (c, d) = (a + n as u32, b + n as u32);
                faces.push([a, b, d]);
                faces.push([a, d, c]);
            }
        }
        let mesh = TriMesh::new(positions, faces);
        let topo = Topology::new(&mesh);
        let rim = |v: u32| (v as usize) < n || (v as usize) >= 2 * n;
        let feat: Vec<bool> = (0..topo.num_edges())
            .map(|e| {
                let [a, b] = topo.edge(e);
                rim(a) && rim(b) && (a as usize / n == b as usize / n)
            })
            .collect();
        (mesh, topo, feat)
    }

    #[test]
    fn a_round_feature_line_stays_on_its_circle() {
        // A cylinder's rims are feature lines; jitter the rim vertices along
        // the rim, relax, and they must stay on the circle of radius 1.
        let n = 48;
        let even = |i: usize| std::f64::consts::TAU * i as f64 / n as f64;
        let (input, topo, feat) = tube(n, even);
        let (mut mesh, _, _) = tube(n, |i| even(i) + 0.3 * ((i * 7) as f64).sin() / n as f64);
        let rim = |v: u32| (v as usize) < n || (v as usize) >= 2 * n;
        let roles = vertex_roles(&input.positions, &topo, &feat);
        assert_eq!(
            roles
                .iter()
                .filter(|r| matches!(r, VertexRole::Line(..)))
                .count(),
            2 * n
        );
        let before = mesh.positions.clone();
        relax_and_project(&mut mesh, &topo, &roles, 3);
        let mut moved: f64 = 0.0;
        for (v, p) in mesh.positions.iter().enumerate() {
            if rim(v as u32) {
                let r = (p.x * p.x + p.y * p.y).sqrt();
                assert!((r - 1.0).abs() < 1e-12, "rim vertex {v} at radius {r}");
                assert_eq!(p.z, before[v].z);
                moved = moved.max(p.distance(before[v]));
            }
        }
        // The relaxation did move them (along the rim).
        assert!(moved > 1e-3, "{moved}");
    }

    /// A hole's rim shrunk to a quarter of its radius (as a -2% offset does
    /// to featuretype's holes) keeps the input's uneven angles: the rest
    /// shares are a fixed point of the relaxation on a scaled line. The rims
    /// used to even out their spacing, each on its own.
    #[test]
    fn a_shrunk_rim_keeps_the_angles_of_its_input() {
        let n = 32;
        let uneven = |i: usize| {
            std::f64::consts::TAU * (i as f64 + 0.35 * ((i * 5) as f64).sin()) / n as f64
        };
        let (input, topo, feat) = tube(n, uneven);
        let roles = vertex_roles(&input.positions, &topo, &feat);
        let mut mesh = input.clone();
        for p in &mut mesh.positions {
            *p = DVec3::new(0.25 * p.x, 0.25 * p.y, p.z);
        }
        relax_and_project(&mut mesh, &topo, &roles, 5);
        let turn = |v: usize| {
            let (p, q) = (mesh.positions[v], input.positions[v]);
            (p.y.atan2(p.x) - q.y.atan2(q.x)).abs()
        };
        let worst = (0..n).chain(2 * n..3 * n).map(turn).fold(0.0, f64::max);
        assert!(worst < 1e-9, "a rim vertex turned by {worst} rad");
        // The middle ring is free: it does even out, so the pass ran.
        let middle = (n..2 * n).map(turn).fold(0.0, f64::max);
        assert!(middle > 1e-3, "{middle}");
    }

    /// On a straight line the rest share is kept too: a vertex a quarter of
    /// the way along its neighbours' chord goes back there when pushed to
    /// the middle (evening out takes it to the middle). Next to a corner
    /// the line evens out.
    #[test]
    fn a_straight_feature_line_keeps_the_input_spacing() {
        let cube = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
        let topo = Topology::new(&cube);
        let feat: Vec<bool> = (0..topo.num_edges())
            .map(|e| crate::mesh::dihedral_angle(&cube, &topo, e).is_some_and(|a| a > 30.0))
            .collect();
        let at = |x: f64| {
            cube.positions
                .iter()
                .position(|p| *p == DVec3::new(x, 0.0, 0.0))
                .unwrap()
        };
        // The middle of the bottom front edge, a quarter of the way from its
        // neighbour at x = 0.25 to the one at 0.75 in the input.
        let mid = at(0.5);
        let mut input = cube.clone();
        input.positions[mid].x = 0.375;
        let roles = vertex_roles(&input.positions, &topo, &feat);
        assert!(
            matches!(roles[mid], VertexRole::Line(_, _, Some(r)) if (r - 0.25).abs() < 1e-12 || (r - 0.75).abs() < 1e-12),
            "{:?}",
            roles[mid]
        );
        assert!(
            matches!(roles[at(0.25)], VertexRole::Line(_, _, None)),
            "{:?}",
            roles[at(0.25)]
        );
        let mut mesh = cube.clone();
        relax(&mut mesh, &topo, &roles, LineSpacing::Input);
        let p = mesh.positions[mid];
        assert!(
            (p.x - 0.375).abs() < 1e-12 && p.y == 0.0 && p.z == 0.0,
            "{p}"
        );
        // Evened out (the sliver repair's spacing) it goes to the middle.
        let mut evened = input.clone();
        relax(&mut evened, &topo, &roles, LineSpacing::Even);
        let q = evened.positions[mid];
        assert!((q.x - 0.5).abs() < 1e-12 && q.y == 0.0 && q.z == 0.0, "{q}");
    }

    #[test]
    fn relaxing_a_cube_keeps_it_a_cube() {
        let mut cube = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
        // Jitter interior face vertices tangentially.
        for p in cube.positions.iter_mut() {
            let on_edge = [p.x, p.y, p.z]
                .iter()
                .filter(|c| **c == 0.0 || **c == 1.0)
                .count()
                >= 2;
            if !on_edge {
                for k in 0..3 {
                    if p[k] != 0.0 && p[k] != 1.0 {
                        p[k] += 0.03 * ((p.x * 17.0 + p.y * 31.0 + p.z * 7.0).sin());
                    }
                }
            }
        }
        let topo = Topology::new(&cube);
        let feat: Vec<bool> = (0..topo.num_edges())
            .map(|e| crate::mesh::dihedral_angle(&cube, &topo, e).is_some_and(|a| a > 30.0))
            .collect();
        let roles = vertex_roles(&cube.positions, &topo, &feat);
        assert_eq!(roles.iter().filter(|r| **r == VertexRole::Fixed).count(), 8);
        let before = cube.clone();
        for _ in 0..5 {
            relax(&mut cube, &topo, &roles, LineSpacing::Input);
        }
        // Every vertex stays on its face planes; corners do not move.
        for (p, q) in cube.positions.iter().zip(&before.positions) {
            for k in 0..3 {
                if q[k] == 0.0 || q[k] == 1.0 {
                    assert!((p[k] - q[k]).abs() < 1e-12);
                }
            }
        }
    }
}
