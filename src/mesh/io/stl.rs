//! STL, ASCII and binary: triangle soups welded on exact coordinates.
//!
//! STL stores every triangle with its own three corners, so vertices are
//! merged when their coordinates are bit-identical (after folding -0 into +0),
//! in first-seen order; nearly equal corners stay apart and show up later as
//! cracks, which validation reports instead of guessing a tolerance.
//!
//! The readers are our own, not stl_io's: stl_io detects ASCII only by a
//! leading `solid ` with a space (the OCCT exports start with a bare `solid`
//! line and would be misread as binary), mistakes binary files whose 80-byte
//! header starts with `solid` for ASCII, and reports no line numbers. Binary
//! writing uses stl_io.

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use super::atomic::write_atomic;
use super::soup::{KeepPatches, PolygonSoup};
use crate::mesh::{MeshError, TriMesh, Warning};

/// Bytes of the binary header (80) plus the triangle count (4).
const BINARY_HEADER: usize = 84;
/// Bytes per binary triangle record: normal, 3 corners, attribute word.
const BINARY_RECORD: usize = 50;

/// Merges corners with identical coordinates, keeping first-seen order.
struct Welder {
    index: HashMap<[u64; 3], u32>,
}

impl Welder {
    fn new() -> Self {
        Welder {
            index: HashMap::new(),
        }
    }

    /// Index of `p` in `positions`, appending it when new.
    fn vertex(&mut self, positions: &mut Vec<DVec3>, p: DVec3) -> u32 {
        // `+ 0.0` turns -0.0 into +0.0 so the two zeros weld.
        let key = [
            (p.x + 0.0).to_bits(),
            (p.y + 0.0).to_bits(),
            (p.z + 0.0).to_bits(),
        ];
        *self.index.entry(key).or_insert_with(|| {
            positions.push(p);
            (positions.len() - 1) as u32
        })
    }
}

/// Whether `bytes` is a binary STL: the size matches the triangle count
/// exactly (this wins even when the header starts with `solid`), or the file
/// does not start with `solid` at all.
fn is_binary(bytes: &[u8]) -> bool {
    if bytes.len() >= BINARY_HEADER {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if BINARY_HEADER + n * BINARY_RECORD == bytes.len() {
            return true;
        }
    }
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    !bytes[start..]
        .get(..5)
        .is_some_and(|s| s.eq_ignore_ascii_case(b"solid"))
}

/// Parses an STL file (either encoding) into a welded mesh. Several `solid`
/// blocks in one ASCII file become patches.
pub fn parse_stl(bytes: &[u8], path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    if is_binary(bytes) {
        parse_binary(bytes, path)
    } else {
        parse_ascii(&String::from_utf8_lossy(bytes), path)
    }
}

fn parse_binary(bytes: &[u8], path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    if bytes.len() < BINARY_HEADER {
        return Err(MeshError::Truncated {
            path: path.to_path_buf(),
            what: format!(
                "a binary STL needs an 84-byte header but the file has {} bytes",
                bytes.len()
            ),
        });
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let available = (bytes.len() - BINARY_HEADER) / BINARY_RECORD;
    if available < n {
        return Err(MeshError::Truncated {
            path: path.to_path_buf(),
            what: format!(
                "the binary STL header announces {n} triangles but the file holds only \
                 {available} complete ones"
            ),
        });
    }
    let mut warnings = Vec::new();
    let extra = bytes.len() - BINARY_HEADER - n * BINARY_RECORD;
    if extra > 0 {
        warnings.push(Warning::Ignored {
            what: "trailing bytes after the last binary STL triangle".into(),
            count: extra,
        });
    }
    let mut soup = PolygonSoup::new();
    let mut welder = Welder::new();
    for rec in bytes[BINARY_HEADER..BINARY_HEADER + n * BINARY_RECORD].chunks_exact(BINARY_RECORD) {
        let f = |o: usize| {
            f64::from(f32::from_le_bytes([
                rec[o],
                rec[o + 1],
                rec[o + 2],
                rec[o + 3],
            ]))
        };
        let mut tri = [0u32; 3];
        for (k, slot) in tri.iter_mut().enumerate() {
            let o = 12 + 12 * k; // skip the stored normal: it is recomputed from the corners
            *slot = welder.vertex(&mut soup.positions, DVec3::new(f(o), f(o + 4), f(o + 8)));
        }
        soup.push_polygon(&tri, 0, 0);
    }
    let (mesh, mut w) = soup.into_mesh(path, KeepPatches::No)?;
    warnings.append(&mut w);
    Ok((mesh, warnings))
}

fn parse_ascii(text: &str, path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    let parse_err = |line: usize, msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line: Some(line),
        msg,
    };
    let mut soup = PolygonSoup::new();
    let mut welder = Welder::new();
    let mut solid = 0u32;
    let mut solids = 0u32;
    // Corners of the facet being read, and the line where it started.
    let mut facet: Option<(usize, Vec<u32>)> = None;
    let mut last_line = 0;
    for (i, line) in text.lines().enumerate() {
        let l = i + 1;
        last_line = l;
        let mut tokens = line.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        // Keywords are matched case-insensitively: some exporters shout.
        match keyword.to_ascii_lowercase().as_str() {
            "solid" => {
                solid = solids;
                solids += 1;
            }
            "facet" => {
                if facet.is_some() {
                    return Err(parse_err(l, "`facet` inside an unfinished facet".into()));
                }
                facet = Some((l, Vec::with_capacity(3)));
            }
            "vertex" => {
                let Some((_, corners)) = facet.as_mut() else {
                    return Err(parse_err(l, "`vertex` outside a facet".into()));
                };
                let mut xyz = [0.0f64; 3];
                for (c, slot) in xyz.iter_mut().enumerate() {
                    let tok = tokens.next().ok_or_else(|| {
                        parse_err(l, format!("vertex needs 3 coordinates, found {c}"))
                    })?;
                    *slot = tok.parse().map_err(|_| {
                        parse_err(l, format!("vertex coordinate {tok:?} is not a number"))
                    })?;
                }
                corners.push(welder.vertex(&mut soup.positions, DVec3::from_array(xyz)));
            }
            "endfacet" => {
                let Some((start, corners)) = facet.take() else {
                    return Err(parse_err(l, "`endfacet` without `facet`".into()));
                };
                soup.push_polygon(&corners, start, solid);
            }
            "outer" | "endloop" | "endsolid" => {}
            other => {
                return Err(parse_err(
                    l,
                    format!("unexpected keyword {other:?} in ASCII STL"),
                ));
            }
        }
    }
    if let Some((start, _)) = facet {
        return Err(MeshError::Truncated {
            path: path.to_path_buf(),
            what: format!(
                "the facet starting at line {start} is not finished when the file ends at line {last_line}"
            ),
        });
    }
    let keep = if solids > 1 {
        KeepPatches::IfSeveral
    } else {
        KeepPatches::No
    };
    soup.into_mesh(path, keep)
}

/// Writes `mesh` as binary STL (f32 corners, no patches) via a temporary file.
pub fn write_stl(path: &Path, mesh: &TriMesh) -> Result<(), MeshError> {
    let triangles: Vec<stl_io::Triangle> = (0..mesh.num_faces())
        .map(|f| {
            let n = mesh.face_normal(f).as_vec3().to_array();
            let v = mesh
                .triangle(f)
                .map(|p| stl_io::Vertex::new(p.as_vec3().to_array()));
            stl_io::Triangle {
                normal: stl_io::Normal::new(n),
                vertices: v,
            }
        })
        .collect();
    write_atomic(path, |w| stl_io::write_stl(w, triangles.iter()))
}
