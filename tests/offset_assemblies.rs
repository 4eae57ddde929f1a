//! Parts that touch along a face, offset outward as a whole, stay apart
//! (paper VI-C, Fig. 12): two blocks sharing a face, and a block standing
//! on a plate. No face pair of two different parts may cross (touching is
//! allowed), and each part's free faces reach the target distance.

mod common;

use glam::DVec3;
use wnoffset::mesh::{Topology, TriMesh, box_mesh};
use wnoffset::metrics::self_intersections;
use wnoffset::offset::{Distance, OffsetParams, Start, StartOptions};
use wnoffset::spatial::SurfaceLocator;

/// The parts as one mesh, each with its own vertices, and each face's part.
fn assemble(parts: &[TriMesh]) -> (TriMesh, Vec<u32>) {
    let mut mesh = TriMesh::default();
    let mut part_of = Vec::new();
    for (k, p) in parts.iter().enumerate() {
        mesh.append(p);
        part_of.extend(std::iter::repeat_n(k as u32, p.num_faces()));
    }
    (mesh, part_of)
}

/// Offsets the assembly outward by 2% of its major axis (from either start)
/// and checks the parts against each other.
fn offset_keeps_parts_apart(parts: &[TriMesh], sigma: f64) {
    let (mesh, part_of) = assemble(parts);
    let d = 0.02 * mesh.major_axis();
    for start in [Start::None, Start::Miter] {
        let params = OffsetParams {
            distance: Distance::Relative(0.02),
            sigma,
            start: StartOptions {
                kind: start,
                ..StartOptions::default()
            },
            ..OffsetParams::default()
        };
        let out = common::run_offset(&mesh, &params);
        let si = self_intersections(&out, &Topology::new(&out), Some(&part_of)).unwrap();
        let crossing: usize = si.between_groups.iter().map(|g| g.crossing_pairs).sum();
        eprintln!(
            "start {start:?}: {} face pairs between parts, {crossing} crossing",
            si.pairs_between()
        );
        assert_eq!(crossing, 0, "start {start:?}: parts cross");
        // A part's free vertices: farther than the offset and the field's
        // reach (3 sigma) from every other part; their median distance to
        // their own part's input is the target.
        let sigma_abs = sigma * mesh.major_axis();
        let mut first = 0;
        for (k, part) in parts.iter().enumerate() {
            let own = SurfaceLocator::new(part);
            let others: Vec<SurfaceLocator> = parts
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != k)
                .map(|(_, p)| SurfaceLocator::new(p))
                .collect();
            let mut distances: Vec<f64> = (0..part.num_vertices())
                .filter(|&v| {
                    others.iter().all(|o| {
                        o.closest(part.positions[v])
                            .is_some_and(|c| c.distance > d + 3.0 * sigma_abs)
                    })
                })
                .filter_map(|v| own.closest(out.positions[first + v]).map(|c| c.distance))
                .collect();
            first += part.num_vertices();
            assert!(distances.len() > 20, "part {k}: too few free vertices");
            distances.sort_by(f64::total_cmp);
            let median = distances[distances.len() / 2];
            eprintln!(
                "start {start:?}, part {k}: free vertices' median distance {:.4} of the target",
                median / d
            );
            assert!(
                (median - d).abs() <= 0.02 * d,
                "start {start:?}, part {k}: median {median} against {d}"
            );
        }
    }
}

#[test]
fn two_blocks_sharing_a_face_grow_without_growing_into_each_other() {
    let a = box_mesh(DVec3::ZERO, DVec3::ONE, 8);
    let b = box_mesh(DVec3::new(1.0, 0.0, 0.0), DVec3::new(2.0, 1.0, 1.0), 8);
    offset_keeps_parts_apart(&[a, b], 0.02);
}

#[test]
fn a_block_standing_on_a_plate_grows_without_sinking_into_it() {
    let plate = box_mesh(DVec3::new(-0.5, -0.5, -0.5), DVec3::new(1.5, 1.5, 0.0), 8);
    let block = box_mesh(DVec3::ZERO, DVec3::ONE, 8);
    offset_keeps_parts_apart(&[plate, block], 0.02);
}
