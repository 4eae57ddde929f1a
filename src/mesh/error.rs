//! Typed errors and non-fatal warnings for mesh loading, validation and saving.
//!
//! Every error names the file, the offending element (line, face, vertex or
//! edge) and says what the user can do about it, because a mesh that fails to
//! load is almost always fixed outside this program or with a loader option.

use std::fmt;
use std::path::PathBuf;

/// Shows a path the way users typed it (lossy for non-UTF-8 names).
fn show(path: &std::path::Path) -> String {
    path.display().to_string()
}

/// Formats "line N" when the line is known, nothing otherwise.
fn at_line(line: &Option<usize>) -> String {
    match line {
        Some(l) => format!(", line {l}"),
        None => String::new(),
    }
}

/// Formats the first few edges of a list as `(a, b), (c, d), ...`.
fn show_edges(edges: &[(u32, u32)]) -> String {
    let mut s = edges
        .iter()
        .map(|(a, b)| format!("({a}, {b})"))
        .collect::<Vec<_>>()
        .join(", ");
    if s.is_empty() {
        s.push_str("none listed");
    }
    s
}

/// Why a mesh could not be read, validated or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// The operating system refused to read or write the file.
    #[error(
        "{}: {source}. Check that the path exists, is a file and is readable \
         (for saving: that the folder exists and is writable).",
        show(path)
    )]
    Io {
        /// File that failed.
        path: PathBuf,
        /// Underlying IO error.
        #[source]
        source: std::io::Error,
    },

    /// The file parsed but holds no vertices or no triangles.
    #[error(
        "{}: the file contains no triangles. Export the mesh again and check that \
         the exporter wrote surface faces (not only points, lines or a B-rep).",
        show(path)
    )]
    Empty {
        /// File that was empty.
        path: PathBuf,
    },

    /// The file ended before the data its header announced.
    #[error(
        "{}: the file is truncated: {what}. The download or export was probably \
         interrupted; copy or export the file again.",
        show(path)
    )]
    Truncated {
        /// File that was cut short.
        path: PathBuf,
        /// What was missing.
        what: String,
    },

    /// A line or record could not be understood.
    #[error(
        "{}{}: {msg}. Fix or remove that line, or re-export the mesh as OBJ, PLY, STL or OFF.",
        show(path),
        at_line(line)
    )]
    Parse {
        /// File with the bad record.
        path: PathBuf,
        /// 1-based line number, when the format is line based.
        line: Option<usize>,
        /// What was wrong.
        msg: String,
    },

    /// A vertex coordinate is NaN or infinite.
    #[error(
        "{}: vertex {vertex} (0-based, in file order) has a NaN or infinite coordinate \
         {coords}. The exporter produced invalid geometry; repair or re-export the model.",
        show(path)
    )]
    NonFinite {
        /// File with the bad vertex.
        path: PathBuf,
        /// 0-based vertex index in file order.
        vertex: usize,
        /// The coordinates as read, for the message.
        coords: String,
    },

    /// A face refers to a vertex that does not exist.
    #[error(
        "{}{}: face {face} (0-based, in file order) uses vertex index {index}, but the \
         file has only {num_vertices} vertices (valid: 0..{num_vertices}). The file is \
         corrupt or truncated; re-export it.",
        show(path),
        at_line(line)
    )]
    IndexOutOfRange {
        /// File with the bad face.
        path: PathBuf,
        /// 0-based face index in file order (polygons count once).
        face: usize,
        /// The offending 0-based vertex index.
        index: i64,
        /// Number of vertices the file defines.
        num_vertices: usize,
        /// 1-based line number, for text formats.
        line: Option<usize>,
    },

    /// The file extension names no format this crate reads or writes.
    #[error(
        "{}: unsupported mesh format. Use a file ending in .obj, .ply, .stl or .off \
         (saving: .obj, .ply, .stl or .off).",
        show(path)
    )]
    UnsupportedFormat {
        /// File with the unknown extension.
        path: PathBuf,
    },

    /// Some edges are shared by more than two faces.
    #[error(
        "{}: {count} non-manifold edges (shared by more than two faces), first edges as \
         0-based vertex pairs: {}. The mesh is an assembly of touching parts or has \
         internal faces; separate the parts or remove the extra faces in a mesh editor, \
         or load with --allow-non-manifold to proceed anyway.",
        show(path),
        show_edges(first)
    )]
    NonManifoldEdges {
        /// File with the non-manifold edges.
        path: PathBuf,
        /// Number of edges with more than two faces.
        count: usize,
        /// The first few such edges, as sorted 0-based vertex pairs in file order.
        first: Vec<(u32, u32)>,
    },

    /// Neighbouring faces disagree about which side is outside.
    #[error(
        "{}: {count} interior edges are traversed in the same direction by both of \
         their faces, so the faces are not consistently oriented. Load with \
         --fix-orientation to re-orient each connected part (outward for closed parts).",
        show(path)
    )]
    InconsistentOrientation {
        /// File with the inconsistent faces.
        path: PathBuf,
        /// Number of interior edges whose two faces traverse it in the same direction.
        count: usize,
    },

    /// Re-orientation could not make every part consistent (a Moebius-like surface).
    #[error(
        "{}: {count} interior edges stay inconsistently oriented after re-orientation: \
         the surface is not orientable (or the faces around a T-junction fold over). \
         Repair the mesh in a mesh editor; offsetting needs an inside and an outside.",
        show(path)
    )]
    NonOrientable {
        /// File with the non-orientable surface.
        path: PathBuf,
        /// Edges still inconsistent after re-orientation.
        count: usize,
    },

    /// Boundary vertices nearly coincide: faces that should share vertices do not.
    #[error(
        "{}: {count} boundary vertices have another boundary vertex closer than \
         {tolerance:.3e} (1e-6 of the bounding-box diagonal): the faces are not \
         welded (cracks). Load with --weld {suggested_eps:e} to merge them.",
        show(path)
    )]
    Cracks {
        /// File with the cracks.
        path: PathBuf,
        /// Number of boundary vertices with a near twin.
        count: usize,
        /// The detection distance, model units.
        tolerance: f64,
        /// A weld distance that merges every detected twin, model units.
        suggested_eps: f64,
    },

    /// The file is larger than the configured limit.
    #[error(
        "{}: the file is {bytes} bytes, larger than the limit of {max_bytes} bytes. \
         Decimate the mesh first, or raise the limit (LoadOptions::max_bytes).",
        show(path)
    )]
    TooLarge {
        /// File that is too large.
        path: PathBuf,
        /// Its size in bytes.
        bytes: u64,
        /// The configured limit in bytes.
        max_bytes: u64,
    },

    /// A `.faceid` / `.partid` sidecar is malformed or does not match the mesh.
    #[error(
        "{}{}: {msg}. The sidecar must hold one non-negative integer per line, one line \
         per triangle of the mesh next to it; regenerate it or delete it to load without \
         patches.",
        show(path),
        at_line(line)
    )]
    PatchSidecar {
        /// The sidecar file.
        path: PathBuf,
        /// 1-based line number, when one line is at fault.
        line: Option<usize>,
        /// What was wrong.
        msg: String,
    },
}

impl MeshError {
    /// The file this error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            MeshError::Io { path, .. }
            | MeshError::Empty { path }
            | MeshError::Truncated { path, .. }
            | MeshError::Parse { path, .. }
            | MeshError::NonFinite { path, .. }
            | MeshError::IndexOutOfRange { path, .. }
            | MeshError::UnsupportedFormat { path }
            | MeshError::NonManifoldEdges { path, .. }
            | MeshError::InconsistentOrientation { path, .. }
            | MeshError::NonOrientable { path, .. }
            | MeshError::Cracks { path, .. }
            | MeshError::TooLarge { path, .. }
            | MeshError::PatchSidecar { path, .. } => path,
        }
    }
}

/// A non-fatal finding while loading or validating: the mesh was usable, maybe
/// after a repair that the user should know about.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Warning {
    /// Quadrilaterals were split into two triangles each (along the shorter diagonal).
    QuadsSplit {
        /// Number of quads.
        count: usize,
    },
    /// Polygons with more than four sides were fan-triangulated from their first corner.
    PolygonsTriangulated {
        /// Number of polygons.
        count: usize,
        /// Largest number of sides seen.
        max_sides: usize,
    },
    /// Vertices no face uses were removed (indices renumbered).
    UnreferencedVerticesDropped {
        /// Number of vertices removed.
        count: usize,
    },
    /// Faces with a repeated vertex or zero area were removed.
    DegenerateFacesDropped {
        /// Number of faces removed.
        count: usize,
        /// First removed face, 0-based triangle index in file order.
        first_face: usize,
    },
    /// Faces using the same three vertices as an earlier face were removed.
    DuplicateFacesDropped {
        /// Number of faces removed.
        count: usize,
        /// First removed face, 0-based triangle index in file order.
        first_face: usize,
    },
    /// Vertices closer than the weld distance were merged.
    VerticesWelded {
        /// Number of vertices merged into another one.
        merged: usize,
        /// Weld distance used, model units.
        eps: f64,
    },
    /// Faces were flipped to make orientation consistent (and closed parts outward).
    FacesReoriented {
        /// Number of faces whose orientation changed.
        flipped: usize,
    },
    /// Closed parts have negative signed volume: their normals point inward.
    InsideOut {
        /// Number of closed connected components with negative volume.
        components: usize,
    },
    /// Non-manifold edges were kept because the options allow them.
    NonManifoldEdgesKept {
        /// Number of edges with more than two faces.
        count: usize,
    },
    /// Near-coincident boundary vertices were kept because the options allow cracks.
    CracksKept {
        /// Number of boundary vertices with a near twin.
        count: usize,
    },
    /// A sidecar file replaced the patch ids found in the mesh file.
    PatchesFromSidecar {
        /// The sidecar that was read.
        path: PathBuf,
        /// Number of distinct patch ids.
        patches: usize,
    },
    /// Elements the loader does not use were skipped.
    Ignored {
        /// What was skipped (e.g. "OBJ line elements").
        what: String,
        /// How many.
        count: usize,
    },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::QuadsSplit { count } => {
                write!(f, "{count} quads were split into two triangles each")
            }
            Warning::PolygonsTriangulated { count, max_sides } => write!(
                f,
                "{count} polygons with up to {max_sides} sides were fan-triangulated \
                 (check non-convex ones)"
            ),
            Warning::UnreferencedVerticesDropped { count } => {
                write!(f, "{count} vertices used by no face were dropped")
            }
            Warning::DegenerateFacesDropped { count, first_face } => write!(
                f,
                "{count} degenerate faces (repeated vertex or zero area) were dropped, \
                 first: face {first_face}"
            ),
            Warning::DuplicateFacesDropped { count, first_face } => write!(
                f,
                "{count} duplicate faces were dropped, first: face {first_face}"
            ),
            Warning::VerticesWelded { merged, eps } => {
                write!(f, "{merged} vertices were welded (distance {eps:.3e})")
            }
            Warning::FacesReoriented { flipped } => {
                write!(
                    f,
                    "{flipped} faces were flipped to make orientation consistent"
                )
            }
            Warning::InsideOut { components } => write!(
                f,
                "{components} closed parts are inside-out (negative volume); \
                 use --fix-orientation to flip them"
            ),
            Warning::NonManifoldEdgesKept { count } => write!(
                f,
                "{count} non-manifold edges were kept; results near them may be poor"
            ),
            Warning::CracksKept { count } => write!(
                f,
                "{count} boundary vertices nearly coincide with another (unwelded cracks)"
            ),
            Warning::PatchesFromSidecar { path, patches } => {
                write!(f, "{patches} patch ids were read from {}", path.display())
            }
            Warning::Ignored { what, count } => write!(f, "{count} {what} were ignored"),
        }
    }
}
