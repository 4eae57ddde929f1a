//! Object File Format (OFF): a hand-written reader and an exact writer.
//!
//! Layout: an `OFF` header (optionally prefixed `ST`, `C`, `N` for texture,
//! colour, normal columns), the counts `nv nf ne`, then one vertex per line
//! (`x y z` plus optional extra columns) and one face per line
//! (`n i0 .. i(n-1)` plus an optional colour). Indices are 0-based. `#` starts
//! a comment. The counts may share the header line (`OFF 8 6 0`).

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use super::atomic::write_atomic;
use super::number::write_f64;
use super::soup::{KeepPatches, PolygonSoup};
use crate::mesh::{MeshError, TriMesh, Warning};

/// Parses OFF text into a mesh (no patch ids).
pub fn parse_off(text: &str, path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    let parse_err = |line: usize, msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line: Some(line),
        msg,
    };
    // Non-empty lines with comments removed, paired with their 1-based number.
    let mut lines = text.lines().enumerate().filter_map(|(i, l)| {
        let l = l.split('#').next().unwrap_or("").trim();
        (!l.is_empty()).then_some((i + 1, l))
    });

    let Some((header_line, header)) = lines.next() else {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    };
    let mut head_tokens = header.split_ascii_whitespace();
    let magic = head_tokens.next().unwrap_or("");
    let base = magic.strip_suffix("OFF").ok_or_else(|| {
        parse_err(
            header_line,
            format!("expected the OFF header, found {magic:?}"),
        )
    })?;
    // Only 3D variants: `4OFF` (homogeneous) and `nOFF` (n-dimensional) are rejected.
    let rest = base.strip_prefix("ST").unwrap_or(base);
    if !matches!(rest, "" | "C" | "N" | "CN" | "NC") {
        return Err(parse_err(
            header_line,
            format!("unsupported OFF variant {magic:?} (only 3D OFF, COFF, NOFF, STOFF)"),
        ));
    }

    // Counts follow the header, on the same line or the next one.
    let mut count_tokens: Vec<&str> = head_tokens.collect();
    let mut counts_line = header_line;
    if count_tokens.is_empty() {
        let (l, t) = lines.next().ok_or_else(|| MeshError::Truncated {
            path: path.to_path_buf(),
            what: "the file ends after the OFF header, before the vertex and face counts".into(),
        })?;
        counts_line = l;
        count_tokens = t.split_ascii_whitespace().collect();
    }
    let count = |k: usize, what: &str| -> Result<usize, MeshError> {
        let tok = count_tokens
            .get(k)
            .ok_or_else(|| parse_err(counts_line, format!("missing the {what} count")))?;
        tok.parse()
            .map_err(|_| parse_err(counts_line, format!("{what} count {tok:?} is not a number")))
    };
    let nv = count(0, "vertex")?;
    let nf = count(1, "face")?;

    let mut soup = PolygonSoup::new();
    // Do not trust the counts for allocation: a corrupt header could ask for
    // terabytes. Each vertex needs at least 6 bytes of text.
    soup.positions.reserve(nv.min(text.len() / 6));
    for k in 0..nv {
        let (l, t) = lines.next().ok_or_else(|| MeshError::Truncated {
            path: path.to_path_buf(),
            what: format!("the header announces {nv} vertices but the file ends after {k}"),
        })?;
        let mut xyz = [0.0f64; 3];
        let mut tokens = t.split_ascii_whitespace();
        for (c, slot) in xyz.iter_mut().enumerate() {
            let tok = tokens.next().ok_or_else(|| {
                parse_err(l, format!("vertex {k} needs 3 coordinates, found {c}"))
            })?;
            *slot = tok
                .parse()
                .map_err(|_| parse_err(l, format!("vertex coordinate {tok:?} is not a number")))?;
        }
        soup.positions.push(DVec3::from_array(xyz));
    }

    let mut corners = Vec::new();
    for k in 0..nf {
        let (l, t) = lines.next().ok_or_else(|| MeshError::Truncated {
            path: path.to_path_buf(),
            what: format!("the header announces {nf} faces but the file ends after {k}"),
        })?;
        let mut tokens = t.split_ascii_whitespace();
        let n: usize = tokens.next().and_then(|s| s.parse().ok()).ok_or_else(|| {
            parse_err(l, format!("face {k} does not start with its vertex count"))
        })?;
        corners.clear();
        for c in 0..n {
            let tok = tokens.next().ok_or_else(|| {
                parse_err(l, format!("face {k} announces {n} vertices but lists {c}"))
            })?;
            let i: i64 = tok
                .parse()
                .map_err(|_| parse_err(l, format!("face index {tok:?} is not an integer")))?;
            let i = u32::try_from(i).map_err(|_| MeshError::IndexOutOfRange {
                path: path.to_path_buf(),
                face: k,
                index: i,
                num_vertices: nv,
                line: Some(l),
            })?;
            corners.push(i);
        }
        // Remaining tokens are an optional face colour; ignored.
        soup.push_polygon(&corners, l, 0);
    }
    soup.into_mesh(path, KeepPatches::No)
}

/// Writes `mesh` as OFF (exact decimal positions) via a temporary file.
pub fn write_off(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    write_atomic(path, |w| {
        writeln!(w, "OFF")?;
        writeln!(w, "{} {} 0", mesh.num_vertices(), mesh.num_faces())?;
        for p in &mesh.positions {
            write_f64(w, p.x)?;
            w.write_all(b" ")?;
            write_f64(w, p.y)?;
            w.write_all(b" ")?;
            write_f64(w, p.z)?;
            w.write_all(b"\n")?;
        }
        for [a, b, c] in &mesh.faces {
            writeln!(w, "3 {a} {b} {c}")?;
        }
        Ok(())
    })
}
