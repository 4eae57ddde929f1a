//! Procedural test shapes: an icosphere and a subdivided box, both closed,
//! manifold, outward oriented and with shared vertices.

use std::collections::HashMap;

use glam::DVec3;

use super::TriMesh;

/// A sphere of `radius` around the origin: an icosahedron whose faces are
/// split into 4 `subdivisions` times (20 * 4^s faces), vertices on the sphere.
pub fn icosphere(subdivisions: u32, radius: f64) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<DVec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| DVec3::from_array(*p).normalize())
    .collect();
    // Counter-clockwise seen from outside.
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        // One midpoint per edge, shared by both faces of the edge.
        let mut midpoint: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 3 / 2);
        let mut mid = |a: u32, b: u32, positions: &mut Vec<DVec3>| -> u32 {
            *midpoint.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let p = (positions[a as usize] + positions[b as usize]).normalize();
                positions.push(p);
                (positions.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for &[a, b, c] in &faces {
            let ab = mid(a, b, &mut positions);
            let bc = mid(b, c, &mut positions);
            let ca = mid(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    for p in &mut positions {
        *p *= radius;
    }
    TriMesh::new(positions, faces)
}

/// The box `[min, max]` with each side split into `subdivisions` x
/// `subdivisions` quads, two triangles each (`subdivisions` 0 counts as 1).
pub fn box_mesh(min: DVec3, max: DVec3, subdivisions: u32) -> TriMesh {
    let (positions, quads) = box_quads(min, max, subdivisions);
    let per_side = quads.len() / 6;
    let faces = quads
        .iter()
        .enumerate()
        .flat_map(|(i, &[q0, q1, q2, q3])| {
            // Sides come in (min, max) pairs; a min side lists its second
            // triangle first, the order this box has always had.
            if (i / per_side) % 2 == 0 {
                [[q0, q2, q3], [q0, q1, q2]]
            } else {
                [[q0, q1, q2], [q0, q2, q3]]
            }
        })
        .collect();
    TriMesh::new(positions, faces)
}

/// The quads of [`box_mesh`]: positions and, per side in the order
/// (-x, +x, -y, +y, -z, +z), `subdivisions`^2 outward-wound quads `[q0, q1,
/// q2, q3]` (`subdivisions` 0 counts as 1). A quad splits into `[q0, q1, q2]`
/// and `[q0, q2, q3]`.
pub fn box_quads(min: DVec3, max: DVec3, subdivisions: u32) -> (Vec<DVec3>, Vec<[u32; 4]>) {
    let n = subdivisions.max(1);
    // Vertices are identified by integer lattice coordinates, so the sides
    // share their edge and corner vertices exactly.
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let coord = |l: u32, d: usize| -> f64 {
        if l == n {
            max[d]
        } else {
            min[d] + (max[d] - min[d]) * (f64::from(l) / f64::from(n))
        }
    };
    let mut vertex = |l: [u32; 3], positions: &mut Vec<DVec3>| -> u32 {
        *index.entry(l).or_insert_with(|| {
            positions.push(DVec3::new(coord(l[0], 0), coord(l[1], 1), coord(l[2], 2)));
            (positions.len() - 1) as u32
        })
    };
    let mut quads = Vec::with_capacity(6 * (n * n) as usize);
    for d in 0..3 {
        // (u, v, d) is a cyclic permutation, so e_u x e_v = +e_d.
        let (u, v) = ((d + 1) % 3, (d + 2) % 3);
        for side in [0, n] {
            for a in 0..n {
                for b in 0..n {
                    let mut q = [[0u32; 3]; 4];
                    for (k, (da, db)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                        q[k][d] = side;
                        q[k][u] = a + da;
                        q[k][v] = b + db;
                    }
                    let [p0, p1, p2, p3] = q.map(|l| vertex(l, &mut positions));
                    quads.push(if side == n {
                        [p0, p1, p2, p3]
                    } else {
                        // The min side faces -e_d: reverse the winding.
                        [p0, p3, p2, p1]
                    });
                }
            }
        }
    }
    (positions, quads)
}
