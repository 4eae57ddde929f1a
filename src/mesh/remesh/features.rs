//! What the remesher keeps: feature edges (patch boundaries, sharp dihedral
//! angles, open boundaries), the curves they form and their corners, and a
//! patch label per face.

use super::*;

/// Everything known about the input's features.
pub(super) struct Features {
    /// Curve id per input edge (NONE: not a feature).
    pub(super) edge_curve: Vec<u32>,
    /// Whether each input vertex is a fixed corner.
    pub(super) corner: Vec<bool>,
    /// Dense patch label per input face.
    pub(super) face_label: Vec<u32>,
    /// Patch id of each dense label (the input's ids, or region numbers).
    pub(super) label_ids: Vec<u32>,
    pub(super) num_curves: usize,
    pub(super) num_feature_edges: usize,
}

/// Dense labels: the patch ids when present, else the regions bounded by
/// feature edges, so every smooth vertex has one surface to project onto.
pub(super) fn face_labels(
    mesh: &TriMesh,
    topo: &Topology,
    feature: &[bool],
) -> (Vec<u32>, Vec<u32>) {
    let nf = mesh.faces.len();
    if let Some(p) = mesh.patches.as_deref().filter(|p| p.len() == nf) {
        let mut ids: Vec<u32> = p.to_vec();
        ids.sort_unstable();
        ids.dedup();
        let labels = p
            .iter()
            .map(|id| ids.binary_search(id).map_or(0, |i| i as u32))
            .collect();
        return (labels, ids);
    }
    let mut label = vec![NONE; nf];
    let mut next = 0u32;
    let mut queue = Vec::new();
    for seed in 0..nf {
        if label[seed] != NONE {
            continue;
        }
        label[seed] = next;
        queue.clear();
        queue.push(seed as u32);
        while let Some(f) = queue.pop() {
            for e in topo.face_edges(f as usize) {
                if feature[e as usize] {
                    continue;
                }
                if let Some(g) = topo.opposite_face(e as usize, f)
                    && label[g as usize] == NONE
                {
                    label[g as usize] = next;
                    queue.push(g);
                }
            }
        }
        next += 1;
    }
    let ids = (0..next).collect();
    (label, ids)
}

/// Finds feature edges, corners and curves of the input.
pub(super) fn find_features(
    mesh: &TriMesh,
    topo: &Topology,
    options: &RemeshOptions,
) -> Result<Features, RemeshError> {
    let kinds = classify_edges(mesh, topo, options.feature_angle);
    let nm = kinds
        .iter()
        .filter(|&&k| k == EdgeKind::NonManifold)
        .count();
    if nm > 0 {
        return Err(RemeshError::NonManifoldEdges(nm));
    }
    let feature: Vec<bool> = kinds
        .iter()
        .map(|&k| matches!(k, EdgeKind::Feature | EdgeKind::Boundary))
        .collect();
    let nv = mesh.positions.len();
    // Feature edges per vertex, and for degree-2 vertices their two ends.
    let mut degree = vec![0u32; nv];
    let mut ends = vec![[NONE; 2]; nv];
    for (e, _) in feature.iter().enumerate().filter(|(_, f)| **f) {
        let [a, b] = topo.edge(e);
        for (v, w) in [(a, b), (b, a)] {
            let d = degree[v as usize] as usize;
            if d < 2 {
                ends[v as usize][d] = w;
            }
            degree[v as usize] += 1;
        }
    }
    let cos_corner = options.corner_angle.to_radians().cos();
    let corner: Vec<bool> = (0..nv)
        .map(|v| match degree[v] {
            0 => false,
            2 => {
                let p = mesh.positions[v];
                let [a, b] = ends[v];
                let d1 = (p - mesh.positions[a as usize]).normalize_or_zero();
                let d2 = (mesh.positions[b as usize] - p).normalize_or_zero();
                d1.dot(d2) < cos_corner
            }
            _ => true,
        })
        .collect();
    // Curves: walk feature edges through non-corner vertices.
    let mut edge_curve = vec![NONE; topo.num_edges()];
    let mut num_curves = 0u32;
    let mut stack = Vec::new();
    for start in 0..topo.num_edges() {
        if !feature[start] || edge_curve[start] != NONE {
            continue;
        }
        edge_curve[start] = num_curves;
        stack.clear();
        stack.push(start);
        while let Some(e) = stack.pop() {
            for v in topo.edge(e) {
                if corner[v as usize] {
                    continue;
                }
                for &w in topo.vertex_neighbors(v as usize) {
                    if let Some(g) = topo.find_edge(v, w)
                        && feature[g]
                        && edge_curve[g] == NONE
                    {
                        edge_curve[g] = num_curves;
                        stack.push(g);
                    }
                }
            }
        }
        num_curves += 1;
    }
    let (face_label, label_ids) = face_labels(mesh, topo, &feature);
    Ok(Features {
        edge_curve,
        corner,
        face_label,
        label_ids,
        num_curves: num_curves as usize,
        num_feature_edges: feature.iter().filter(|&&f| f).count(),
    })
}
