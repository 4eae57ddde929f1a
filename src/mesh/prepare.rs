//! Preparation: turn what CAD systems export (unwelded STL, raw
//! tessellations with needles and part-long edges) into what the offset
//! needs (a clean, consistently oriented manifold with well-shaped triangles
//! whose edges are a few sigma), and report every change.
//!
//! The stages are the existing validation repairs (weld, degenerate and
//! duplicate faces, unused vertices, orientation; see
//! [`crate::mesh::validation`]) followed by feature-preserving isotropic
//! remeshing ([`crate::mesh::remesh()`]). [`suitability`] tells the offset
//! command and the editor whether a mesh needs this, and why.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;

use super::remesh::{DEFAULT_CURVATURE_ANGLE, RemeshError, RemeshOptions, remesh};
use super::sliver_patches::MergedSliver;
use super::torn_faces::torn_edges;
use super::validation::{ValidateOptions, find_cracks, validate_tracked};
use super::{MeshError, Topology, TriMesh, Warning, inverted_faces};
use crate::spatial::Bvh;

/// Default smoothing width as a fraction of the bounding box's major axis
/// (the offset's default, docs/DESIGN.md section 3).
pub const DEFAULT_SIGMA: f64 = 0.005;

/// Default target edge length in sigmas: splits happen above 4/3 of it
/// (4 sigma), comfortably below the 6-sigma limit of [`suitability`], and
/// face barycentres end up about 1.7 sigma apart, which samples the
/// Gaussian finely; 4 sigma would leave edges up to
/// 5.3 sigma, and 2 sigma would cost 2.25 times the faces for little gain.
pub const DEFAULT_EDGE_SIGMAS: f64 = 3.0;

/// Default width, in sigmas, below which a patch is a sliver to merge
/// ([`crate::mesh::merge_sliver_patches`]): the remesher's shortest edge is a twentieth of
/// its target (0.15 sigma at the default 3 sigma), so a narrower strip
/// between two kept feature curves can only be tiled by slivers, and the
/// field cannot resolve it either. The narrowest real B-rep face in the
/// gallery besides the 0.007-sigma chamfer of NH-Rep 00007974_5 is 0.74 sigma
/// wide, well clear of this.
pub const DEFAULT_SLIVER_SIGMAS: f64 = 0.1;

/// Default of [`PrepareOptions::max_deviation`], a fraction of the major
/// axis: a fifth of the 1e-3 the offset tolerates.
pub const DEFAULT_MAX_DEVIATION: f64 = 2e-4;

/// Default RMS distance, as a fraction of the major axis, within which a
/// patch's vertices count as lying on a plane, sphere, cylinder or cone
/// ([`PrepareOptions::primitive_tolerance`]): B-rep exports store their
/// vertices to 6-7 significant digits, and a free-form patch that happens to
/// be nearly a cylinder misses by far more.
pub const DEFAULT_PRIMITIVE_TOLERANCE: f64 = 1e-6;

/// Default weld distance as a fraction of the bounding-box diagonal: the
/// distance below which validation calls near-coincident boundary vertices
/// cracks, so the default weld closes exactly what validation complains about.
/// It is only applied to a mesh that has such cracks: welding a closed
/// assembly would fuse parts that merely touch into non-manifold edges.
pub const DEFAULT_WELD_RELATIVE: f64 = 1e-6;

/// [`suitability`]: smallest acceptable triangle angle, degrees.
pub const SUITABLE_MIN_ANGLE_DEG: f64 = 20.0;
/// [`suitability`]: longest acceptable edge, in sigmas.
pub const SUITABLE_MAX_EDGE_SIGMAS: f64 = 6.0;
/// [`suitability`]: every face barycentre needs a vertex within this many sigmas
/// (the reach of the offset's per-sample Jacobian pattern).
pub const SUITABLE_REACH_SIGMAS: f64 = 10.0;

/// How the remeshing target edge length is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EdgeLength {
    /// A multiple of sigma.
    Sigmas(f64),
    /// Model units.
    Absolute(f64),
}

impl EdgeLength {
    /// The length in model units for smoothing width `sigma` (model units).
    pub fn resolve(self, sigma: f64) -> f64 {
        match self {
            EdgeLength::Sigmas(k) => k * sigma,
            EdgeLength::Absolute(l) => l,
        }
    }
}

/// Settings of [`prepare`]; the defaults suit the offset's default sigma.
#[derive(Clone, Debug, PartialEq)]
pub struct PrepareOptions {
    /// Smoothing width as a fraction of the bounding box's major axis (default 0.005).
    pub sigma: f64,
    /// Smoothing width in model units; overrides `sigma` when set.
    pub sigma_abs: Option<f64>,
    /// Target edge length (default 3 sigma, see [`DEFAULT_EDGE_SIGMAS`]).
    pub edge: EdgeLength,
    /// Dihedral angle (degrees) above which an edge is a feature when the
    /// mesh has no patch ids (default 30; patch boundaries are used otherwise).
    pub feature_angle: f64,
    /// Remeshing iterations (default 10, as in pmp-library).
    pub iterations: usize,
    /// Largest chordal deviation of a remeshed edge from a curved input
    /// surface, as a fraction of the major axis (default
    /// [`DEFAULT_MAX_DEVIATION`]): edges get shorter than the target
    /// where a small radius needs it. 0 leaves only the angle bound.
    pub max_deviation: f64,
    /// Largest angle (degrees) one remeshed edge may turn through on a
    /// curved patch or feature curve (default 15, see
    /// [`RemeshOptions::curvature_angle`]): with `max_deviation`, what makes
    /// edges shorter than the target on small radii. Larger values give
    /// fewer, longer edges on fillets and small holes.
    pub curvature_angle: f64,
    /// Weld distance in model units, applied to all vertices; `None` (the
    /// default) welds only when the mesh has cracks (boundary vertices with
    /// a twin within [`DEFAULT_WELD_RELATIVE`] of the bounding-box diagonal),
    /// with the larger of that distance and the one the crack search
    /// suggests; `Some(0.0)` merges only identical positions.
    pub weld: Option<f64>,
    /// Re-orient inconsistent faces (closed parts outward) instead of failing (default false).
    pub fix_orientation: bool,
    /// Run the remeshing stage (default true); without it only repairs happen.
    pub remesh: bool,
    /// Patches narrower than this many sigmas (`2 area / perimeter`) are
    /// merged into a neighbour before remeshing (default 0.1, see
    /// [`DEFAULT_SLIVER_SIGMAS`]); 0 keeps every patch.
    pub sliver_width: f64,
    /// Patches whose vertices lie on a plane, sphere, cylinder or cone to
    /// within this RMS distance (fraction of the major axis; default
    /// [`DEFAULT_PRIMITIVE_TOLERANCE`]) are remeshed onto that surface, not
    /// onto its chords, so a coarsely tessellated hole keeps its radius; 0
    /// remeshes onto the input triangles everywhere.
    pub primitive_tolerance: f64,
    /// Refuse to remesh when equilateral triangles of the target edge would
    /// need more faces than this (default 5 million): a mistyped edge length
    /// should be an error, not an exhausted machine.
    pub max_faces: usize,
    /// Prepare a mesh even when faces are torn across it ([`torn_edges`]:
    /// long edges folding back beside faces that cross the surface, the mark
    /// of shifted vertex indices). Default false: such a mesh is refused at
    /// once, before a remeshing that would take minutes and give nothing
    /// that can be offset.
    pub allow_torn: bool,
    /// Name used for the mesh in error messages (default `mesh`).
    pub source: PathBuf,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            sigma: DEFAULT_SIGMA,
            sigma_abs: None,
            edge: EdgeLength::Sigmas(DEFAULT_EDGE_SIGMAS),
            feature_angle: 30.0,
            iterations: 10,
            max_deviation: DEFAULT_MAX_DEVIATION,
            curvature_angle: DEFAULT_CURVATURE_ANGLE,
            weld: None,
            fix_orientation: false,
            remesh: true,
            sliver_width: DEFAULT_SLIVER_SIGMAS,
            primitive_tolerance: DEFAULT_PRIMITIVE_TOLERANCE,
            max_faces: 5_000_000,
            allow_torn: false,
            source: PathBuf::from("mesh"),
        }
    }
}

impl PrepareOptions {
    /// The smoothing width in model units for `mesh`.
    pub fn sigma_for(&self, mesh: &TriMesh) -> f64 {
        self.sigma_abs.unwrap_or(self.sigma * mesh.major_axis())
    }
}

/// What [`prepare`] did, in plain fields (all lengths in model units).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrepareReport {
    /// Vertices of the mesh passed in.
    pub input_vertices: usize,
    /// Faces of the mesh passed in.
    pub input_faces: usize,
    /// Vertices of the prepared mesh.
    pub output_vertices: usize,
    /// Faces of the prepared mesh.
    pub output_faces: usize,
    /// Weld distance used (0 when no weld was needed).
    pub weld_eps: f64,
    /// Vertices merged into another by the weld.
    pub welded_vertices: usize,
    /// Faces dropped for a repeated vertex or zero area.
    pub degenerate_faces: usize,
    /// Faces dropped as duplicates of another face.
    pub duplicate_faces: usize,
    /// Vertices dropped because no face used them.
    pub unreferenced_vertices: usize,
    /// Faces flipped to make the orientation consistent (closed parts outward).
    pub flipped_faces: usize,
    /// Boundary vertices that still have a near twin after the weld (0 when welded).
    pub remaining_cracks: usize,
    /// Every repair and finding of validation, in order.
    pub warnings: Vec<Warning>,
    /// Sliver patches merged into a neighbour before remeshing.
    pub merged_slivers: Vec<MergedSliver>,
    /// Curved patch regions remeshed onto their exact sphere, cylinder or cone.
    pub primitive_patches: usize,
    /// Smoothing width used.
    pub sigma: f64,
    /// Target edge length (0 when remeshing was off).
    pub target_edge: f64,
    /// Remeshing iterations run.
    pub iterations: usize,
    /// Edge splits, collapses and flips of the remeshing.
    pub splits: usize,
    /// See `splits`.
    pub collapses: usize,
    /// See `splits`.
    pub flips: usize,
    /// Feature edges found on the repaired input (patch boundaries or sharp, plus boundary).
    pub feature_edges: usize,
    /// Fixed corner vertices.
    pub corners: usize,
    /// Faces of the result whose normal points against the repaired input's
    /// at their centroid ([`super::inverted_faces`]); 0 without remeshing.
    pub inverted_faces: usize,
    /// Smallest triangle angle of the repaired input, degrees.
    pub min_angle_before: f64,
    /// Smallest triangle angle of the result, degrees.
    pub min_angle_after: f64,
    /// Longest edge of the repaired input.
    pub max_edge_before: f64,
    /// Longest edge of the result.
    pub max_edge_after: f64,
    /// Mean edge length of the result.
    pub mean_edge_after: f64,
    /// Wall-clock time of the repairs, seconds.
    pub repair_seconds: f64,
    /// Wall-clock time of the remeshing, seconds.
    pub remesh_seconds: f64,
    /// Total wall-clock time, seconds.
    pub seconds: f64,
}

impl fmt::Display for PrepareReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.sigma.max(f64::MIN_POSITIVE);
        writeln!(
            f,
            "input           {} vertices, {} faces",
            self.input_vertices, self.input_faces
        )?;
        writeln!(f, "repairs")?;
        if self.weld_eps > 0.0 || self.welded_vertices > 0 {
            writeln!(
                f,
                "  weld          {} vertices merged (distance {:.3e})",
                self.welded_vertices, self.weld_eps
            )?;
        } else {
            writeln!(f, "  weld          none (no cracks found)")?;
        }
        writeln!(
            f,
            "  dropped       {} degenerate faces, {} duplicate faces, {} unused vertices",
            self.degenerate_faces, self.duplicate_faces, self.unreferenced_vertices
        )?;
        writeln!(f, "  orientation   {} faces flipped", self.flipped_faces)?;
        if self.remaining_cracks > 0 {
            writeln!(
                f,
                "  cracks        {} boundary vertices still have a near twin; pass a larger --weld",
                self.remaining_cracks
            )?;
        }
        for m in &self.merged_slivers {
            writeln!(
                f,
                "  sliver        patch {} ({} faces, {:.2e} wide = {:.3} sigma) merged into patch {}",
                m.patch,
                m.faces,
                m.width,
                m.width / s,
                m.into
            )?;
        }
        for w in &self.warnings {
            if matches!(w, Warning::InsideOut { .. } | Warning::CracksKept { .. }) {
                writeln!(f, "  note          {w}")?;
            }
        }
        writeln!(f, "sigma           {:.6e}", self.sigma)?;
        if self.target_edge > 0.0 {
            writeln!(
                f,
                "target edge     {:.6e} ({:.2} sigma)",
                self.target_edge,
                self.target_edge / s
            )?;
            writeln!(
                f,
                "remeshing       {} iterations: {} splits, {} collapses, {} flips; \
                 {} feature edges, {} corners kept; {} curved patches onto their exact primitive",
                self.iterations,
                self.splits,
                self.collapses,
                self.flips,
                self.feature_edges,
                self.corners,
                self.primitive_patches
            )?;
        } else {
            writeln!(f, "remeshing       off")?;
        }
        writeln!(
            f,
            "output          {} vertices, {} faces",
            self.output_vertices, self.output_faces
        )?;
        writeln!(
            f,
            "min angle       {:.2} deg -> {:.2} deg",
            self.min_angle_before, self.min_angle_after
        )?;
        if self.inverted_faces > 0 {
            writeln!(
                f,
                "inverted faces  {} (facing against the input where they lie)",
                self.inverted_faces
            )?;
        }
        writeln!(
            f,
            "max edge        {:.2} sigma -> {:.2} sigma (mean {:.2} sigma)",
            self.max_edge_before / s,
            self.max_edge_after / s,
            self.mean_edge_after / s
        )?;
        write!(
            f,
            "time            {:.3} s (repairs {:.3} s, remeshing {:.3} s)",
            self.seconds, self.repair_seconds, self.remesh_seconds
        )
    }
}

/// A prepared mesh and what was done to it.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The prepared mesh (patch ids kept when the input had them).
    pub mesh: TriMesh,
    /// What was repaired and how the mesh changed.
    pub report: PrepareReport,
}

/// Why a mesh could not be prepared.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// The mesh is invalid in a way the repairs do not decide (non-manifold
    /// edges, inconsistent orientation without `fix_orientation`, ...).
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// Remeshing refused the repaired mesh.
    #[error("{}: remeshing failed: {source}", path.display())]
    Remesh {
        /// The mesh's name.
        path: PathBuf,
        /// What remeshing refused.
        #[source]
        source: RemeshError,
    },
    /// An option is out of range.
    #[error("{0}")]
    BadOption(String),
    /// Faces are torn across the mesh (see [`torn_edges`]).
    #[error(
        "{}: {count} edges of up to {longest_sigmas:.0} sigma (the median edge is {median_sigmas:.1} sigma) fold their faces back onto each other beside faces that pass through the surface, e.g. faces {first_faces:?}: the faces are torn across the part, as when vertex indices are shifted by a `v` line added or lost. Export the file again; --allow-torn prepares it anyway",
        path.display()
    )]
    Torn {
        /// The mesh's name.
        path: PathBuf,
        /// Torn edges.
        count: usize,
        /// The longest, in sigmas.
        longest_sigmas: f64,
        /// The median edge, in sigmas.
        median_sigmas: f64,
        /// Up to five of the faces beside them.
        first_faces: Vec<u32>,
    },
}

/// Smallest triangle angle of `mesh` in degrees (0 for a degenerate face, 180 when empty).
pub fn min_angle_deg(mesh: &TriMesh) -> f64 {
    let angle = |a: DVec3, b: DVec3, c: DVec3| {
        let (u, v) = (b - a, c - a);
        u.cross(v).length().atan2(u.dot(v))
    };
    (0..mesh.num_faces())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            angle(a, b, c).min(angle(b, c, a)).min(angle(c, a, b))
        })
        .fold(std::f64::consts::PI, f64::min)
        .to_degrees()
}

/// Longest edge of `mesh` (0 when empty).
pub fn max_edge_length(mesh: &TriMesh) -> f64 {
    (0..mesh.num_faces())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            a.distance(b).max(b.distance(c)).max(c.distance(a))
        })
        .fold(0.0, f64::max)
}

/// The weld distance for a mesh when none is given: only a mesh with cracks
/// is welded. Meshes that validation will reject anyway (no faces, bad
/// indices, non-finite coordinates) get none; validation names the problem.
fn default_weld(mesh: &TriMesh) -> Option<f64> {
    let n = mesh.positions.len();
    if mesh.faces.is_empty()
        || mesh.positions.iter().any(|p| !p.is_finite())
        || mesh
            .faces
            .iter()
            .any(|f| f.iter().any(|&i| i as usize >= n))
    {
        return None;
    }
    let topo = Topology::new(mesh);
    let crack = find_cracks(mesh, &topo, DEFAULT_WELD_RELATIVE)?;
    Some(
        crack
            .suggested_eps
            .max(DEFAULT_WELD_RELATIVE * mesh.bbox_diagonal()),
    )
}

/// Repairs `mesh` (weld, degenerate / duplicate faces, unused vertices,
/// orientation if asked) and remeshes it isotropically with features kept,
/// reporting each step. The input is not modified.
pub fn prepare(mesh: &TriMesh, options: &PrepareOptions) -> Result<Prepared, PrepareError> {
    let start = Instant::now();
    let path: &Path = &options.source;
    if !(options.sigma.is_finite() && options.sigma > 0.0) {
        return Err(PrepareError::BadOption(format!(
            "sigma {} must be a positive fraction of the major axis",
            options.sigma
        )));
    }
    if let Some(s) = options.sigma_abs
        && !(s.is_finite() && s > 0.0)
    {
        return Err(PrepareError::BadOption(format!(
            "sigma {s} must be a positive length"
        )));
    }
    if let Some(w) = options.weld
        && !(w.is_finite() && w >= 0.0)
    {
        return Err(PrepareError::BadOption(format!(
            "weld distance {w} must be a non-negative length"
        )));
    }
    if !(options.primitive_tolerance.is_finite() && options.primitive_tolerance >= 0.0) {
        return Err(PrepareError::BadOption(format!(
            "primitive tolerance {} must be a non-negative fraction of the major axis",
            options.primitive_tolerance
        )));
    }
    if !(options.sliver_width.is_finite() && options.sliver_width >= 0.0) {
        return Err(PrepareError::BadOption(format!(
            "sliver width {} must be a non-negative number of sigmas",
            options.sliver_width
        )));
    }
    if !(options.curvature_angle.is_finite()
        && options.curvature_angle > 0.0
        && options.curvature_angle <= 90.0)
    {
        return Err(PrepareError::BadOption(format!(
            "curvature angle {} must be a number of degrees in (0, 90]",
            options.curvature_angle
        )));
    }
    if !(options.max_deviation.is_finite() && options.max_deviation >= 0.0) {
        return Err(PrepareError::BadOption(format!(
            "maximum deviation {} must be a non-negative fraction of the major axis",
            options.max_deviation
        )));
    }
    if !options.feature_angle.is_finite() {
        return Err(PrepareError::BadOption(format!(
            "feature angle {} must be a number of degrees",
            options.feature_angle
        )));
    }
    let mut m = mesh.clone();
    let weld_eps = match options.weld {
        Some(w) => Some(w),
        None => default_weld(&m),
    };
    let validate = ValidateOptions {
        weld: weld_eps,
        fix_orientation: options.fix_orientation,
        ..ValidateOptions::default()
    };
    let validated = validate_tracked(&mut m, path, &validate)?;

    let mut report = PrepareReport {
        input_vertices: mesh.num_vertices(),
        input_faces: mesh.num_faces(),
        weld_eps: weld_eps.unwrap_or(0.0),
        ..PrepareReport::default()
    };
    for w in &validated.warnings {
        match *w {
            Warning::VerticesWelded { merged, .. } => report.welded_vertices += merged,
            Warning::DegenerateFacesDropped { count, .. } => report.degenerate_faces += count,
            Warning::DuplicateFacesDropped { count, .. } => report.duplicate_faces += count,
            Warning::UnreferencedVerticesDropped { count } => report.unreferenced_vertices += count,
            Warning::FacesReoriented { flipped } => report.flipped_faces += flipped,
            _ => {}
        }
    }
    report.warnings = validated.warnings;
    let topo = Topology::new(&m);
    let sigma = options.sigma_for(&m);
    if !options.allow_torn {
        let torn = torn_edges(&m, &topo);
        if !torn.is_empty() {
            return Err(PrepareError::Torn {
                path: path.to_path_buf(),
                count: torn.edges.len(),
                longest_sigmas: torn.longest / sigma,
                median_sigmas: torn.median_edge / sigma,
                first_faces: torn.faces.iter().copied().take(5).collect(),
            });
        }
    }
    report.remaining_cracks =
        find_cracks(&m, &topo, ValidateOptions::default().crack_tolerance).map_or(0, |c| c.count);
    report.repair_seconds = start.elapsed().as_secs_f64();

    report.sigma = sigma;
    report.min_angle_before = min_angle_deg(&m);
    report.max_edge_before = max_edge_length(&m);
    if options.remesh {
        let target = options.edge.resolve(report.sigma);
        if !(target.is_finite() && target > 0.0) {
            return Err(PrepareError::BadOption(format!(
                "target edge length {target} must be positive"
            )));
        }
        let estimate = m.total_area() / (3f64.sqrt() / 4.0 * target * target);
        if estimate.is_nan() || estimate > options.max_faces as f64 {
            return Err(PrepareError::BadOption(format!(
                "target edge length {target:.3e} would need about {estimate:.3e} faces \
                 (limit {}); choose a longer edge or a larger sigma, or raise the limit (--max-faces)",
                options.max_faces
            )));
        }
        let t = Instant::now();
        let remeshed = remesh(
            &m,
            &RemeshOptions {
                target_edge: target,
                iterations: options.iterations,
                feature_angle: options.feature_angle,
                max_deviation: options.max_deviation * m.major_axis(),
                curvature_angle: options.curvature_angle,
                sliver_width: options.sliver_width * report.sigma,
                primitive_tolerance: options.primitive_tolerance * m.major_axis(),
                ..RemeshOptions::default()
            },
        )
        .map_err(|source| PrepareError::Remesh {
            path: path.to_path_buf(),
            source,
        })?;
        report.remesh_seconds = t.elapsed().as_secs_f64();
        report.target_edge = target;
        report.iterations = remeshed.stats.iterations;
        report.splits = remeshed.stats.splits;
        report.collapses = remeshed.stats.collapses;
        report.flips = remeshed.stats.flips;
        report.feature_edges = remeshed.stats.feature_edges;
        report.corners = remeshed.stats.corners;
        report.merged_slivers = remeshed.stats.merged_slivers;
        report.primitive_patches = remeshed.stats.primitive_patches;
        report.inverted_faces = inverted_faces(&m, &remeshed.mesh).len();
        m = remeshed.mesh;
    }
    report.output_vertices = m.num_vertices();
    report.output_faces = m.num_faces();
    report.min_angle_after = min_angle_deg(&m);
    report.max_edge_after = max_edge_length(&m);
    report.mean_edge_after = m.mean_edge_length();
    report.seconds = start.elapsed().as_secs_f64();
    Ok(Prepared { mesh: m, report })
}

/// Whether a mesh can be offset as it is, and if not, why.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Suitability {
    /// True when no reason below applies.
    pub suitable: bool,
    /// One human-readable sentence per problem found.
    pub reasons: Vec<String>,
}

impl fmt::Display for Suitability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.suitable {
            return write!(f, "suitable for offsetting");
        }
        write!(f, "needs preparation: {}", self.reasons.join("; "))
    }
}

/// Checks whether `mesh` can be offset with smoothing width `sigma` (model
/// units) without [`prepare`]: minimum angle, edge lengths against sigma,
/// faces too large for the field's reach, cracks and topology problems.
pub fn suitability(mesh: &TriMesh, sigma: f64) -> Suitability {
    let mut reasons = Vec::new();
    if mesh.faces.is_empty() || mesh.positions.is_empty() {
        return Suitability {
            suitable: false,
            reasons: vec!["the mesh has no faces".to_string()],
        };
    }
    let nv = mesh.positions.len();
    if mesh.positions.iter().any(|p| !p.is_finite()) {
        reasons.push("some vertex coordinates are NaN or infinite".to_string());
    }
    if mesh
        .faces
        .iter()
        .any(|f| f.iter().any(|&i| i as usize >= nv))
    {
        reasons.push("some faces use vertex indices out of range".to_string());
    }
    if !reasons.is_empty() {
        return Suitability {
            suitable: false,
            reasons,
        };
    }
    if !(sigma.is_finite() && sigma > 0.0) {
        reasons.push(format!("sigma {sigma} is not a positive length"));
    }
    let min_angle = min_angle_deg(mesh);
    if min_angle < SUITABLE_MIN_ANGLE_DEG {
        reasons.push(format!(
            "smallest triangle angle {min_angle:.2} deg is below {SUITABLE_MIN_ANGLE_DEG} deg"
        ));
    }
    let max_edge = max_edge_length(mesh);
    if sigma > 0.0 && max_edge > SUITABLE_MAX_EDGE_SIGMAS * sigma {
        reasons.push(format!(
            "longest edge is {:.1} sigma (limit {SUITABLE_MAX_EDGE_SIGMAS} sigma)",
            max_edge / sigma
        ));
    }
    if sigma > 0.0 {
        let far = faces_out_of_reach(mesh, SUITABLE_REACH_SIGMAS * sigma);
        if far > 0 {
            reasons.push(format!(
                "{far} faces have no vertex within {SUITABLE_REACH_SIGMAS} sigma of their barycentre"
            ));
        }
    }
    let topo = Topology::new(mesh);
    let degenerate = mesh
        .faces
        .iter()
        .enumerate()
        .filter(|(f, t)| t[0] == t[1] || t[1] == t[2] || t[2] == t[0] || mesh.face_area(*f) <= 0.0)
        .count();
    if degenerate > 0 {
        reasons.push(format!("{degenerate} degenerate faces"));
    }
    if !topo.is_manifold() {
        reasons.push(format!(
            "{} non-manifold edges",
            topo.non_manifold_edges().len()
        ));
    }
    if let Some(c) = find_cracks(mesh, &topo, ValidateOptions::default().crack_tolerance) {
        reasons.push(format!(
            "{} boundary vertices are unwelded twins (cracks); weld with {:e}",
            c.count, c.suggested_eps
        ));
    }
    if !topo.is_consistently_oriented() {
        reasons.push(format!(
            "{} edges are inconsistently oriented",
            topo.inconsistent_edges().len()
        ));
    }
    Suitability {
        suitable: reasons.is_empty(),
        reasons,
    }
}

/// Faces whose barycentre has no mesh vertex within `reach`. A face's own
/// corners settle it almost always; only big faces query the other vertices.
fn faces_out_of_reach(mesh: &TriMesh, reach: f64) -> usize {
    let r2 = reach * reach;
    let mut candidates = Vec::new();
    for f in 0..mesh.num_faces() {
        let c = mesh.face_centroid(f);
        if mesh.triangle(f).iter().all(|p| p.distance_squared(c) > r2) {
            candidates.push(c);
        }
    }
    if candidates.is_empty() {
        return 0;
    }
    let boxes: Vec<(DVec3, DVec3)> = mesh.positions.iter().map(|&p| (p, p)).collect();
    let bvh = Bvh::build(&boxes, 8);
    let mut stack = Vec::new();
    candidates
        .iter()
        .filter(|&&c| {
            let mut found = false;
            bvh.for_each_near(c, reach, &mut stack, |slot| {
                let v = bvh.order[slot] as usize;
                found |= mesh.positions[v].distance_squared(c) <= r2;
            });
            !found
        })
        .count()
}
