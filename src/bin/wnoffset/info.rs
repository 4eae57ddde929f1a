//! `wnoffset info`: what is in a mesh file and what is wrong with it.

use crate::InfoArgs;
use anyhow::{Result, bail};
use glam::DVec3;
use wnoffset::mesh::DEFAULT_PRIMITIVE_TOLERANCE;
use wnoffset::mesh::patches::{classify_patches, patch_members};
use wnoffset::mesh::primitive_snap::exact_primitive;
use wnoffset::mesh::quadric_fit::Shape;
use wnoffset::mesh::segment_by_features;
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
    println!("file            {}", a.mesh.display());
    println!("vertices        {}", mesh.num_vertices());
    println!("faces           {}", mesh.num_faces());
    println!("edges           {}", topo.num_edges());
    println!("bbox min        {:.6} {:.6} {:.6}", lo.x, lo.y, lo.z);
    println!("bbox max        {:.6} {:.6} {:.6}", hi.x, hi.y, hi.z);
    println!("major axis      {:.6}", mesh.major_axis());
    println!(
        "mean edge       {:.6} ({:.2} sigma at the default sigma 0.005 x major axis)",
        mesh.mean_edge_length(),
        mesh.mean_edge_length() / (0.005 * mesh.major_axis()).max(f64::MIN_POSITIVE)
    );
    println!("components      {}", topo.num_components());
    println!("boundary loops  {}", topo.boundary_loops().len());
    match topo.genus() {
        Some(g) => println!("genus           {g}"),
        None => println!("genus           - (not a closed manifold)"),
    }
    let patches = mesh.patches.as_ref().map(|p| {
        let mut ids = p.clone();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    });
    println!(
        "patches         {}",
        patches.map_or("none".to_string(), |n| n.to_string())
    );
    if let Some(parts) = &loaded.parts {
        let mut ids = parts.clone();
        ids.sort_unstable();
        ids.dedup();
        println!("parts           {}", ids.len());
    }
    println!(
        "feature edges   {} ({} from {})",
        count(EdgeKind::Feature),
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
    println!("signed volume   {:.6e}", mesh.signed_volume());
    // Segment for the table when the file has no patches, without changing the
    // feature-edge count above (which then follows the dihedral angle).
    let ids = match &mesh.patches {
        Some(p) => p.clone(),
        None => segment_by_features(mesh, &topo, a.feature_angle),
    };
    print_patch_table(mesh, &ids, a.classify_tolerance, mesh.patches.is_none());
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
    for w in &loaded.warnings {
        problems.push(w.to_string());
    }
    if problems.is_empty() {
        println!("problems        none");
    } else {
        println!("problems");
        for p in problems {
            println!("  - {p}");
        }
    }
    Ok(())
}

/// One line per patch: id, size, fitted kind, RMS residual relative to the
/// major axis, and whether preparation snaps it onto an exact primitive.
fn print_patch_table(mesh: &TriMesh, ids: &[u32], tolerance: f64, segmented: bool) {
    let infos = classify_patches(mesh, ids, tolerance);
    println!(
        "patch fits      {} patches{} (RMS distance / major axis; kinds up to {tolerance:.0e} taken as exact)",
        infos.len(),
        if segmented {
            ", segmented by feature angle"
        } else {
            ""
        }
    );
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
        println!(
            "  patch {:>5}  faces {:>6}  vertices {:>6}  {:<8}  rms {rms}{shape}{exact}",
            p.id, p.faces, p.vertices, kind
        );
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    println!("patch kinds     {}", summary.join(", "));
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
