//! The target edge length: the size the user asks for, bounded by the
//! input's curvature (no edge on a curved patch turns by more than the
//! curvature angle) and graded so neighbouring sizes differ by a bounded ratio.

use super::*;

/// Edge lengths the input asks for: per face, per feature edge, per vertex.
pub(super) struct InputSizes {
    pub(super) face: Vec<f64>,
    pub(super) edge: Vec<f64>,
    pub(super) vertex: Vec<f64>,
}

/// The edge-length bounds for a curvature `kappa` (1 / model units).
pub(super) struct SizeRule {
    pub(super) target: f64,
    pub(super) min: f64,
    pub(super) angle: f64,
    pub(super) max_deviation: f64,
}

impl SizeRule {
    pub(super) fn size(&self, kappa: f64) -> f64 {
        let mut h = self.target;
        if kappa > 0.0 && kappa.is_finite() {
            // An edge of length h on radius 1/kappa turns by h * kappa ...
            h = h.min(self.angle / kappa);
            // ... and its chord leaves the arc by h^2 kappa / 8.
            if self.max_deviation > 0.0 {
                h = h.min((8.0 * self.max_deviation / kappa).sqrt());
            }
        }
        h.max(self.min)
    }
}

/// Curvature-bounded edge lengths of the input. A patch's curvature across
/// a smooth edge is its dihedral angle over the distance between the two
/// faces' far corners measured across the edge (their heights over it),
/// which is right for the needle strips of raw cylinder and cone
/// tessellations; a curve's is its turning angle over the mean adjacent
/// segment length. Feature edges do not count for the patch curvature: a
/// crease is not a small radius.
pub(super) fn input_sizes(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    sliver: &[bool],
    rule: &SizeRule,
) -> InputSizes {
    let nf = mesh.faces.len();
    let mut kappa = vec![0.0f64; nf];
    for e in 0..topo.num_edges() {
        if features.edge_curve[e] != NONE {
            continue;
        }
        let [f, g] = topo.edge_faces(e) else {
            continue;
        };
        let (f, g) = (*f as usize, *g as usize);
        let (nf_, ng) = (mesh.face_cross(f), mesh.face_cross(g));
        let [a, b] = topo.edge(e);
        let len = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
        if len <= 0.0 {
            continue;
        }
        let theta = nf_.cross(ng).length().atan2(nf_.dot(ng));
        // The fold between a merged sliver strip and the patch it joined is
        // a crease at the remesher's resolution, not a radius to resolve.
        if sliver[f] || sliver[g] {
            continue;
        }
        let across = 0.5 * (nf_.length() + ng.length()) / len;
        if across > 0.0 && theta > 0.0 {
            let k = theta / across;
            kappa[f] = kappa[f].max(k);
            kappa[g] = kappa[g].max(k);
        }
    }
    let face: Vec<f64> = kappa.iter().map(|&k| rule.size(k)).collect();
    let nv = mesh.positions.len();
    let mut vertex = vec![rule.target; nv];
    for (f, tri) in mesh.faces.iter().enumerate() {
        for &v in tri {
            vertex[v as usize] = vertex[v as usize].min(face[f]);
        }
    }
    // Curve curvature at each non-corner vertex with two feature edges.
    let mut curve_size = vec![rule.target; nv];
    for (v, slot) in curve_size.iter_mut().enumerate() {
        if features.corner[v] {
            continue;
        }
        let p = mesh.positions[v];
        let mut ends = [DVec3::ZERO; 2];
        let mut k = 0;
        for &w in topo.vertex_neighbors(v) {
            if let Some(e) = topo.find_edge(v as u32, w)
                && features.edge_curve[e] != NONE
            {
                if k < 2 {
                    ends[k] = mesh.positions[w as usize];
                }
                k += 1;
            }
        }
        if k == 2 {
            let (d1, d2) = (p - ends[0], ends[1] - p);
            let turn = d1.cross(d2).length().atan2(d1.dot(d2));
            let mean = 0.5 * (d1.length() + d2.length());
            if mean > 0.0 {
                *slot = rule.size(turn / mean);
            }
        }
    }
    let mut edge = vec![rule.target; topo.num_edges()];
    for (e, slot) in edge.iter_mut().enumerate() {
        if features.edge_curve[e] == NONE {
            continue;
        }
        let [a, b] = topo.edge(e);
        let mut h = curve_size[a as usize].min(curve_size[b as usize]);
        for &f in topo.edge_faces(e) {
            h = h.min(face[f as usize]);
        }
        *slot = h;
        for v in [a, b] {
            vertex[v as usize] = vertex[v as usize].min(h);
        }
    }
    InputSizes { face, edge, vertex }
}
