//! `.faceid` / `.partid` sidecars: one non-negative integer per line, one line
//! per triangle, in face order, stored next to the mesh with the same stem.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::mesh::MeshError;

/// The sidecar of `mesh_path` with extension `ext` (e.g. `faceid`, `partid`).
pub fn sidecar_path(mesh_path: &Path, ext: &str) -> PathBuf {
    mesh_path.with_extension(ext)
}

/// Parses sidecar text: one id per line; blank lines are allowed only at the
/// end, since a blank line in the middle would silently shift every later id.
pub fn parse_id_sidecar(text: &str, path: &Path) -> Result<Vec<u32>, MeshError> {
    let mut ids = Vec::new();
    let mut blank_at = None;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() {
            blank_at.get_or_insert(i + 1);
            continue;
        }
        if let Some(b) = blank_at {
            return Err(MeshError::PatchSidecar {
                path: path.to_path_buf(),
                line: Some(b),
                msg: "blank line between ids".into(),
            });
        }
        let id = t.parse::<u32>().map_err(|_| MeshError::PatchSidecar {
            path: path.to_path_buf(),
            line: Some(i + 1),
            msg: format!("{t:?} is not a non-negative integer"),
        })?;
        ids.push(id);
    }
    Ok(ids)
}

/// Reads an id sidecar file (`.faceid` or `.partid`).
pub fn read_id_sidecar(path: &Path) -> Result<Vec<u32>, MeshError> {
    let bytes = std::fs::read(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_id_sidecar(&String::from_utf8_lossy(&bytes), path)
}

/// Writes `ids` (one per triangle, in face order) as an id sidecar at
/// `path`, atomically (a temporary file renamed into place): what
/// [`read_id_sidecar`] reads back.
pub fn write_id_sidecar(path: &Path, ids: &[u32]) -> Result<(), MeshError> {
    super::atomic::write_atomic(path, |w| {
        for id in ids {
            writeln!(w, "{id}")?;
        }
        Ok(())
    })
}

/// Reads a `.partid` file: the part (solid) index of every triangle.
pub fn read_partid(path: &Path) -> Result<Vec<u32>, MeshError> {
    read_id_sidecar(path)
}

/// Reads a `.faceid` file: the patch (B-rep face) index of every triangle.
pub fn read_faceid(path: &Path) -> Result<Vec<u32>, MeshError> {
    read_id_sidecar(path)
}

/// Checks that a sidecar has exactly one id per face.
pub(crate) fn check_count(ids: &[u32], faces: usize, path: &Path) -> Result<(), MeshError> {
    if ids.len() == faces {
        return Ok(());
    }
    Err(MeshError::PatchSidecar {
        path: path.to_path_buf(),
        line: None,
        msg: format!(
            "it holds {} ids but the mesh has {faces} triangles (after splitting polygons)",
            ids.len()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_ids_read_back() {
        let path = std::env::temp_dir().join(format!("wnoffset-ids-{}.faceid", std::process::id()));
        let ids = [3, 0, 0, 7, 4_000_000_000];
        write_id_sidecar(&path, &ids).unwrap();
        assert_eq!(read_id_sidecar(&path).unwrap(), ids);
        let _ = std::fs::remove_file(&path);
    }
}
