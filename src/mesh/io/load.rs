//! Format dispatch: `load_mesh` (read, sidecars, validate) and `save_mesh`.

use std::path::{Path, PathBuf};

use super::sidecar::{check_count, read_id_sidecar, sidecar_path};
use super::{obj, off, ply, stl};
use crate::mesh::validation::{ValidateOptions, validate_tracked};
use crate::mesh::{MeshError, TriMesh, Warning};

/// Mesh file formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Wavefront OBJ.
    Obj,
    /// Stanford PLY (ASCII or binary).
    Ply,
    /// STL (ASCII or binary).
    Stl,
    /// Object File Format.
    Off,
}

impl MeshFormat {
    /// The format named by `path`'s extension (case-insensitive), if known.
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "obj" => MeshFormat::Obj,
            "ply" => MeshFormat::Ply,
            "stl" => MeshFormat::Stl,
            "off" => MeshFormat::Off,
            _ => return None,
        })
    }
}

/// How to read a mesh file.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadOptions {
    /// Files larger than this many bytes are refused with [`MeshError::TooLarge`].
    pub max_bytes: u64,
    /// Whether `<stem>.faceid` (patch ids) and `<stem>.partid` (part ids) are read.
    pub read_sidecars: bool,
    /// Checks and repairs applied after reading.
    pub validate: ValidateOptions,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            max_bytes: 2 << 30,
            read_sidecars: true,
            validate: ValidateOptions::default(),
        }
    }
}

/// A mesh read from a file, validated, with what was found on the way.
#[derive(Clone, Debug)]
pub struct LoadedMesh {
    /// The validated mesh (patch ids from groups, colours or `.faceid`).
    pub mesh: TriMesh,
    /// Non-fatal findings and repairs, in the order they happened.
    pub warnings: Vec<Warning>,
    /// The file it came from.
    pub source: PathBuf,
    /// Part id per face, from a `.partid` sidecar, when present.
    pub parts: Option<Vec<u32>>,
    /// For each face, its 0-based triangle index in the file (after polygon
    /// splitting), so per-face data stored elsewhere can follow the repairs.
    pub source_faces: Vec<u32>,
    /// Number of triangles the file held (after polygon splitting, before repairs).
    pub file_faces: usize,
}

impl LoadedMesh {
    /// Per-face ids given for the file's triangles (a `.partid` or a
    /// `--patches` list read from `source`) carried through the repairs onto
    /// the loaded faces; fails unless there is exactly one id per file triangle.
    pub fn face_ids_from_file(&self, ids: &[u32], source: &Path) -> Result<Vec<u32>, MeshError> {
        check_count(ids, self.file_faces, source)?;
        Ok(self.source_faces.iter().map(|&f| ids[f as usize]).collect())
    }
}

/// Reads the bytes of `path`, refusing files over `max_bytes` and empty files.
fn read_bytes(path: &Path, max_bytes: u64) -> Result<Vec<u8>, MeshError> {
    let io = |source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    };
    let bytes = std::fs::metadata(path).map_err(io)?.len();
    if bytes > max_bytes {
        return Err(MeshError::TooLarge {
            path: path.to_path_buf(),
            bytes,
            max_bytes,
        });
    }
    let data = std::fs::read(path).map_err(io)?;
    if data.iter().all(u8::is_ascii_whitespace) {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(data)
}

/// Parses `path` by its extension and applies a `.faceid` sidecar, without
/// validation: the mesh is exactly what the file says (polygons split).
pub fn read_mesh(path: &Path, options: &LoadOptions) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    let format = MeshFormat::from_path(path).ok_or_else(|| MeshError::UnsupportedFormat {
        path: path.to_path_buf(),
    })?;
    let data = read_bytes(path, options.max_bytes)?;
    let (mut mesh, mut warnings) = parse_named(&data, format, path)?;
    if options.read_sidecars {
        let faceid = sidecar_path(path, "faceid");
        if faceid.is_file() {
            let ids = read_id_sidecar(&faceid)?;
            check_count(&ids, mesh.num_faces(), &faceid)?;
            if mesh.patches.is_some() {
                let mut distinct = ids.clone();
                distinct.sort_unstable();
                distinct.dedup();
                warnings.push(Warning::PatchesFromSidecar {
                    path: faceid,
                    patches: distinct.len(),
                });
            }
            mesh.patches = Some(ids);
        }
    }
    Ok((mesh, warnings))
}

/// Parses the bytes of a mesh file in `format`, without validation (what
/// [`read_mesh`] does after reading the file, sidecars aside).
pub fn parse_bytes(data: &[u8], format: MeshFormat) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    parse_named(data, format, Path::new("<bytes>"))
}

/// [`parse_bytes`], then validation with `options` (what [`load_mesh`]
/// does after reading the file): a mesh ready to offset, or a typed error.
pub fn load_bytes(
    data: &[u8],
    format: MeshFormat,
    options: &ValidateOptions,
) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    let path = Path::new("<bytes>");
    let (mut mesh, mut warnings) = parse_named(data, format, path)?;
    warnings.extend(validate_tracked(&mut mesh, path, options)?.warnings);
    Ok((mesh, warnings))
}

fn parse_named(
    data: &[u8],
    format: MeshFormat,
    path: &Path,
) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    match format {
        MeshFormat::Obj => obj::parse_obj(&String::from_utf8_lossy(data), path),
        MeshFormat::Off => off::parse_off(&String::from_utf8_lossy(data), path),
        MeshFormat::Ply => ply::parse_ply(data, path),
        MeshFormat::Stl => stl::parse_stl(data, path),
    }
}

/// Loads a mesh file (OBJ, PLY, STL, OFF by extension, case-insensitive),
/// reads its sidecars and validates it with `options.validate`.
pub fn load_mesh(path: impl AsRef<Path>, options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    let path = path.as_ref();
    let (mut mesh, mut warnings) = read_mesh(path, options)?;
    let file_faces = mesh.num_faces();
    let validated = validate_tracked(&mut mesh, path, &options.validate)?;
    warnings.extend(validated.warnings);
    let mut loaded = LoadedMesh {
        mesh,
        warnings,
        source: path.to_path_buf(),
        parts: None,
        source_faces: validated.face_origin,
        file_faces,
    };
    if options.read_sidecars {
        let partid = sidecar_path(path, "partid");
        if partid.is_file() {
            let ids = read_id_sidecar(&partid)?;
            loaded.parts = Some(loaded.face_ids_from_file(&ids, &partid)?);
        }
    }
    Ok(loaded)
}

/// Saves `mesh` by extension: OBJ (with patch groups), PLY (binary, with a
/// patch property), OFF, or STL (binary, no patches). Writes `<path>.tmp`
/// first and renames it, so an existing file is never half-overwritten.
pub fn save_mesh(path: impl AsRef<Path>, mesh: &TriMesh) -> Result<(), MeshError> {
    let path = path.as_ref();
    match MeshFormat::from_path(path) {
        Some(MeshFormat::Obj) => obj::write_obj(path, mesh),
        Some(MeshFormat::Ply) => ply::write_ply(path, mesh, ply::PlyEncoding::BinaryLittleEndian),
        Some(MeshFormat::Off) => off::write_off(path, mesh),
        Some(MeshFormat::Stl) => stl::write_stl(path, mesh),
        None => Err(MeshError::UnsupportedFormat {
            path: path.to_path_buf(),
        }),
    }
}
