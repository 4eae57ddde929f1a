//! Wavefront OBJ: reading (positions, polygon faces, `g`/`o`/`usemtl` groups
//! as patch ids) and writing (exact decimal positions, `g patch_<id>` groups).
//!
//! This is a small hand-written reader rather than tobj: tobj (without its
//! `use_f64` feature, which the crate does not enable) stores positions as f32,
//! which breaks exact round trips; it splits every group into a separate model
//! with its own re-indexed vertices, so shared vertices would have to be
//! re-merged; and its errors carry no line number. Here vertices keep their
//! global file index, so vertices shared between groups stay shared.

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::atomic::write_atomic;
use super::number::write_f64;
use super::soup::{Interner, KeepPatches, PolygonSoup};
use crate::mesh::{MeshError, TriMesh, Warning};

/// Patch id for a `patch_<n>` or `patch_<n>_<type>` group name (the names this
/// crate's writer and the raw CAD exports use), so those ids survive a round trip.
fn numbered_patch(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("patch_")?;
    let digits = rest.split('_').next()?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Parses OBJ text into a mesh with patch ids from its groups.
///
/// Patches come from `g` names when the file has any `g` statement, else from
/// `o` names, else from `usemtl`; faces before the first statement form their
/// own group. Equal names are one group wherever they reappear.
pub fn parse_obj(text: &str, path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    parse_obj_with_polygons(text, path).map(|(mesh, warnings, _)| (mesh, warnings))
}

/// A parsed OBJ: the triangulated mesh, warnings, and the file's polygons.
pub type ObjWithPolygons = (TriMesh, Vec<Warning>, Vec<Vec<u32>>);

/// As [`parse_obj`], also returning the file's polygons (quads kept) over the
/// same vertex numbering as the triangulated mesh.
pub fn parse_obj_with_polygons(text: &str, path: &Path) -> Result<ObjWithPolygons, MeshError> {
    let mut soup = PolygonSoup::new();
    // Group keys for the three kinds of grouping statements; each face records
    // all three, the kind to use is decided at the end.
    let mut names: [Interner<String>; 3] = Default::default();
    let mut current = [0u32; 3];
    for n in &mut names {
        n.id(String::new());
    }
    let mut seen = [false; 3];
    let mut face_keys: Vec<[u32; 3]> = Vec::new();
    let mut ignored_elements = 0usize;
    let mut corners: Vec<u32> = Vec::new();
    let parse_err = |line: usize, msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line: Some(line),
        msg,
    };

    let mut pending = String::new();
    let mut pending_line = 0usize;
    for (idx, raw) in text.lines().enumerate() {
        let raw = raw.strip_suffix('\r').unwrap_or(raw);
        // A trailing backslash continues the statement on the next line.
        if let Some(head) = raw.strip_suffix('\\') {
            if pending.is_empty() {
                pending_line = idx + 1;
            }
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        let (line_no, stmt): (usize, &str) = if pending.is_empty() {
            (idx + 1, raw)
        } else {
            pending.push_str(raw);
            (pending_line, pending.as_str())
        };
        let stmt = stmt.split('#').next().unwrap_or("");
        let mut tokens = stmt.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            pending.clear();
            continue;
        };
        match keyword {
            "v" => {
                let mut xyz = [0.0f64; 3];
                for (k, c) in xyz.iter_mut().enumerate() {
                    let tok = tokens.next().ok_or_else(|| {
                        parse_err(line_no, format!("vertex needs 3 coordinates, found {k}"))
                    })?;
                    *c = tok.parse().map_err(|_| {
                        parse_err(
                            line_no,
                            format!("vertex coordinate {tok:?} is not a number"),
                        )
                    })?;
                }
                soup.positions.push(DVec3::from_array(xyz));
            }
            "f" | "fo" => {
                corners.clear();
                let nv = soup.positions.len() as i64;
                for tok in tokens {
                    // Corners are `v`, `v/vt`, `v//vn` or `v/vt/vn`; only `v` matters.
                    let vtok = tok.split('/').next().unwrap_or("");
                    let i: i64 = vtok.parse().map_err(|_| {
                        parse_err(
                            line_no,
                            format!("face corner {tok:?} is not a vertex index"),
                        )
                    })?;
                    // OBJ indices are 1-based; negative ones count back from the
                    // last vertex defined so far.
                    let zero_based = match i {
                        0 => {
                            return Err(parse_err(
                                line_no,
                                "vertex index 0 is invalid (OBJ indices start at 1)".into(),
                            ));
                        }
                        i if i > 0 => i - 1,
                        i => nv + i,
                    };
                    let idx = u32::try_from(zero_based).map_err(|_| {
                        parse_err(
                            line_no,
                            format!(
                                "vertex index {i} is out of range ({nv} vertices defined so far)"
                            ),
                        )
                    })?;
                    corners.push(idx);
                }
                soup.push_polygon(&corners, line_no, 0);
                face_keys.push(current);
            }
            "g" | "o" | "usemtl" => {
                let k = match keyword {
                    "g" => 0,
                    "o" => 1,
                    _ => 2,
                };
                let name = tokens.collect::<Vec<_>>().join(" ");
                seen[k] = true;
                current[k] = names[k].id(name);
            }
            "l" | "p" | "curv" | "curv2" | "surf" => ignored_elements += 1,
            // Texture coordinates, normals, smoothing groups, materials: not needed.
            _ => {}
        }
        pending.clear();
    }

    // Decide which grouping becomes the patch id.
    let kind = (0..3).find(|&k| seen[k]);
    let mut keep = KeepPatches::No;
    if let Some(k) = kind {
        // Dense ids in order of first use by a face...
        let mut dense = Interner::<u32>::default();
        let ids: Vec<u32> = face_keys.iter().map(|key| dense.id(key[k])).collect();
        // ...unless every used group is `patch_<n>`, then <n> itself (if unique).
        let mut by_key: Vec<Option<u32>> = vec![None; names[k].len()];
        for (name, id) in names[k].entries() {
            by_key[id as usize] = numbered_patch(name);
        }
        let used: Vec<u32> = {
            let mut u: Vec<u32> = face_keys.iter().map(|key| key[k]).collect();
            u.sort_unstable();
            u.dedup();
            u
        };
        let numbers: Option<Vec<u32>> = used.iter().map(|&g| by_key[g as usize]).collect();
        let numbered = numbers.is_some_and(|mut n| {
            n.sort_unstable();
            n.windows(2).all(|w| w[0] != w[1])
        });
        keep = if numbered {
            KeepPatches::Yes
        } else {
            KeepPatches::IfSeveral
        };
        for (p, slot) in soup.patches_mut().iter_mut().enumerate() {
            let g = face_keys[p][k];
            *slot = match (numbered, by_key[g as usize]) {
                (true, Some(n)) => n,
                _ => ids[p],
            };
        }
    }
    let polygons = soup.polygons();
    let (mesh, mut warnings) = soup.into_mesh(path, keep)?;
    if ignored_elements > 0 {
        warnings.push(Warning::Ignored {
            what: "OBJ line/point/curve elements".into(),
            count: ignored_elements,
        });
    }
    Ok((mesh, warnings, polygons))
}

/// Writes `mesh` as OBJ to `path` (via a temporary file), with `g patch_<id>`
/// before each run of faces of one patch when the mesh has patches.
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "# wnoffset: {} vertices, {} faces",
            mesh.num_vertices(),
            mesh.num_faces()
        )?;
        for p in &mesh.positions {
            w.write_all(b"v ")?;
            write_f64(w, p.x)?;
            w.write_all(b" ")?;
            write_f64(w, p.y)?;
            w.write_all(b" ")?;
            write_f64(w, p.z)?;
            w.write_all(b"\n")?;
        }
        let mut last_patch = None;
        for (f, [a, b, c]) in mesh.faces.iter().enumerate() {
            if let Some(patch) = mesh.patches.as_ref().and_then(|p| p.get(f))
                && last_patch != Some(*patch)
            {
                writeln!(w, "g patch_{patch}")?;
                last_patch = Some(*patch);
            }
            writeln!(w, "f {} {} {}", a + 1, b + 1, c + 1)?;
        }
        Ok(())
    })
}
