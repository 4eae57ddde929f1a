//! `wnoffset info`: what is in a mesh file and what is wrong with it.

use crate::InfoArgs;
use anyhow::{Result, bail};
use glam::DVec3;
use serde_json::json;
use wnoffset::mesh::patches::{classify_patches, patch_members};
use wnoffset::mesh::primitive_snap::exact_primitive;
use wnoffset::mesh::quadric_fit::Shape;
use wnoffset::mesh::segment_by_features;
use wnoffset::mesh::{DEFAULT_PRIMITIVE_TOLERANCE, DEFAULT_SIGMA};
use wnoffset::mesh::{EdgeKind, Topology, TriMesh, classify_edges, load_mesh};

/// Runs `wnoffset info`.
pub fn info(a: &InfoArgs) -> Result<()> {
    // Accept what can be inspected, so that `info` reports problems instead of stopping at the first.
    let mut options = a.load.options();
    options.validate.allow_non_manifold = true;
    options.validate.allow_cracks = true;
    let mut loaded = match load_mesh(&a.mesh, &options) {
        Ok(l) => l,
        Err(e) => bail!("{e}"),
    };
    a.patches.apply(&mut loaded, a.feature_angle, false)?;
    let mesh = &loaded.mesh;
    let topo = Topology::new(mesh);
    let kinds = classify_edges(mesh, &topo, a.feature_angle);
    let count = |k: EdgeKind| kinds.iter().filter(|&&x| x == k).count();
    let (lo, hi) = mesh.bounding_box().unwrap_or((DVec3::ZERO, DVec3::ZERO));
    let mut out = Facts::new(!a.quiet);
    out.line("file", &a.mesh.display().to_string(), json!(a.mesh));
    out.line(
        "vertices",
        &mesh.num_vertices().to_string(),
        json!(mesh.num_vertices()),
    );
    out.line(
        "faces",
        &mesh.num_faces().to_string(),
        json!(mesh.num_faces()),
    );
    out.line(
        "edges",
        &topo.num_edges().to_string(),
        json!(topo.num_edges()),
    );
    out.line(
        "bbox min",
        &format!("{:.6} {:.6} {:.6}", lo.x, lo.y, lo.z),
        json!([lo.x, lo.y, lo.z]),
    );
    out.line(
        "bbox max",
        &format!("{:.6} {:.6} {:.6}", hi.x, hi.y, hi.z),
        json!([hi.x, hi.y, hi.z]),
    );
    out.line(
        "major axis",
        &format!("{:.6}", mesh.major_axis()),
        json!(mesh.major_axis()),
    );
    // Lengths in sigmas at the default sigma, as `offset` and `prepare` use it.
    let sigma = DEFAULT_SIGMA * mesh.major_axis();
    let edge_sigmas = mesh.mean_edge_length() / sigma.max(f64::MIN_POSITIVE);
    out.line(
        "mean edge",
        &format!(
            "{:.6} ({edge_sigmas:.2} sigma at the default sigma {DEFAULT_SIGMA} x major axis)",
            mesh.mean_edge_length()
        ),
        json!(mesh.mean_edge_length()),
    );
    out.line(
        "components",
        &topo.num_components().to_string(),
        json!(topo.num_components()),
    );
    let loops = topo.boundary_loops().len();
    out.line("boundary loops", &loops.to_string(), json!(loops));
    match topo.genus() {
        Some(g) => out.line("genus", &g.to_string(), json!(g)),
        None => out.line("genus", "- (not a closed manifold)", json!(null)),
    }
    let patches = mesh.patches.as_ref().map(|p| {
        let mut ids = p.clone();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    });
    out.line(
        "patches",
        &patches.map_or("none".to_string(), |n| n.to_string()),
        json!(patches),
    );
    if let Some(parts) = &loaded.parts {
        let mut ids = parts.clone();
        ids.sort_unstable();
        ids.dedup();
        out.line("parts", &ids.len().to_string(), json!(ids.len()));
    }
    let features = count(EdgeKind::Feature);
    let text = format!(
        "{features} ({} from {})",
        if mesh.patches.is_some() {
            "patch boundaries"
        } else {
            "dihedral angle"
        },
        if mesh.patches.is_some() {
            "patch ids".to_string()
        } else {
            format!("{} deg", a.feature_angle)
        }
    );
    out.line("feature edges", &text, json!(features));
    out.line(
        "signed volume",
        &format!("{:.6e}", mesh.signed_volume()),
        json!(mesh.signed_volume()),
    );
    // Segment for the table when the file has no patches, without changing the
    // feature-edge count above (which then follows the dihedral angle).
    let ids = match &mesh.patches {
        Some(p) => p.clone(),
        None => segment_by_features(mesh, &topo, a.feature_angle),
    };
    let table = patch_table(mesh, &ids, a.classify_tolerance, mesh.patches.is_none());
    for line in &table {
        out.raw(line);
    }
    let mut problems = Vec::new();
    if !topo.non_manifold_edges().is_empty() {
        problems.push(format!(
            "{} non-manifold edges (more than two faces); the offset needs a manifold mesh",
            topo.non_manifold_edges().len()
        ));
    }
    if !topo.inconsistent_edges().is_empty() {
        problems.push(format!(
            "{} edges with inconsistent orientation; try --fix-orientation",
            topo.inconsistent_edges().len()
        ));
    }
    if !topo.boundary_edges().is_empty() {
        problems.push(format!(
            "{} boundary edges in {} loops (open surface)",
            topo.boundary_edges().len(),
            topo.boundary_loops().len()
        ));
    }
    let torn = wnoffset::mesh::torn_edges(mesh, &topo);
    if !torn.is_empty() {
        problems.push(format!(
            "{} torn edges (up to {:.0} sigma, the median edge {:.1} sigma) fold their faces back beside faces that pass through the surface: vertex indices look shifted; `prepare` and `offset` refuse such a file unless --allow-torn",
            torn.edges.len(),
            torn.longest / sigma,
            torn.median_edge / sigma
        ));
    }
    out.facts
        .insert("torn_edges".into(), json!(torn.edges.len()));
    for w in &loaded.warnings {
        problems.push(w.to_string());
    }
    if problems.is_empty() {
        out.raw("problems        none");
    } else {
        out.raw("problems");
        for p in &problems {
            out.raw(&format!("  - {p}"));
        }
    }
    out.facts.insert("problems".into(), json!(problems));
    out.facts.insert("patch_table".into(), json!(table));
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&out.facts)?;
        wnoffset::mesh::io::write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    }
    Ok(())
}

/// The printed lines of `info` and the same facts as JSON (keys in snake case).
struct Facts {
    print: bool,
    facts: serde_json::Map<String, serde_json::Value>,
}

impl Facts {
    fn new(print: bool) -> Self {
        Self {
            print,
            facts: serde_json::Map::new(),
        }
    }

    /// A `label  text` line, and `value` under the label's key.
    fn line(&mut self, label: &str, text: &str, value: serde_json::Value) {
        if self.print {
            println!("{label:<16}{text}");
        }
        self.facts.insert(label.replace(' ', "_"), value);
    }

    /// A printed line only.
    fn raw(&self, text: &str) {
        if self.print {
            println!("{text}");
        }
    }
}

/// One line per patch: id, size, fitted kind, RMS residual relative to the
/// major axis, and whether preparation snaps it onto an exact primitive.
fn patch_table(mesh: &TriMesh, ids: &[u32], tolerance: f64, segmented: bool) -> Vec<String> {
    let infos = classify_patches(mesh, ids, tolerance);
    let mut lines = Vec::new();
    lines.push(format!(
        "patch fits      {} patches{} (RMS distance / major axis; kinds up to {tolerance:.0e} taken as exact)",
        infos.len(),
        if segmented {
            ", segmented by feature angle"
        } else {
            ""
        }
    ));
    // Which curved patches `wnoffset prepare` would remesh onto their exact
    // primitive (vertices on it and determining it), so a user can see why a
    // hole keeps or loses its radius.
    let members = patch_members(mesh, ids);
    let snap = DEFAULT_PRIMITIVE_TOLERANCE * mesh.major_axis();
    let mut counts = std::collections::BTreeMap::new();
    for p in &infos {
        let exact = members
            .get(&p.id)
            .and_then(|(faces, vertices)| exact_primitive(mesh, faces, vertices, snap));
        let exact = match exact {
            Some(Shape::Plane { .. }) | None => "",
            Some(_) => "  exact (prepare snaps onto it)",
        };
        let (kind, rms, shape) = match (&p.fit, p.relative_rms) {
            (Some(f), Some(r)) => (
                f.shape.kind().name(),
                format!("{r:.2e}"),
                describe(&f.shape),
            ),
            _ => ("-", "too small to fit".to_string(), String::new()),
        };
        *counts.entry(kind).or_insert(0usize) += 1;
        lines.push(format!(
            "  patch {:>5}  faces {:>6}  vertices {:>6}  {:<8}  rms {rms}{shape}{exact}",
            p.id, p.faces, p.vertices, kind
        ));
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    lines.push(format!("patch kinds     {}", summary.join(", ")));
    lines
}

/// The size parameters of a fitted shape, model units.
fn describe(shape: &Shape) -> String {
    match *shape {
        Shape::Sphere { radius, .. } | Shape::Cylinder { radius, .. } => {
            format!("  radius {radius:.6}")
        }
        Shape::Cone { half_angle, .. } => {
            format!("  half-angle {:.4} deg", half_angle.to_degrees())
        }
        Shape::Plane { .. } | Shape::Quadric(_) => String::new(),
    }
}
