//! PLY (ASCII and binary): reading with ply-rs-bw, writing by hand.
//!
//! Read: element `vertex` with scalar `x y z` (any numeric type), element
//! `face` with a list `vertex_indices` (or `vertex_index`). Patch ids come
//! from a per-face integer `patch` property if present (what our writer
//! emits), else from distinct per-face `red green blue` colours, numbered in
//! order of first use.
//!
//! Write: `double` coordinates (exact), `uint` index lists and a `uint patch`
//! per face when the mesh has patches; ASCII uses shortest exact decimals.

use std::io::Write;
use std::path::Path;

use glam::DVec3;
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use super::atomic::write_atomic;
use super::number::write_f64;
use super::soup::{Interner, KeepPatches, PolygonSoup};
use crate::mesh::{MeshError, TriMesh, Warning};

/// Payload encoding of a written PLY file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Human-readable text.
    Ascii,
    /// Little-endian binary (compact, exact, the default).
    #[default]
    BinaryLittleEndian,
}

/// A scalar property as f64 (lists give `None`).
fn scalar_f64(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => f64::from(v),
        Property::UChar(v) => f64::from(v),
        Property::Short(v) => f64::from(v),
        Property::UShort(v) => f64::from(v),
        Property::Int(v) => f64::from(v),
        Property::UInt(v) => f64::from(v),
        Property::Float(v) => f64::from(v),
        Property::Double(v) => v,
        _ => return None,
    })
}

/// A non-negative integer scalar property as u32.
fn scalar_u32(p: &Property) -> Option<u32> {
    match *p {
        Property::Char(v) => u32::try_from(v).ok(),
        Property::UChar(v) => Some(u32::from(v)),
        Property::Short(v) => u32::try_from(v).ok(),
        Property::UShort(v) => Some(u32::from(v)),
        Property::Int(v) => u32::try_from(v).ok(),
        Property::UInt(v) => Some(v),
        _ => None,
    }
}

/// Parses a PLY file (any encoding) into a mesh.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<(TriMesh, Vec<Warning>), MeshError> {
    let parse_err = |msg: String| MeshError::Parse {
        path: path.to_path_buf(),
        line: None,
        msg,
    };
    let parser = Parser::<DefaultElement>::new();
    let mut reader = bytes;
    let ply = parser.read_ply(&mut reader).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            MeshError::Truncated {
                path: path.to_path_buf(),
                what: format!("the PLY payload ends early ({e})"),
            }
        } else {
            MeshError::Parse {
                path: path.to_path_buf(),
                line: e.line(),
                msg: format!("invalid PLY: {e}"),
            }
        }
    })?;

    let vertices = ply
        .payload
        .get("vertex")
        .ok_or_else(|| parse_err("no `vertex` element".into()))?;
    let mut soup = PolygonSoup::new();
    soup.positions.reserve(vertices.len());
    for (k, v) in vertices.iter().enumerate() {
        let mut xyz = [0.0f64; 3];
        for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
            *slot = v
                .get(name)
                .and_then(scalar_f64)
                .ok_or_else(|| parse_err(format!("vertex {k} has no numeric `{name}` property")))?;
        }
        soup.positions.push(DVec3::from_array(xyz));
    }

    let Some(faces) = ply.payload.get("face") else {
        // A point cloud: nothing to offset.
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    };
    let mut colours = Interner::<[u8; 3]>::default();
    let mut has_patch = false;
    let mut has_colour = false;
    for (k, f) in faces.iter().enumerate() {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .ok_or_else(|| parse_err(format!("face {k} has no `vertex_indices` list")))?;
        let corners = list.to_u32_list().ok_or_else(|| {
            parse_err(format!(
                "face {k}: the vertex index list is not a list of non-negative integers"
            ))
        })?;
        let patch = if let Some(p) = f.get("patch") {
            has_patch = true;
            scalar_u32(p).ok_or_else(|| {
                parse_err(format!("face {k}: `patch` is not a non-negative integer"))
            })?
        } else if let (Some(r), Some(g), Some(b)) = (f.get("red"), f.get("green"), f.get("blue")) {
            has_colour = true;
            let c = |p: &Property| p.to_u8_color_lossy().unwrap_or(0);
            colours.id([c(r), c(g), c(b)])
        } else {
            0
        };
        soup.push_polygon(&corners, 0, patch);
    }
    let keep = if has_patch {
        KeepPatches::Yes
    } else if has_colour {
        KeepPatches::IfSeveral
    } else {
        KeepPatches::No
    };
    soup.into_mesh(path, keep)
}

/// Writes `mesh` as PLY to `path` (via a temporary file).
pub fn write_ply(path: &Path, mesh: &TriMesh, encoding: PlyEncoding) -> Result<(), MeshError> {
    let patches = mesh
        .patches
        .as_deref()
        .filter(|p| p.len() == mesh.faces.len());
    write_atomic(path, |w| {
        let format = match encoding {
            PlyEncoding::Ascii => "ascii",
            PlyEncoding::BinaryLittleEndian => "binary_little_endian",
        };
        write!(
            w,
            "ply\nformat {format} 1.0\ncomment wnoffset\nelement vertex {}\n\
             property double x\nproperty double y\nproperty double z\n\
             element face {}\nproperty list uchar uint vertex_indices\n",
            mesh.num_vertices(),
            mesh.num_faces()
        )?;
        if patches.is_some() {
            writeln!(w, "property uint patch")?;
        }
        writeln!(w, "end_header")?;
        match encoding {
            PlyEncoding::Ascii => {
                for p in &mesh.positions {
                    write_f64(w, p.x)?;
                    w.write_all(b" ")?;
                    write_f64(w, p.y)?;
                    w.write_all(b" ")?;
                    write_f64(w, p.z)?;
                    w.write_all(b"\n")?;
                }
                for (f, [a, b, c]) in mesh.faces.iter().enumerate() {
                    write!(w, "3 {a} {b} {c}")?;
                    if let Some(p) = patches {
                        write!(w, " {}", p[f])?;
                    }
                    w.write_all(b"\n")?;
                }
            }
            PlyEncoding::BinaryLittleEndian => {
                for p in &mesh.positions {
                    for c in p.to_array() {
                        w.write_all(&c.to_le_bytes())?;
                    }
                }
                for (f, tri) in mesh.faces.iter().enumerate() {
                    w.write_all(&[3u8])?;
                    for i in tri {
                        w.write_all(&i.to_le_bytes())?;
                    }
                    if let Some(p) = patches {
                        w.write_all(&p[f].to_le_bytes())?;
                    }
                }
            }
        }
        Ok(())
    })
}
