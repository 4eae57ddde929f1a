//! Mesh validation: reject what cannot be offset, repair what can be repaired
//! unambiguously, and report everything.
//!
//! Order matters and is fixed: hard errors on raw data first (empty,
//! non-finite, bad indices), then the optional weld (it can create degenerate
//! and duplicate faces), then face and vertex clean-up, then the topological
//! checks on the cleaned mesh: non-manifold edges, cracks, orientation.
//!
//! Default policy: repairs that lose nothing of the surface (dropping
//! degenerate or duplicate faces, unused vertices) happen with a warning;
//! anything that needs a decision (non-manifold edges, unwelded cracks,
//! inconsistent orientation) is an error whose message names the option
//! that makes the decision.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use glam::DVec3;

use super::{MeshError, Topology, TriMesh, Warning};

/// Number of non-manifold edges listed in [`MeshError::NonManifoldEdges`].
const LISTED_EDGES: usize = 10;

/// What validation may repair or accept instead of failing.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidateOptions {
    /// Keep edges with more than two faces (warning instead of error).
    pub allow_non_manifold: bool,
    /// Keep near-coincident unwelded boundary vertices (warning instead of error).
    pub allow_cracks: bool,
    /// Re-orient each component consistently (closed ones outward) instead of failing.
    pub fix_orientation: bool,
    /// Weld vertices closer than this distance (model units) before the checks.
    pub weld: Option<f64>,
    /// Crack detection distance as a fraction of the bounding-box diagonal.
    pub crack_tolerance: f64,
}

impl Default for ValidateOptions {
    fn default() -> Self {
        ValidateOptions {
            allow_non_manifold: false,
            allow_cracks: false,
            fix_orientation: false,
            weld: None,
            crack_tolerance: 1e-6,
        }
    }
}

/// Result of [`validate_tracked`]: warnings plus where faces and vertices came from.
#[derive(Clone, Debug, Default)]
pub struct Validated {
    /// Non-fatal findings and repairs.
    pub warnings: Vec<Warning>,
    /// For each remaining face, its index in the mesh as passed in.
    pub face_origin: Vec<u32>,
    /// For each remaining vertex, its index in the mesh as passed in (after a
    /// weld: the vertex it was merged into).
    pub vertex_origin: Vec<u32>,
}

/// Validates and repairs `mesh` in place (see the module docs for the policy);
/// `path` only names the file in errors.
pub fn validate(
    mesh: &mut TriMesh,
    path: &Path,
    options: &ValidateOptions,
) -> Result<Vec<Warning>, MeshError> {
    validate_tracked(mesh, path, options).map(|v| v.warnings)
}

/// [`validate`], also returning the face and vertex provenance maps.
pub fn validate_tracked(
    mesh: &mut TriMesh,
    path: &Path,
    options: &ValidateOptions,
) -> Result<Validated, MeshError> {
    let path_buf = || path.to_path_buf();
    if mesh.faces.is_empty() || mesh.positions.is_empty() {
        return Err(MeshError::Empty { path: path_buf() });
    }
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        let p = mesh.positions[v];
        return Err(MeshError::NonFinite {
            path: path_buf(),
            vertex: v,
            coords: format!("({}, {}, {})", p.x, p.y, p.z),
        });
    }
    let n = mesh.positions.len();
    for (f, tri) in mesh.faces.iter().enumerate() {
        if let Some(&i) = tri.iter().find(|&&i| i as usize >= n) {
            return Err(MeshError::IndexOutOfRange {
                path: path_buf(),
                face: f,
                index: i64::from(i),
                num_vertices: n,
                line: None,
            });
        }
    }
    if let Some(p) = &mesh.patches
        && p.len() != mesh.faces.len()
    {
        return Err(MeshError::Parse {
            path: path_buf(),
            line: None,
            msg: format!(
                "the mesh has {} patch ids for {} faces",
                p.len(),
                mesh.faces.len()
            ),
        });
    }

    let mut out = Validated {
        warnings: Vec::new(),
        face_origin: (0..mesh.faces.len() as u32).collect(),
        vertex_origin: (0..n as u32).collect(),
    };

    if let Some(eps) = options.weld.filter(|e| e.is_finite() && *e >= 0.0) {
        let merged = weld_vertices(mesh, eps);
        if merged > 0 {
            out.warnings.push(Warning::VerticesWelded { merged, eps });
        }
    }

    drop_degenerate_faces(mesh, &mut out);
    drop_duplicate_faces(mesh, &mut out);
    if mesh.faces.is_empty() {
        return Err(MeshError::Empty { path: path_buf() });
    }
    drop_unreferenced_vertices(mesh, &mut out);

    let topo = Topology::new(mesh);
    let nm = topo.non_manifold_edges();
    if !nm.is_empty() {
        if !options.allow_non_manifold {
            let first = nm
                .iter()
                .take(LISTED_EDGES)
                .map(|&e| {
                    let [a, b] = topo.edge(e as usize);
                    let (a, b) = (out.vertex_origin[a as usize], out.vertex_origin[b as usize]);
                    (a.min(b), a.max(b))
                })
                .collect();
            return Err(MeshError::NonManifoldEdges {
                path: path_buf(),
                count: nm.len(),
                first,
            });
        }
        out.warnings
            .push(Warning::NonManifoldEdgesKept { count: nm.len() });
    }

    if options.weld.is_none()
        && let Some(crack) = find_cracks(mesh, &topo, options.crack_tolerance)
    {
        if !options.allow_cracks {
            return Err(MeshError::Cracks {
                path: path_buf(),
                count: crack.count,
                tolerance: crack.tolerance,
                suggested_eps: crack.suggested_eps,
            });
        }
        out.warnings
            .push(Warning::CracksKept { count: crack.count });
    }

    if options.fix_orientation {
        let flipped = reorient(mesh, &topo);
        if flipped > 0 {
            out.warnings.push(Warning::FacesReoriented { flipped });
            let after = Topology::new(mesh);
            if !after.is_consistently_oriented() {
                return Err(MeshError::NonOrientable {
                    path: path_buf(),
                    count: after.inconsistent_edges().len(),
                });
            }
        } else if !topo.is_consistently_oriented() {
            return Err(MeshError::NonOrientable {
                path: path_buf(),
                count: topo.inconsistent_edges().len(),
            });
        }
    } else {
        if !topo.is_consistently_oriented() {
            return Err(MeshError::InconsistentOrientation {
                path: path_buf(),
                count: topo.inconsistent_edges().len(),
            });
        }
        let inside_out = closed_component_volumes(mesh, &topo)
            .iter()
            .filter(|v| v.is_some_and(|v| v < 0.0))
            .count();
        if inside_out > 0 {
            out.warnings.push(Warning::InsideOut {
                components: inside_out,
            });
        }
    }
    Ok(out)
}

/// Keeps the faces with `keep[f]`, carrying patch ids and provenance along.
fn retain_faces(mesh: &mut TriMesh, out: &mut Validated, keep: &[bool]) {
    let mut k = 0;
    mesh.faces.retain(|_| {
        k += 1;
        keep[k - 1]
    });
    if let Some(p) = mesh.patches.as_mut() {
        let mut k = 0;
        p.retain(|_| {
            k += 1;
            keep[k - 1]
        });
    }
    let mut k = 0;
    out.face_origin.retain(|_| {
        k += 1;
        keep[k - 1]
    });
}

/// Whether a triangle has (numerically) zero area: twice its area is below
/// 1e-12 of its longest edge squared, i.e. its smallest angle is ~1e-12 rad.
/// That is far below any real sliver (raw CAD tessellations go down to ~0.5
/// degrees) but catches collinear corners despite rounding.
fn is_zero_area(a: DVec3, b: DVec3, c: DVec3) -> bool {
    let cross = (b - a).cross(c - a).length();
    let longest = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    cross <= 1e-12 * longest
}

/// Drops faces with a repeated corner or zero area.
fn drop_degenerate_faces(mesh: &mut TriMesh, out: &mut Validated) {
    let keep: Vec<bool> = mesh
        .faces
        .iter()
        .map(|&[a, b, c]| {
            a != b
                && b != c
                && c != a
                && !is_zero_area(
                    mesh.positions[a as usize],
                    mesh.positions[b as usize],
                    mesh.positions[c as usize],
                )
        })
        .collect();
    if let Some(first) = keep.iter().position(|k| !k) {
        out.warnings.push(Warning::DegenerateFacesDropped {
            count: keep.iter().filter(|k| !**k).count(),
            first_face: out.face_origin[first] as usize,
        });
        retain_faces(mesh, out, &keep);
    }
}

/// Drops faces on the same three vertices as an earlier face, in either
/// orientation (an opposite pair is a zero-thickness double wall, which
/// offsetting cannot use either), keeping the first.
fn drop_duplicate_faces(mesh: &mut TriMesh, out: &mut Validated) {
    let mut seen = HashSet::with_capacity(mesh.faces.len());
    let keep: Vec<bool> = mesh
        .faces
        .iter()
        .map(|f| {
            let mut s = *f;
            s.sort_unstable();
            seen.insert(s)
        })
        .collect();
    if let Some(first) = keep.iter().position(|k| !k) {
        out.warnings.push(Warning::DuplicateFacesDropped {
            count: keep.iter().filter(|k| !**k).count(),
            first_face: out.face_origin[first] as usize,
        });
        retain_faces(mesh, out, &keep);
    }
}

/// Removes vertices no face uses, renumbering faces (order of the rest kept).
fn drop_unreferenced_vertices(mesh: &mut TriMesh, out: &mut Validated) {
    let mut new_index = vec![u32::MAX; mesh.positions.len()];
    for f in &mesh.faces {
        for &v in f {
            new_index[v as usize] = 0;
        }
    }
    let mut next = 0u32;
    for slot in new_index.iter_mut() {
        if *slot == 0 {
            *slot = next;
            next += 1;
        }
    }
    let dropped = mesh.positions.len() - next as usize;
    if dropped == 0 {
        return;
    }
    let mut k = 0;
    mesh.positions.retain(|_| {
        k += 1;
        new_index[k - 1] != u32::MAX
    });
    let mut k = 0;
    out.vertex_origin.retain(|_| {
        k += 1;
        new_index[k - 1] != u32::MAX
    });
    for f in &mut mesh.faces {
        for v in f.iter_mut() {
            *v = new_index[*v as usize];
        }
    }
    out.warnings
        .push(Warning::UnreferencedVerticesDropped { count: dropped });
}

/// Grid cell of `p` for cell size `h` (saturating for huge coordinates).
fn cell(p: DVec3, h: f64) -> [i64; 3] {
    (p / h).floor().to_array().map(|c| c as i64)
}

/// The 27 cells around (and including) `c`.
fn neighbour_cells(c: [i64; 3]) -> impl Iterator<Item = [i64; 3]> {
    (-1i64..=1).flat_map(move |dx| {
        (-1i64..=1).flat_map(move |dy| {
            (-1i64..=1).map(move |dz| {
                [
                    c[0].saturating_add(dx),
                    c[1].saturating_add(dy),
                    c[2].saturating_add(dz),
                ]
            })
        })
    })
}

/// Merges each vertex into the lowest-indexed earlier vertex within `eps`
/// (spatial hash with cell size `eps`, so only 27 cells are searched), and
/// renumbers faces; merged vertices become unreferenced and are dropped later.
/// Returns how many vertices were merged.
pub fn weld_vertices(mesh: &mut TriMesh, eps: f64) -> usize {
    // Cells must not be so small that coordinates / cell saturate the i64
    // cell index (all vertices would share one cell and the search would turn
    // quadratic): never below 1e-12 of the largest coordinate. Larger cells
    // than `eps` are still correct, only slower.
    let max_coord = mesh
        .positions
        .iter()
        .fold(0.0f64, |m, p| m.max(p.abs().max_element()));
    let h = eps.max(1e-12 * max_coord).max(f64::MIN_POSITIVE);
    let eps2 = eps * eps;
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    let mut target: Vec<u32> = Vec::with_capacity(mesh.positions.len());
    let mut merged = 0;
    for (i, &p) in mesh.positions.iter().enumerate() {
        let c = cell(p, h);
        let rep = neighbour_cells(c)
            .filter_map(|nc| grid.get(&nc))
            .flatten()
            .copied()
            .filter(|&r| mesh.positions[r as usize].distance_squared(p) <= eps2)
            .min();
        match rep {
            Some(r) => {
                target.push(r);
                merged += 1;
            }
            None => {
                target.push(i as u32);
                grid.entry(c).or_default().push(i as u32);
            }
        }
    }
    for f in &mut mesh.faces {
        for v in f.iter_mut() {
            *v = target[*v as usize];
        }
    }
    merged
}

/// Unwelded boundary vertices found by [`find_cracks`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrackReport {
    /// Boundary vertices with another, non-adjacent boundary vertex within `tolerance`.
    pub count: usize,
    /// Detection distance, model units.
    pub tolerance: f64,
    /// A weld distance that merges every twin found: twice the largest twin
    /// distance, at least 1e-8 of the diagonal, rounded up to 2 digits.
    pub suggested_eps: f64,
}

/// Rounds `x > 0` up to two significant digits, so the suggestion prints short
/// and still covers `x`.
fn round_up_2_digits(x: f64) -> f64 {
    let e = x.log10().floor() - 1.0;
    let unit = 10f64.powf(e);
    let r = (x / unit).ceil() * unit;
    // Printing `r` may still round below x; nudge until it does not.
    if r < x { r + unit } else { r }
}

/// Finds boundary vertices that have another boundary vertex (not joined to
/// it by an edge) within `relative_tolerance` times the bounding-box diagonal:
/// the signature of faces that should share vertices but do not.
pub fn find_cracks(
    mesh: &TriMesh,
    topo: &Topology,
    relative_tolerance: f64,
) -> Option<CrackReport> {
    if topo.is_closed() {
        return None;
    }
    let (lo, hi) = mesh.bounding_box()?;
    let diag = (hi - lo).length();
    let tol = relative_tolerance * diag;
    // Also rejects NaN (a mesh with non-finite coordinates).
    if tol.is_nan() || tol <= 0.0 {
        return None;
    }
    let mut is_boundary = vec![false; mesh.positions.len()];
    for &e in topo.boundary_edges() {
        for v in topo.edge(e as usize) {
            if let Some(b) = is_boundary.get_mut(v as usize) {
                *b = true;
            }
        }
    }
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (v, _) in is_boundary.iter().enumerate().filter(|(_, b)| **b) {
        grid.entry(cell(mesh.positions[v], tol))
            .or_default()
            .push(v as u32);
    }
    let (mut count, mut max_dist) = (0usize, 0.0f64);
    for (v, _) in is_boundary.iter().enumerate().filter(|(_, b)| **b) {
        let p = mesh.positions[v];
        let nearest = neighbour_cells(cell(p, tol))
            .filter_map(|c| grid.get(&c))
            .flatten()
            .filter(|&&w| w as usize != v && !topo.vertex_neighbors(v).contains(&w))
            .map(|&w| mesh.positions[w as usize].distance(p))
            .filter(|&d| d <= tol)
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        if let Some(d) = nearest {
            count += 1;
            max_dist = max_dist.max(d);
        }
    }
    (count > 0).then(|| CrackReport {
        count,
        tolerance: tol,
        suggested_eps: round_up_2_digits((2.0 * max_dist).max(1e-8 * diag)),
    })
}

/// Whether each component is closed: every one of its edges has two faces.
fn closed_components(topo: &Topology) -> Vec<bool> {
    let labels = topo.face_components();
    let mut closed = vec![true; topo.num_components()];
    for e in 0..topo.num_edges() {
        if topo.edge_faces(e).len() != 2 {
            for &f in topo.edge_faces(e) {
                closed[labels[f as usize] as usize] = false;
            }
        }
    }
    closed
}

/// Signed volume of each component that is closed (every edge has two faces),
/// `None` for open or non-manifold ones. Measured about the bounding-box
/// centre to keep the sum well conditioned for parts far from the origin.
pub fn closed_component_volumes(mesh: &TriMesh, topo: &Topology) -> Vec<Option<f64>> {
    let labels = topo.face_components();
    let closed = closed_components(topo);
    let origin = mesh
        .bounding_box()
        .map_or(DVec3::ZERO, |(lo, hi)| 0.5 * (lo + hi));
    let mut vol = vec![0.0f64; topo.num_components()];
    for (f, &[a, b, c]) in mesh.faces.iter().enumerate() {
        let p = |i: u32| mesh.positions[i as usize] - origin;
        vol[labels[f] as usize] += p(a).dot(p(b).cross(p(c))) / 6.0;
    }
    vol.into_iter()
        .zip(closed)
        .map(|(v, c)| c.then_some(v))
        .collect()
}

/// Re-orients faces: a breadth-first walk over two-face edges makes every
/// face agree with the first face of its region. Closed components are then
/// flipped whole if their volume is negative (outward normals); open regions
/// keep the orientation of the majority of their faces, so the fewest faces
/// change. Returns the number of faces whose orientation changed.
pub fn reorient(mesh: &mut TriMesh, topo: &Topology) -> usize {
    let nf = mesh.faces.len();
    let closed = closed_components(topo);
    let labels = topo.face_components();
    let mut flip = vec![false; nf];
    let mut visited = vec![false; nf];
    let mut region: Vec<u32> = Vec::new();
    for seed in 0..nf {
        if visited[seed] {
            continue;
        }
        visited[seed] = true;
        region.clear();
        region.push(seed as u32);
        // `region` doubles as the BFS queue: faces are appended as reached.
        let mut head = 0;
        while head < region.len() {
            let f = region[head];
            head += 1;
            for e in topo.face_edges(f as usize) {
                let e = e as usize;
                let faces = topo.edge_faces(e);
                if faces.len() != 2 {
                    continue; // no well-defined neighbour across boundary or non-manifold edges
                }
                let fwd = topo.edge_face_forward(e);
                let (me, other) = if faces[0] == f { (0, 1) } else { (1, 0) };
                let g = faces[other] as usize;
                if visited[g] {
                    continue;
                }
                // Consistent neighbours run the shared edge in opposite directions.
                let my_dir = fwd[me] ^ flip[f as usize];
                flip[g] = my_dir == fwd[other];
                visited[g] = true;
                region.push(g as u32);
            }
        }
        if !closed[labels[seed] as usize] {
            let flipped = region.iter().filter(|&&f| flip[f as usize]).count();
            if 2 * flipped > region.len() {
                for &f in &region {
                    flip[f as usize] = !flip[f as usize];
                }
            }
        }
    }
    for (f, tri) in mesh.faces.iter_mut().enumerate() {
        if flip[f] {
            tri.swap(1, 2);
        }
    }
    let volumes = closed_component_volumes(mesh, topo);
    for (f, tri) in mesh.faces.iter_mut().enumerate() {
        if volumes[labels[f] as usize].is_some_and(|v| v < 0.0) {
            tri.swap(1, 2);
            flip[f] = !flip[f];
        }
    }
    flip.iter().filter(|&&x| x).count()
}
