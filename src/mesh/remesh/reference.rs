//! The input the remesher projects back onto: each patch's input triangles,
//! each feature curve's input polyline, and the exact primitive (plane,
//! sphere, cylinder, cone) of a patch whose vertices lie on one.

use super::*;

/// The input surface the remeshed vertices are projected back onto.
pub(super) struct Reference {
    /// Triangles of each dense patch label.
    pub(super) patches: Vec<TriangleProjector>,
    /// Edge length asked for on each triangle of `patches`.
    pub(super) patch_size: Vec<Vec<f64>>,
    /// Segments of each feature curve.
    pub(super) curves: Vec<SegmentProjector>,
    /// Edge length asked for on each segment of `curves`.
    pub(super) curve_size: Vec<Vec<f64>>,
    /// The exact primitive of each dense patch label, if it has one.
    pub(super) patch_shape: Vec<Option<Shape>>,
    /// The primitives of the patches that meet at each curve (those that have one).
    pub(super) curve_shapes: Vec<Vec<Shape>>,
    /// How far a point may be from a primitive and count as on it (model units).
    pub(super) primitive_tolerance: f64,
    /// Longest move from the input triangles onto each label's primitive
    /// (model units); a longer one means the primitive is not the surface
    /// there.
    pub(super) patch_snap: Vec<f64>,
    /// The same for each curve: the largest of its labels'.
    pub(super) curve_snap: Vec<f64>,
    /// Whether projections go on to the primitives yet: the iterations work on
    /// the input triangles, where every split midpoint has a nearby
    /// projection, and the primitives take over once the mesh is fine.
    pub(super) snap: bool,
}

impl Reference {
    /// `p` projected onto label `label`: onto its primitive when it has one
    /// and snapping is on, else onto the input point `q` nearest to `p`. The
    /// primitive is projected onto directly, not through `q`: points outside
    /// a convex chord polygon near one of its corners all have that corner as
    /// their nearest point, and would bunch up there.
    pub(super) fn onto_patch(&self, label: usize, p: DVec3, q: DVec3) -> DVec3 {
        if !self.snap {
            return q;
        }
        self.patch_shape[label]
            .filter(is_curved)
            .and_then(|s| s.closest_point(p))
            .filter(|r| r.distance(q) <= self.patch_snap[label])
            .unwrap_or(q)
    }

    /// `p` projected onto curve `curve`: onto the intersection of its
    /// patches' primitives when one of them is curved and snapping is on,
    /// else onto the input polyline's point `q` nearest to `p`.
    pub(super) fn onto_curve(&self, curve: usize, p: DVec3, q: DVec3) -> DVec3 {
        let shapes = &self.curve_shapes[curve];
        if !self.snap || !shapes.iter().any(is_curved) {
            return q;
        }
        project_onto_all(shapes, p, self.primitive_tolerance)
            .filter(|r| r.distance(q) <= self.curve_snap[curve])
            .unwrap_or(q)
    }
}

/// Projection index for each patch label and each curve of the input.
pub(super) fn build_reference(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    sizes: &InputSizes,
    tolerance: f64,
    max_snap: f64,
) -> Reference {
    let np = features.label_ids.len();
    let mut per_patch: Vec<Vec<[DVec3; 3]>> = vec![Vec::new(); np];
    let mut patch_size: Vec<Vec<f64>> = vec![Vec::new(); np];
    for f in 0..mesh.faces.len() {
        let l = features.face_label[f] as usize;
        per_patch[l].push(mesh.triangle(f));
        patch_size[l].push(sizes.face[f]);
    }
    let mut per_curve: Vec<Vec<[DVec3; 2]>> = vec![Vec::new(); features.num_curves];
    let mut curve_size: Vec<Vec<f64>> = vec![Vec::new(); features.num_curves];
    for (e, &c) in features.edge_curve.iter().enumerate() {
        if c != NONE {
            let [a, b] = topo.edge(e);
            per_curve[c as usize].push([mesh.positions[a as usize], mesh.positions[b as usize]]);
            curve_size[c as usize].push(sizes.edge[e]);
        }
    }
    let (patch_shape, curve_labels) = primitives(mesh, topo, features, tolerance);
    // A move onto a primitive may be as long as the input's own chords are
    // from it: a groove tessellated by two chords over 270 degrees is 0.67 of
    // its radius off them, far more than half a target edge.
    let mut patch_snap = vec![max_snap; np];
    for f in 0..mesh.faces.len() {
        let l = features.face_label[f] as usize;
        if let Some(shape) = patch_shape[l].filter(is_curved) {
            let [a, b, c] = mesh.triangle(f);
            let sag = [
                0.5 * (a + b),
                0.5 * (b + c),
                0.5 * (c + a),
                (a + b + c) / 3.0,
            ]
            .into_iter()
            .map(|m| shape.distance(m))
            .fold(0.0, f64::max);
            patch_snap[l] = patch_snap[l].max(SNAP_SLACK * sag);
        }
    }
    let curve_snap = curve_labels
        .iter()
        .map(|ls| {
            ls.iter()
                .map(|&l| patch_snap[l as usize])
                .fold(max_snap, f64::max)
        })
        .collect();
    let curve_shapes = curve_labels
        .iter()
        .map(|ls| ls.iter().filter_map(|&l| patch_shape[l as usize]).collect())
        .collect();
    Reference {
        patches: per_patch.into_iter().map(TriangleProjector::new).collect(),
        patch_size,
        curves: per_curve.into_iter().map(SegmentProjector::new).collect(),
        curve_size,
        patch_shape,
        curve_shapes,
        primitive_tolerance: tolerance,
        patch_snap,
        curve_snap,
        snap: false,
    }
}

/// Whether snapping onto `shape` can move a point of its chords: the input
/// triangles of a plane already lie on it, and the lines where planes meet
/// are their input polylines.
pub(super) fn is_curved(shape: &Shape) -> bool {
    !matches!(shape, Shape::Plane { .. })
}

/// A move onto a primitive may exceed the input chords' largest distance
/// from it by this factor: a split midpoint or relaxed vertex lies on the
/// chords, not only at the points the sag was measured at.
pub(super) const SNAP_SLACK: f64 = 1.25;

/// The exact primitive of each dense label (none when `tolerance` is 0), and
/// for each curve the (at most two) labels with a primitive along it.
pub(super) fn primitives(
    mesh: &TriMesh,
    topo: &Topology,
    features: &Features,
    tolerance: f64,
) -> (Vec<Option<Shape>>, Vec<Vec<u32>>) {
    let np = features.label_ids.len();
    if tolerance <= 0.0 {
        return (vec![None; np], vec![Vec::new(); features.num_curves]);
    }
    let members: Vec<(u32, Members)> = patch_members(mesh, &features.face_label)
        .into_iter()
        .collect();
    let found: Vec<(u32, Option<Shape>)> = members
        .par_iter()
        .map(|(l, (faces, vertices))| (*l, exact_primitive(mesh, faces, vertices, tolerance)))
        .collect();
    let mut shapes: Vec<Option<Shape>> = vec![None; np];
    for (l, shape) in found {
        shapes[l as usize] = shape;
    }

    let mut labels: Vec<Vec<u32>> = vec![Vec::new(); features.num_curves];
    for (e, &c) in features.edge_curve.iter().enumerate() {
        if c != NONE {
            for &f in topo.edge_faces(e) {
                let l = features.face_label[f as usize];
                if !labels[c as usize].contains(&l) {
                    labels[c as usize].push(l);
                }
            }
        }
    }
    // A rim between a primitive and a patch without one (free-form, or
    // joined by a merged sliver) goes onto the primitive alone: its input
    // vertices lie on both, and the chord sag it removes dwarfs what it moves
    // off the other patch.
    let curves = labels
        .iter()
        .map(|ls| {
            if ls.len() > 2 {
                return Vec::new();
            }
            ls.iter()
                .copied()
                .filter(|&l| shapes[l as usize].is_some())
                .collect()
        })
        .collect();
    (shapes, curves)
}
