//! A step's start (ours): every vertex moved so that each smooth sheet of
//! surface through it moves by the step's distance along the sheet's normal.
//!
//! A vertex inside a smooth region has one sheet and moves along its normal;
//! a vertex on a feature line has two and a corner three or more, and moves
//! to where the moved sheets meet (the miter). A sheet is the fan of the
//! vertex's faces connected across non-feature edges; its normal at the
//! vertex is that of the primitive its patch lies on (plane, sphere,
//! cylinder, cone, fitted to the input) where there is one, else the
//! area-weighted mean of its faces' normals.
//!
//! Why sheets and not faces: moving every incident face's plane by `d`
//! offsets the tessellation, not the surface it stands for. Between chords
//! that fold by `alpha` a vertex then lands at `d / cos(alpha / 2)`, and where
//! a plane meets the one-sided fan of chords at a hole's rim, the miter of
//! the plane and the chords is short of the cylinder's offset (00007974_5 at
//! sigma 0.002: 0.17 of 0.189 radially, so the rims stayed 0.04 outside the
//! offset cylinder). A primitive's normal line is the normal of all its
//! offsets, so the start of step k is exact on such patches at every k.

use crate::mesh::quadric_fit::Shape;
use crate::mesh::{Topology, TriMesh, find_root};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

/// Where each step's solve starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum Start {
    /// From the previous step's mesh, as the paper's Algorithm 1 does: the
    /// solve makes the whole move.
    #[default]
    None,
    /// From the step's sharp offset (the mitered displacement, ours) where
    /// it turns no face over and makes no new intersection; the solve then
    /// corrects it.
    Miter,
}

/// Where each step's solve starts (the start stage).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct StartOptions {
    /// Default [`Start::None`]: the solve, not the start, makes the offset
    /// (docs/DESIGN.md).
    pub kind: Start,
    /// Miter feature lines and corners where the patches' fitted surfaces meet
    /// (their plane, sphere, cylinder or cone) instead of where the facets'
    /// planes meet (`offset/mitered_start.rs`). Default false.
    /// The surfaces' miter is the exact offset of a CAD part: 00007974_5's
    /// hole rims (sigma 0.002, d = 0.2% of the major axis) land within 1e-5
    /// of the offset cylinders instead of 0.04, a fifth of d, outside. But
    /// the offset surfaces meet at other angles than the input's, so the
    /// facets at such creases turn: the same rims' dihedral deviation is
    /// about 7 degrees instead of 2 (the README's mitered-start bullet).
    /// With it, each step's sliver repair also runs before the step's
    /// untangle guard instead of after it (see `Offsetter::step`).
    pub surface_miter: bool,
}

/// Weight of the pull towards `d` times the mean sheet normal, relative to the
/// sheets' own: it fixes the miter's component along a feature line (and
/// between two nearly tangent sheets) without moving the miter itself.
const REGULARISE: f64 = 1e-6;

/// [`REGULARISE`] for the facets' miter, relative to their area; kept at
/// the value the facets' miter has always used, so feature lines start
/// where they did before sheets.
const FACET_REGULARISE: f64 = 1e-3;

/// Gauss-Newton iterations for a vertex on two or more curved sheets (the
/// level of a cylinder is not linear; planes converge in one).
const GAUSS_NEWTON_ITERATIONS: usize = 6;

/// A primitive's normal is used where it is within this angle of the sheet's
/// mean face normal (the faces can stray from the fit near a patch's rim).
const MAX_PRIMITIVE_TILT_DEGREES: f64 = 45.0;

/// A move longer than this many times the step's distance is clamped: a
/// needle tip's miter is unbounded, the field corrects what the clamp leaves.
const MAX_MITER_STEPS: f64 = 3.0;

/// One sheet of a vertex: a range of [`MiterSheets::faces`] and its primitive.
#[derive(Clone, Copy, Debug)]
struct Sheet {
    first: u32,
    len: u32,
    shape: Option<u32>,
}

/// Every vertex's sheets, computed once per run (the connectivity and the
/// feature edges do not change).
#[derive(Clone, Debug, Default)]
pub struct MiterSheets {
    /// Vertex `v`'s sheets are `sheets[vertex_first[v]..vertex_first[v + 1]]`.
    vertex_first: Vec<u32>,
    sheets: Vec<Sheet>,
    faces: Vec<u32>,
    shapes: Vec<Shape>,
}

impl MiterSheets {
    /// Splits each vertex's faces of `topo` into sheets at the edges marked in
    /// `is_feature` (per edge of `topo`; boundary edges end a sheet anyway).
    ///
    /// `patches` (one id per face) and `shapes` (id -> primitive) give a sheet
    /// whose faces all lie in one patch that patch's primitive.
    pub fn new(
        topo: &Topology,
        is_feature: &[bool],
        patches: Option<&[u32]>,
        shapes: &BTreeMap<u32, Shape>,
    ) -> Self {
        let index: BTreeMap<u32, u32> = shapes
            .keys()
            .enumerate()
            .map(|(i, &id)| (id, i as u32))
            .collect();
        let mut out = MiterSheets {
            vertex_first: Vec::with_capacity(topo.num_vertices() + 1),
            shapes: shapes.values().copied().collect(),
            ..Default::default()
        };
        let mut parent: Vec<u32> = Vec::new();
        for v in 0..topo.num_vertices() {
            out.vertex_first.push(out.sheets.len() as u32);
            let fan = topo.vertex_faces(v);
            parent.clear();
            parent.extend(0..fan.len() as u32);
            for (i, &f) in fan.iter().enumerate() {
                for e in topo.face_edges(f as usize) {
                    let e = e as usize;
                    if is_feature.get(e).copied().unwrap_or(true)
                        || !topo.edge(e).contains(&(v as u32))
                    {
                        continue;
                    }
                    for &g in topo.edge_faces(e) {
                        if let Some(j) = fan.iter().position(|&h| h == g) {
                            let (a, b) = (
                                find_root(&mut parent, i as u32),
                                find_root(&mut parent, j as u32),
                            );
                            parent[a.max(b) as usize] = a.min(b);
                        }
                    }
                }
            }
            for r in 0..fan.len() {
                if find_root(&mut parent, r as u32) != r as u32 {
                    continue;
                }
                let first = out.faces.len() as u32;
                for (i, &f) in fan.iter().enumerate() {
                    if find_root(&mut parent, i as u32) == r as u32 {
                        out.faces.push(f);
                    }
                }
                let members = &out.faces[first as usize..];
                let shape = patches.and_then(|p| {
                    let id = *p.get(members[0] as usize)?;
                    members
                        .iter()
                        .all(|&f| p.get(f as usize) == Some(&id))
                        .then(|| index.get(&id).copied())
                        .flatten()
                });
                out.sheets.push(Sheet {
                    first,
                    len: members.len() as u32,
                    shape,
                });
            }
        }
        out.vertex_first.push(out.sheets.len() as u32);
        out
    }

    /// Vertex `v`'s sheets (`None` past the last vertex).
    fn vertex_sheets(&self, v: usize) -> Option<&[Sheet]> {
        let (&a, &b) = (self.vertex_first.get(v)?, self.vertex_first.get(v + 1)?);
        Some(&self.sheets[a as usize..b as usize])
    }

    /// The faces of `sheet`.
    fn sheet_faces(&self, sheet: &Sheet) -> &[u32] {
        &self.faces[sheet.first as usize..(sheet.first + sheet.len) as usize]
    }

    /// The unit mean normals (area-weighted) of each sheet at each vertex of
    /// `mesh` (the mesh these sheets were built on): one list per vertex.
    pub fn sheet_normals(&self, mesh: &TriMesh) -> Vec<Vec<DVec3>> {
        let crosses = mesh.face_crosses();
        (0..mesh.num_vertices())
            .into_par_iter()
            .map(|v| {
                let Some(sheets) = self.vertex_sheets(v) else {
                    return Vec::new();
                };
                sheets
                    .iter()
                    .filter_map(|s| {
                        self.sheet_faces(s)
                            .iter()
                            .map(|&f| crosses[f as usize])
                            .sum::<DVec3>()
                            .try_normalize()
                    })
                    .collect()
            })
            .collect()
    }

    /// Number of sheets at vertex `v` (0 for an unreferenced vertex).
    pub fn num_sheets(&self, v: usize) -> usize {
        self.vertex_sheets(v).map_or(0, <[Sheet]>::len)
    }

    /// The positions of `mesh` (whose connectivity `topo` is, the one these
    /// sheets were built on) with every vertex moved so that each of its sheets moves by
    /// `delta` (signed, > 0 along the outward normals).
    ///
    /// A smooth vertex of a primitive patch moves along the primitive's
    /// normal line. With `surfaces`, a vertex on two or more sheets goes
    /// where the sheets' surfaces meet, and a smooth vertex off the
    /// primitives along its sheet's mean normal. Without, every other vertex
    /// goes where its facets' planes, each moved by `delta`, meet (least
    /// squares over the facets, area-weighted): that keeps the facets'
    /// dihedral angles at a crease, and at the soft creases below the
    /// feature angle too (fandisk at -2% along mean normals: dihedral mean
    /// 1.00 degrees instead of 0.96, min angle 0.1 instead of 4.9).
    pub fn start(&self, mesh: &TriMesh, topo: &Topology, delta: f64, surfaces: bool) -> Vec<DVec3> {
        let crosses = mesh.face_crosses();
        (0..mesh.num_vertices())
            .into_par_iter()
            .map(|v| {
                let p = mesh.positions[v];
                let Some(sheets) = self.vertex_sheets(v) else {
                    return p;
                };
                let levels: Vec<Level> = sheets
                    .iter()
                    .filter_map(|sheet| self.level(sheet, p, &crosses))
                    .collect();
                let limit = MAX_MITER_STEPS * delta.abs();
                if !surfaces {
                    // Only a vertex with a single usable sheet, on a primitive,
                    // leaves the facets' miter.
                    if let [level @ Level::Primitive { .. }] = levels[..] {
                        return p + miter(p, &[level], delta).clamp_length_max(limit);
                    }
                    // In the fan's own order: the sums of the facets' miter
                    // before sheets, so its offsets are the same bit for bit.
                    let faces = topo.vertex_faces(v).iter();
                    let d = facet_miter(faces.map(|&f| crosses[f as usize]), delta);
                    // A sheet on a plane still lands exactly on the moved
                    // plane (see `onto_planes`).
                    let planes: Vec<Level> = levels.into_iter().filter(Level::is_plane).collect();
                    let x = onto_planes(p + d, &planes, delta);
                    return p + (x - p).clamp_length_max(limit);
                }
                p + miter(p, &levels, delta).clamp_length_max(limit)
            })
            .collect()
    }

    /// Puts every vertex with one sheet on a primitive (a smooth vertex of a
    /// plane, sphere, cylinder or cone patch) back on the parallel surface
    /// it was on in `before`, along the primitive's normal line through it,
    /// and every vertex on a crease or corner back on the parallel planes
    /// of its sheets that lie on planes (the least move onto all of them);
    /// the others stay. `before` and `after` are positions of the mesh these
    /// sheets were built on. Why: relaxation projects onto the facets of the
    /// pre-relaxation mesh, whose chords are off the offset cylinder; on
    /// 00007974_5 (sigma 0.002, d = 0.2%) that left patch 10's vertices
    /// up to 0.03 inside it, a sixth of d. A crease vertex slides along the
    /// chord of its neighbours, which leaves the plane wherever they are
    /// off it by a little, and the facets' miter of the next step builds
    /// on that (see `onto_planes`).
    pub fn onto_primitives(&self, before: &[DVec3], after: &mut [DVec3]) {
        after.par_iter_mut().enumerate().for_each(|(v, x)| {
            let (Some(sheets), Some(&p)) = (self.vertex_sheets(v), before.get(v)) else {
                return;
            };
            if sheets.len() > 1 {
                let planes: Vec<Level> = sheets
                    .iter()
                    .filter_map(|sheet| {
                        let shape = self.shapes[sheet.shape? as usize];
                        let Shape::Plane { .. } = shape else {
                            return None;
                        };
                        let (at_start, _) = shape.signed_distance(p)?;
                        Some(Level::Primitive {
                            shape,
                            sign: 1.0,
                            at_start,
                        })
                    })
                    .collect();
                *x = onto_planes(*x, &planes, 0.0);
                return;
            }
            let [sheet] = sheets else {
                return;
            };
            let Some(shape) = sheet.shape.map(|s| self.shapes[s as usize]) else {
                return;
            };
            if let (Some((want, _)), Some((now, n))) =
                (shape.signed_distance(p), shape.signed_distance(*x))
            {
                *x -= n * (now - want);
            }
        });
    }

    /// The outward normal at `mesh`'s vertex `v` of its sheet that holds
    /// `face` (the primitive's where the sheet has one, else its faces'
    /// area-weighted mean); `crosses` are `mesh`'s face cross products.
    /// `None` if `face` is not at `v` or the normal is undefined.
    pub fn sheet_normal(
        &self,
        mesh: &TriMesh,
        v: usize,
        face: u32,
        crosses: &[DVec3],
    ) -> Option<DVec3> {
        let p = *mesh.positions.get(v)?;
        let sheet = self
            .vertex_sheets(v)?
            .iter()
            .find(|s| self.sheet_faces(s).contains(&face))?;
        self.level(sheet, p, crosses)?.eval(p).map(|(_, n)| n)
    }

    /// Sheet `sheet`'s level function at `p`.
    fn level(&self, sheet: &Sheet, p: DVec3, crosses: &[DVec3]) -> Option<Level> {
        let faces = self.sheet_faces(sheet);
        let mean = faces
            .iter()
            .map(|&f| crosses[f as usize])
            .sum::<DVec3>()
            .try_normalize()?;
        let cos_tilt = MAX_PRIMITIVE_TILT_DEGREES.to_radians().cos();
        let primitive = sheet.shape.and_then(|s| {
            let shape = self.shapes[s as usize];
            let (value, n) = shape.signed_distance(p)?;
            let sign = if n.dot(mean) < 0.0 { -1.0 } else { 1.0 };
            (sign * n.dot(mean) >= cos_tilt).then_some(Level::Primitive {
                shape,
                sign,
                at_start: sign * value,
            })
        });
        Some(primitive.unwrap_or(Level::Plane {
            normal: mean,
            point: p,
        }))
    }
}

/// A sheet's signed distance function, oriented along its outward normal.
#[derive(Clone, Copy, Debug)]
enum Level {
    /// The plane through the vertex with the sheet's mean normal.
    Plane { normal: DVec3, point: DVec3 },
    /// The patch's primitive, `sign` times its signed distance; `at_start`
    /// is the (oriented) value at the vertex.
    Primitive {
        shape: Shape,
        sign: f64,
        at_start: f64,
    },
}

impl Level {
    /// Whether this is a plane primitive's level.
    fn is_plane(&self) -> bool {
        matches!(
            self,
            Level::Primitive {
                shape: Shape::Plane { .. },
                ..
            }
        )
    }

    /// How far `x` is beyond this sheet's level at the vertex, and the
    /// gradient (unit); `None` where the primitive has none (its axis).
    fn eval(&self, x: DVec3) -> Option<(f64, DVec3)> {
        match *self {
            Level::Plane { normal, point } => Some((normal.dot(x - point), normal)),
            Level::Primitive {
                shape,
                sign,
                at_start,
            } => {
                let (value, n) = shape.signed_distance(x)?;
                Some((sign * value - at_start, n * sign))
            }
        }
    }
}

/// The move from `p` that puts it at `delta` beyond every sheet's level
/// (least squares, Gauss-Newton on the primitives' distances): along one
/// sheet's normal line; for two, to the point of their moved line nearest to
/// `p + delta * mean normal`; for a corner, to its point. Every sheet counts
/// the same: the miter is a condition per sheet, whatever its area.
fn miter(p: DVec3, levels: &[Level], delta: f64) -> DVec3 {
    let Some(nbar) = levels
        .iter()
        .filter_map(|l| l.eval(p).map(|(_, n)| n))
        .sum::<DVec3>()
        .try_normalize()
    else {
        return DVec3::ZERO;
    };
    if let [level] = levels {
        // A normal line is straight: one sheet needs no iteration.
        return level.eval(p).map_or(nbar * delta, |(_, n)| n * delta);
    }
    let weight = REGULARISE * levels.len() as f64;
    let rest = p + nbar * delta;
    let mut x = p;
    for _ in 0..GAUSS_NEWTON_ITERATIONS {
        let mut m = DMat3::IDENTITY * weight;
        let mut rhs = (rest - x) * weight;
        for level in levels {
            let Some((value, n)) = level.eval(x) else {
                continue;
            };
            m += DMat3::from_cols(n * n.x, n * n.y, n * n.z);
            rhs += n * (delta - value);
        }
        let dx = m.inverse() * rhs;
        if !dx.is_finite() {
            return nbar * delta;
        }
        x += dx;
        if dx.length() <= 1e-12 * delta.abs() {
            break;
        }
    }
    x - p
}

/// `x` moved the least distance that puts it at `delta` beyond each of the
/// plane levels `planes` (their conditions are linear: one solve), in
/// their order, skipping a plane within [`MIN_PLANE_ANGLE_DEGREES`] of the
/// ones taken before it (or of their line) and any beyond three.
///
/// Why (ours): the facets' miter is a least squares over all
/// of a crease vertex's facets, held towards the mean normal, so it lands
/// a little off each plane, and the relaxation's slide along a crease's
/// chord adds to that. Step after step the error grows, because the next
/// miter starts from the tilted facets: on the prepared featuretype export
/// at +2% the bottom rims of its holes ended at heights spread by 4.2e-4
/// (standard deviation, 1/240 of the offset) against 0 for the plane's
/// other vertices, and the faces between turned by up to 27 degrees.
fn onto_planes(x: DVec3, planes: &[Level], delta: f64) -> DVec3 {
    // A plane nearly parallel to those taken would set the point across
    // their line by the levels' error over the sine of the angle between
    // them: two patches of a B-rep meeting at a few degrees slid a crease
    // vertex of shell1 at -2% by half its neighbours' spacing (min angle
    // 11.6 -> 8.9). Such a plane is left to the facets.
    let min_sin = MIN_PLANE_ANGLE_DEGREES.to_radians().sin();
    let mut normals: Vec<DVec3> = Vec::with_capacity(3);
    let mut taken: Vec<Level> = Vec::with_capacity(3);
    for level in planes {
        let Some((_, n)) = level.eval(x) else {
            continue;
        };
        let clear = match normals.as_slice() {
            [] => true,
            [a] => a.cross(n).length() >= min_sin,
            [a, b] => a.cross(*b).normalize_or_zero().dot(n).abs() >= min_sin,
            _ => false,
        };
        if clear {
            normals.push(n);
            taken.push(*level);
        }
    }
    let planes = &taken[..];
    if planes.is_empty() {
        return x;
    }
    let mut m = DMat3::IDENTITY * PLANE_REGULARISE;
    for n in &normals {
        m += DMat3::from_cols(*n * n.x, *n * n.y, *n * n.z);
    }
    let inverse = m.inverse();
    if !inverse.is_finite() {
        return x;
    }
    // The damping leaves PLANE_REGULARISE of each residual; a second solve
    // takes that to rounding.
    let mut y = x;
    for _ in 0..2 {
        let rhs: DVec3 = planes
            .iter()
            .filter_map(|level| level.eval(y))
            .map(|(value, n)| n * (delta - value))
            .sum();
        y += inverse * rhs;
    }
    y
}

/// Smallest angle (degrees) between the planes [`onto_planes`] puts a
/// point on together.
const MIN_PLANE_ANGLE_DEGREES: f64 = 15.0;

/// Damping of [`onto_planes`]' solve: it only picks the least move along
/// the directions the planes leave free (a crease's line, a plane's own).
const PLANE_REGULARISE: f64 = 1e-9;

/// The move that puts every facet's plane (`crosses`: the facets' cross
/// products, twice their area along their normals) at `delta`, in least
/// squares weighted by area, held towards `delta` times the mean normal
/// along the crease's line (weight [`FACET_REGULARISE`]).
fn facet_miter(crosses: impl Iterator<Item = DVec3>, delta: f64) -> DVec3 {
    let mut m = DMat3::ZERO;
    let mut rhs = DVec3::ZERO;
    let mut normal = DVec3::ZERO;
    let mut area = 0.0;
    for c in crosses {
        let a = 0.5 * c.length();
        if a <= 0.0 {
            continue;
        }
        let n = c / (2.0 * a);
        m += DMat3::from_cols(n * n.x, n * n.y, n * n.z) * a;
        rhs += n * (a * delta);
        normal += n * a;
        area += a;
    }
    if area <= 0.0 {
        return DVec3::ZERO;
    }
    let nbar = normal.normalize_or_zero();
    m += DMat3::IDENTITY * (FACET_REGULARISE * area);
    rhs += nbar * (FACET_REGULARISE * area * delta);
    let d = m.inverse() * rhs;
    if d.is_finite() { d } else { nbar * delta }
}

#[cfg(test)]
mod tests;
