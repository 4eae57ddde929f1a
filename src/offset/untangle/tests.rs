//! Tests of `untangle`, on procedural shapes.

use super::*;
use crate::mesh::box_mesh;

fn run(
    start: &[DVec3],
    mesh: &mut TriMesh,
    topo: &Topology,
    allowed: &AllowedPairs,
) -> UntangleReport {
    untangle(start, mesh, topo, allowed, &UntangleOptions::default())
        .unwrap()
        .0
}

/// Two boxes side by side with a gap; the "step" pushes the left one's
/// right face through the right box.
fn colliding() -> (Vec<DVec3>, TriMesh, Topology) {
    let mut a = box_mesh(DVec3::new(-1.0, 0.0, 0.0), DVec3::new(-0.05, 1.0, 1.0), 3);
    let b = box_mesh(DVec3::new(0.05, 0.0, 0.0), DVec3::new(1.0, 1.0, 1.0), 3);
    let offset = a.positions.len() as u32;
    a.positions.extend(&b.positions);
    a.faces
        .extend(b.faces.iter().map(|f| f.map(|i| i + offset)));
    let topo = Topology::new(&a);
    let start = a.positions.clone();
    for (v, p) in a.positions.iter_mut().enumerate() {
        if (v as u32) < offset && p.x > -0.06 {
            p.x += 0.3;
        }
        // Far from the collision, the left face moves away.
        if (v as u32) < offset && p.x < -0.99 {
            p.x -= 0.1;
        }
    }
    (start, a, topo)
}

#[test]
fn a_step_into_a_neighbour_is_shortened_until_clean() {
    let (start, mut mesh, topo) = colliding();
    let before = Topology::new(&mesh);
    let input = TriMesh {
        positions: start.clone(),
        ..mesh.clone()
    };
    let allowed = AllowedPairs::of(&input, &topo).unwrap();
    assert_eq!(allowed.num_face_pairs(), 0);
    let report = run(&start, &mut mesh, &topo, &allowed);
    assert!(report.new_pairs > 0, "the step must have collided");
    assert_eq!(report.remaining_pairs, 0);
    assert!(!report.step_given_back, "a local hold was enough");
    assert_eq!(
        self_intersections(&mesh, &before, None).unwrap().num_pairs,
        0
    );
    // The moved face advanced as far as it could: the gap is 0.1, so a share
    // of 1/4 (0.075) is clean and 1/2 (0.15) is not.
    assert!(
        report.min_share > 0.0 && report.min_share < 0.5,
        "{report:?}"
    );
    // Vertices away from the collision keep their full step.
    let far: Vec<usize> = (0..start.len()).filter(|&v| start[v].x < -0.99).collect();
    assert!(!far.is_empty());
    for v in far {
        assert_eq!(mesh.positions[v].x, start[v].x - 0.1, "vertex {v}");
    }
}

#[test]
fn a_part_that_runs_into_another_is_held_and_the_others_keep_their_step() {
    // Box a moves bodily 0.6 towards box b, 0.1 away, while box c, far
    // from both, rises by 0.01. No hold of a few rings clears a: its free
    // vertices overrun the held ones. The whole step used to be given back,
    // c's rise with it.
    let mut mesh = box_mesh(DVec3::new(-1.0, 0.0, 0.0), DVec3::new(-0.05, 1.0, 1.0), 6);
    let b_first = mesh.positions.len() as u32;
    for part in [
        box_mesh(DVec3::new(0.05, 0.0, 0.0), DVec3::new(1.0, 1.0, 1.0), 3),
        box_mesh(DVec3::new(0.0, 0.0, 3.0), DVec3::new(1.0, 1.0, 4.0), 2),
    ] {
        let first = mesh.positions.len() as u32;
        mesh.positions.extend(&part.positions);
        mesh.faces
            .extend(part.faces.iter().map(|f| f.map(|i| i + first)));
    }
    let topo = Topology::new(&mesh);
    let allowed = AllowedPairs::of(&mesh, &topo).unwrap();
    let start = mesh.positions.clone();
    for (v, p) in mesh.positions.iter_mut().enumerate() {
        if (v as u32) < b_first {
            p.x += 0.6;
        } else if p.z >= 3.0 {
            p.z += 0.01;
        }
    }
    let options = UntangleOptions {
        max_rounds: 1,
        carry_sweeps: 0,
        ..UntangleOptions::default()
    };
    let report = untangle(&start, &mut mesh, &topo, &allowed, &options)
        .unwrap()
        .0;
    assert!(report.new_pairs > 0, "{report:?}");
    assert!(!report.step_given_back, "{report:?}");
    assert!(report.widened_rings >= 2, "{report:?}");
    assert_eq!((report.remaining_pairs, report.remaining_flipped), (0, 0));
    assert_eq!(self_intersections(&mesh, &topo, None).unwrap().num_pairs, 0);
    for (v, s) in start.iter().enumerate().filter(|(_, s)| s.z >= 3.0) {
        assert_eq!(mesh.positions[v].z, s.z + 0.01, "vertex {v} of c");
    }
}

#[test]
fn a_clean_step_is_left_alone() {
    let (start, mut mesh, topo) = colliding();
    for (p, s) in mesh.positions.iter_mut().zip(&start) {
        *p = *s + DVec3::new(0.0, 0.0, 0.01);
    }
    let moved = mesh.positions.clone();
    let allowed = AllowedPairs::default();
    let report = run(&start, &mut mesh, &topo, &allowed);
    assert_eq!(report.new_pairs, 0);
    assert_eq!(report.rounds, 0);
    assert_eq!(mesh.positions, moved);
}

/// A unit box (the input, its topology and allowed pairs) and a step in
/// which everything sinks by `sink` and the top's centre vertex (returned)
/// also slides past its neighbour at x = 0.75, turning its faces over.
fn sinking_box_with_a_slide(sink: f64) -> (TriMesh, Topology, AllowedPairs, usize, TriMesh) {
    let input = box_mesh(DVec3::ZERO, DVec3::ONE, 4);
    let topo = Topology::new(&input);
    let allowed = AllowedPairs::of(&input, &topo).unwrap();
    let centre = (0..input.positions.len())
        .find(|&v| input.positions[v].distance(DVec3::new(0.5, 0.5, 1.0)) < 1e-12)
        .unwrap();
    let mut stepped = input.clone();
    for p in stepped.positions.iter_mut() {
        p.z -= sink;
    }
    stepped.positions[centre].x += 0.4;
    (input, topo, allowed, centre, stepped)
}

#[test]
fn a_step_that_turns_faces_over_is_shortened_until_none_is() {
    let (input, topo, allowed, centre, mut mesh) = sinking_box_with_a_slide(0.01);
    let start = input.positions.clone();
    assert!(flipped_count(&input, &mesh) > 0);
    let report = run(&start, &mut mesh, &topo, &allowed);
    assert!(report.new_flipped > 0, "{report:?}");
    assert_eq!(report.remaining_flipped, 0, "{report:?}");
    assert_eq!(flipped_count(&input, &mesh), 0);
    // Half the slide (to 0.7) is clean, the whole one is not.
    assert_eq!(report.min_share, 0.5, "{report:?}");
    assert!((mesh.positions[centre].x - 0.7).abs() < 1e-12);
    // The bottom is far from the centre and keeps its whole step.
    for v in (0..start.len()).filter(|&v| start[v].z == 0.0) {
        assert_eq!(mesh.positions[v].z, -0.01, "vertex {v}");
    }
}

#[test]
fn a_held_region_is_carried_along_with_its_surroundings() {
    let (input, topo, allowed, centre, mut carried) = sinking_box_with_a_slide(0.1);
    let start = input.positions.clone();
    let report = run(&start, &mut carried, &topo, &allowed);
    assert_eq!(report.remaining_flipped, 0, "{report:?}");
    assert!(report.carried_vertices > 0, "{report:?}");
    assert!(report.held_vertices >= report.carried_vertices);
    // The held vertices sank with the rest: their base is the sinking of
    // their neighbours, and only the slide was shortened.
    for (v, (p, s)) in carried.positions.iter().zip(&start).enumerate() {
        assert!((p.z - (s.z - 0.1)).abs() < 1e-9, "vertex {v}: {p} from {s}");
    }
    assert!((carried.positions[centre].x - 0.7).abs() < 1e-9);
    // Held at their start instead, they stay above the rest.
    let (.., mut behind) = sinking_box_with_a_slide(0.1);
    let options = UntangleOptions {
        carry_sweeps: 0,
        ..UntangleOptions::default()
    };
    let report = untangle(&start, &mut behind, &topo, &allowed, &options)
        .unwrap()
        .0;
    assert_eq!(report.carried_vertices, 0);
    assert_eq!(report.remaining_flipped, 0);
    let above = behind.positions[centre].z - (start[centre].z - 0.1);
    assert!((above - 0.05).abs() < 1e-9, "{above}");
}

fn flipped_count(input: &TriMesh, output: &TriMesh) -> usize {
    flipped_faces(input, output).unwrap().count
}

#[test]
fn pairs_between_parts_that_touched_in_the_input_are_allowed() {
    // Overlapping boxes: every pair between them is the input's own.
    let mut a = box_mesh(DVec3::ZERO, DVec3::ONE, 2);
    let b = box_mesh(DVec3::splat(0.5), DVec3::splat(1.5), 2);
    let offset = a.positions.len() as u32;
    a.positions.extend(&b.positions);
    a.faces
        .extend(b.faces.iter().map(|f| f.map(|i| i + offset)));
    let topo = Topology::new(&a);
    let allowed = AllowedPairs::of(&a, &topo).unwrap();
    assert!(allowed.num_face_pairs() > 0);
    let start = a.positions.clone();
    // Grow both boxes a little: new face pairs between the same two parts.
    for p in a.positions.iter_mut() {
        *p *= 1.02;
    }
    let report = untangle(&start, &mut a, &topo, &allowed, &UntangleOptions::default())
        .unwrap()
        .0;
    assert_eq!(report.new_pairs, 0, "{report:?}");
}
