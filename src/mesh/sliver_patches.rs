//! Merging sliver patches: B-rep faces far narrower than the smoothing width
//! (a 0.003-wide chamfer along a 94-long plate edge in NH-Rep 00007974_5)
//! joined to the neighbour they share the most boundary with.
//!
//! Why: a patch boundary is a feature curve the remesher keeps exactly, so a
//! strip narrower than its shortest edge can only be tiled by slivers (that
//! model's prepared mesh had a 0.34 degree minimum angle), and the offset
//! holds both of its curves sharp although the field, blurred over sigma,
//! cannot tell the strip from a crease. Merged, one of the two curves stays a
//! feature and the other becomes a smooth fold inside the neighbour patch, so
//! the surface keeps its shape to within the strip's width.

use std::collections::BTreeMap;

use super::{Topology, TriMesh};

/// One patch merged away by [`merge_sliver_patches`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MergedSliver {
    /// The sliver's patch id (it no longer occurs in the mesh).
    pub patch: u32,
    /// The patch its faces now belong to.
    pub into: u32,
    /// The sliver's width estimate `2 area / perimeter`, model units.
    pub width: f64,
    /// Its faces.
    pub faces: usize,
}

/// Merges every patch of `mesh` whose width `2 area / perimeter` (exact for a
/// disc's radius, the width for a long strip) is below `min_width` (model
/// units) into the adjacent patch with which it shares the longest
/// boundary, narrowest first. The perimeter counts patch-boundary and open
/// boundary edges. A patch with no neighbouring patch is left alone.
/// `topo` is `mesh`'s connectivity (patch ids play no part in it). Returns
/// what was merged; does nothing when the mesh has no patch ids.
pub fn merge_sliver_patches(
    mesh: &mut TriMesh,
    topo: &Topology,
    min_width: f64,
) -> Vec<MergedSliver> {
    let Some(ids) = mesh.patches.as_ref() else {
        return Vec::new();
    };
    if ids.len() != mesh.num_faces() || min_width.is_nan() || min_width <= 0.0 {
        return Vec::new();
    }
    let mut area: BTreeMap<u32, (f64, usize)> = BTreeMap::new();
    for (f, &p) in ids.iter().enumerate() {
        let slot = area.entry(p).or_default();
        slot.0 += mesh.face_area(f);
        slot.1 += 1;
    }
    let mut perimeter: BTreeMap<u32, f64> = BTreeMap::new();
    // Shared boundary length per (sliver candidate, neighbour) pair.
    let mut shared: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    for e in 0..topo.num_edges() {
        let [a, b] = topo.edge(e);
        let len = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
        match topo.edge_faces(e) {
            [f] => *perimeter.entry(ids[*f as usize]).or_default() += len,
            [f, g] => {
                let (p, q) = (ids[*f as usize], ids[*g as usize]);
                if p != q {
                    *perimeter.entry(p).or_default() += len;
                    *perimeter.entry(q).or_default() += len;
                    *shared.entry((p, q)).or_default() += len;
                    *shared.entry((q, p)).or_default() += len;
                }
            }
            // Non-manifold edges: the remesher refuses them anyway.
            _ => {}
        }
    }
    let mut slivers: Vec<(f64, u32)> = area
        .iter()
        .filter_map(|(&p, &(a, _))| {
            let per = perimeter.get(&p).copied().unwrap_or(0.0);
            let width = if per > 0.0 {
                2.0 * a / per
            } else {
                f64::INFINITY
            };
            (width < min_width).then_some((width, p))
        })
        .collect();
    slivers.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    // Where each id ended up, so that a sliver next to a merged sliver
    // follows it into the surviving patch.
    let mut target: BTreeMap<u32, u32> = BTreeMap::new();
    let resolve = |target: &BTreeMap<u32, u32>, mut p: u32| {
        while let Some(&q) = target.get(&p) {
            p = q;
        }
        p
    };
    let mut merged = Vec::new();
    for (width, p) in slivers {
        let mut best: Option<(f64, u32)> = None;
        for (&(s, q), &len) in shared.range((p, 0)..=(p, u32::MAX)) {
            debug_assert_eq!(s, p);
            let q = resolve(&target, q);
            if q != p && best.is_none_or(|(l, b)| len > l || (len == l && q < b)) {
                best = Some((len, q));
            }
        }
        if let Some((_, into)) = best {
            target.insert(p, into);
            merged.push(MergedSliver {
                patch: p,
                into,
                width,
                faces: area[&p].1,
            });
        }
    }
    if !merged.is_empty()
        && let Some(ids) = mesh.patches.as_mut()
    {
        for id in ids.iter_mut() {
            *id = resolve(&target, *id);
        }
        // Later slivers may have merged into earlier ones' targets that moved.
        for m in &mut merged {
            m.into = resolve(&target, m.into);
        }
    }
    merged
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn merge(mesh: &mut TriMesh, min_width: f64) -> Vec<MergedSliver> {
        let topo = Topology::new(mesh);
        merge_sliver_patches(mesh, &topo, min_width)
    }

    /// A plate of `n x 2` unit squares (patches 0 and 2) with a strip of
    /// width `w` (patch 1) between them, all in the plane z = 0.
    fn plate_with_strip(w: f64) -> TriMesh {
        let n = 6;
        let xs: Vec<f64> = vec![0.0, 1.0, 1.0 + w, 2.0 + w];
        let mut positions = Vec::new();
        for j in 0..=n {
            for &x in &xs {
                positions.push(DVec3::new(x, j as f64, 0.0));
            }
        }
        let mut faces = Vec::new();
        let mut patches = Vec::new();
        for j in 0..n as u32 {
            for i in 0..3u32 {
                let (a, b) = (4 * j + i, 4 * j + i + 1);
                let (c, d) = (a + 4, b + 4);
                faces.push([a, b, d]);
                faces.push([a, d, c]);
                patches.extend([i, i]);
            }
        }
        let mut m = TriMesh::new(positions, faces);
        m.patches = Some(patches);
        m
    }

    #[test]
    fn a_narrow_strip_joins_a_neighbour_and_a_wide_one_stays() {
        let mut m = plate_with_strip(1e-3);
        let merged = merge(&mut m, 0.01);
        assert_eq!(merged.len(), 1, "{merged:?}");
        let s = merged[0];
        assert_eq!(s.patch, 1);
        assert!(s.into == 0 || s.into == 2);
        // Width 2 (6 w) / (2 * 6 + 2 w) is w to within w^2.
        assert!((s.width - 1e-3).abs() < 1e-6, "{}", s.width);
        assert_eq!(s.faces, 12);
        let ids = m.patches.as_ref().unwrap();
        assert!(!ids.contains(&1));
        assert_eq!(ids.iter().filter(|&&p| p == s.into).count(), 24);

        let mut wide = plate_with_strip(0.5);
        assert!(merge(&mut wide, 0.01).is_empty());
        assert_eq!(wide.patches, plate_with_strip(0.5).patches);
    }

    #[test]
    fn no_patches_or_no_neighbour_means_nothing_to_merge() {
        let mut m = plate_with_strip(1e-3);
        m.patches = None;
        assert!(merge(&mut m, 1.0).is_empty());
        // One patch only: a threshold above its width finds no neighbour.
        let mut one = plate_with_strip(1e-3);
        one.patches = Some(vec![7; one.num_faces()]);
        assert!(merge(&mut one, 100.0).is_empty());
    }
}
