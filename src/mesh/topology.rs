//! Mesh connectivity, kept apart from geometry (as in geometry-central): edges,
//! incidences, boundaries, components and orientation consistency.
//!
//! Everything is built once from the face list with sorts and counting passes
//! into flat CSR arrays, so a 50k-face mesh costs a few milliseconds and an
//! offset step that only moves vertices can keep using the same `Topology`.

use super::TriMesh;

/// Connectivity of a [`TriMesh`]: unique undirected edges and the incidence
/// relations between vertices, edges and faces.
///
/// Edges are sorted vertex pairs `[a, b]` with `a <= b`, stored in
/// lexicographic order, so [`Topology::find_edge`] is a binary search. Edge `i`
/// of face `f` joins its corners `i` and `(i + 1) % 3`.
#[derive(Clone, Debug)]
pub struct Topology {
    num_vertices: usize,
    edges: Vec<[u32; 2]>,
    /// CSR offsets into `edge_faces` / `edge_forward`, length `edges + 1`.
    edge_face_offsets: Vec<u32>,
    edge_faces: Vec<u32>,
    /// For each entry of `edge_faces`: does that face run the edge from `a` to `b`?
    edge_forward: Vec<bool>,
    face_edges: Vec<[u32; 3]>,
    vertex_face_offsets: Vec<u32>,
    vertex_faces: Vec<u32>,
    vertex_neighbor_offsets: Vec<u32>,
    vertex_neighbors: Vec<u32>,
    boundary_edges: Vec<u32>,
    non_manifold_edges: Vec<u32>,
    inconsistent_edges: Vec<u32>,
    boundary_loops: Vec<Vec<u32>>,
    face_component: Vec<u32>,
    num_components: usize,
}

/// Turns per-bucket counts into CSR offsets (exclusive prefix sum, one extra entry).
fn offsets_from_counts(counts: &[u32]) -> Vec<u32> {
    let mut offsets = Vec::with_capacity(counts.len() + 1);
    let mut acc = 0u32;
    offsets.push(0);
    for &c in counts {
        acc += c;
        offsets.push(acc);
    }
    offsets
}

/// Union-find root with path halving (faces of one component end up with
/// one root; a vertex's faces of one sheet, in `offset::mitered_start`).
pub(crate) fn find_root(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let grand = parent[parent[x as usize] as usize];
        parent[x as usize] = grand;
        x = grand;
    }
    x
}

impl Topology {
    /// Builds the connectivity of `mesh`.
    ///
    /// Works on any face list: vertex indices beyond `positions` just extend the
    /// vertex range, and repeated indices produce self-loop edges, so this never
    /// panics on unvalidated input (validation reports such faces separately).
    pub fn new(mesh: &TriMesh) -> Topology {
        let faces = &mesh.faces;
        let max_index = faces
            .iter()
            .flat_map(|f| f.iter().copied())
            .max()
            .map_or(0, |m| m as usize + 1);
        let num_vertices = mesh.positions.len().max(max_index);

        // Half-edges keyed by their undirected vertex pair; sorting groups the
        // (usually two) half-edges of each edge next to each other.
        let mut half: Vec<(u64, u32)> = Vec::with_capacity(faces.len() * 3);
        for (f, tri) in faces.iter().enumerate() {
            for i in 0..3 {
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                half.push((key, (f as u32) * 3 + i as u32));
            }
        }
        half.sort_unstable();

        let mut edges = Vec::with_capacity(faces.len() * 3 / 2 + 1);
        let mut edge_face_offsets = Vec::with_capacity(edges.capacity() + 1);
        let mut edge_faces = Vec::with_capacity(half.len());
        let mut edge_forward = Vec::with_capacity(half.len());
        let mut face_edges = vec![[0u32; 3]; faces.len()];
        edge_face_offsets.push(0u32);
        let mut i = 0;
        while i < half.len() {
            let key = half[i].0;
            let e = edges.len() as u32;
            let a = (key >> 32) as u32;
            let b = key as u32;
            edges.push([a, b]);
            while i < half.len() && half[i].0 == key {
                let h = half[i].1;
                let (f, corner) = ((h / 3) as usize, (h % 3) as usize);
                face_edges[f][corner] = e;
                edge_faces.push(f as u32);
                edge_forward.push(faces[f][corner] == a);
                i += 1;
            }
            edge_face_offsets.push(edge_faces.len() as u32);
        }

        // Vertex -> faces by counting sort.
        let mut counts = vec![0u32; num_vertices];
        for tri in faces {
            for &v in tri {
                counts[v as usize] += 1;
            }
        }
        let vertex_face_offsets = offsets_from_counts(&counts);
        let mut cursor: Vec<u32> = vertex_face_offsets[..num_vertices].to_vec();
        let mut vertex_faces = vec![0u32; faces.len() * 3];
        for (f, tri) in faces.iter().enumerate() {
            for &v in tri {
                let slot = &mut cursor[v as usize];
                vertex_faces[*slot as usize] = f as u32;
                *slot += 1;
            }
        }

        // Vertex -> neighbours from the unique edges (self loops skipped).
        counts.iter_mut().for_each(|c| *c = 0);
        for &[a, b] in &edges {
            if a != b {
                counts[a as usize] += 1;
                counts[b as usize] += 1;
            }
        }
        let vertex_neighbor_offsets = offsets_from_counts(&counts);
        let mut cursor: Vec<u32> = vertex_neighbor_offsets[..num_vertices].to_vec();
        let mut vertex_neighbors =
            vec![0u32; *vertex_neighbor_offsets.last().unwrap_or(&0) as usize];
        for &[a, b] in &edges {
            if a != b {
                vertex_neighbors[cursor[a as usize] as usize] = b;
                cursor[a as usize] += 1;
                vertex_neighbors[cursor[b as usize] as usize] = a;
                cursor[b as usize] += 1;
            }
        }

        // Edge classes and orientation: an interior edge is consistent when its
        // two faces run it in opposite directions.
        let mut boundary_edges = Vec::new();
        let mut non_manifold_edges = Vec::new();
        let mut inconsistent_edges = Vec::new();
        for e in 0..edges.len() {
            let (lo, hi) = (
                edge_face_offsets[e] as usize,
                edge_face_offsets[e + 1] as usize,
            );
            match hi - lo {
                1 => boundary_edges.push(e as u32),
                2 => {
                    if edge_forward[lo] == edge_forward[lo + 1] {
                        inconsistent_edges.push(e as u32);
                    }
                }
                _ => non_manifold_edges.push(e as u32),
            }
        }

        // Components: faces sharing an edge are connected.
        let mut parent: Vec<u32> = (0..faces.len() as u32).collect();
        for e in 0..edges.len() {
            let ef = &edge_faces[edge_face_offsets[e] as usize..edge_face_offsets[e + 1] as usize];
            if let Some((&first, rest)) = ef.split_first() {
                for &g in rest {
                    let (ra, rb) = (find_root(&mut parent, first), find_root(&mut parent, g));
                    if ra != rb {
                        parent[ra.max(rb) as usize] = ra.min(rb);
                    }
                }
            }
        }
        // Dense labels in order of each component's first face.
        let mut label = vec![u32::MAX; faces.len()];
        let mut face_component = vec![0u32; faces.len()];
        let mut num_components = 0usize;
        for (f, slot) in face_component.iter_mut().enumerate() {
            let r = find_root(&mut parent, f as u32) as usize;
            if label[r] == u32::MAX {
                label[r] = num_components as u32;
                num_components += 1;
            }
            *slot = label[r];
        }

        let mut topo = Topology {
            num_vertices,
            edges,
            edge_face_offsets,
            edge_faces,
            edge_forward,
            face_edges,
            vertex_face_offsets,
            vertex_faces,
            vertex_neighbor_offsets,
            vertex_neighbors,
            boundary_edges,
            non_manifold_edges,
            inconsistent_edges,
            boundary_loops: Vec::new(),
            face_component,
            num_components,
        };
        topo.boundary_loops = topo.trace_boundary_loops();
        topo
    }

    /// Chains boundary edges into vertex cycles, walking undirected so that a
    /// badly oriented boundary still yields its loop; each loop then runs in
    /// the direction of the face on its first edge.
    fn trace_boundary_loops(&self) -> Vec<Vec<u32>> {
        if self.boundary_edges.is_empty() {
            return Vec::new();
        }
        let mut counts = vec![0u32; self.num_vertices];
        for &e in &self.boundary_edges {
            let [a, b] = self.edges[e as usize];
            counts[a as usize] += 1;
            counts[b as usize] += 1;
        }
        let offsets = offsets_from_counts(&counts);
        let mut cursor: Vec<u32> = offsets[..self.num_vertices].to_vec();
        let mut incident = vec![0u32; *offsets.last().unwrap_or(&0) as usize];
        for (k, &e) in self.boundary_edges.iter().enumerate() {
            let [a, b] = self.edges[e as usize];
            for v in [a, b] {
                incident[cursor[v as usize] as usize] = k as u32;
                cursor[v as usize] += 1;
            }
        }
        let mut used = vec![false; self.boundary_edges.len()];
        let mut loops = Vec::new();
        for start in 0..self.boundary_edges.len() {
            if used[start] {
                continue;
            }
            used[start] = true;
            let e = self.boundary_edges[start] as usize;
            let [a, b] = self.edges[e];
            // Orient the walk like the face on the first edge.
            let forward = self.edge_forward[self.edge_face_offsets[e] as usize];
            let (v0, mut cur) = if forward { (a, b) } else { (b, a) };
            let mut cycle = vec![v0];
            while cur != v0 {
                cycle.push(cur);
                let slice =
                    &incident[offsets[cur as usize] as usize..offsets[cur as usize + 1] as usize];
                let Some(&next) = slice.iter().find(|&&k| !used[k as usize]) else {
                    break; // open chain (non-manifold boundary vertex); keep what we have
                };
                used[next as usize] = true;
                let [p, q] = self.edges[self.boundary_edges[next as usize] as usize];
                cur = if p == cur { q } else { p };
            }
            loops.push(cycle);
        }
        loops
    }

    /// Number of vertices covered (mesh vertices, or more if faces index beyond them).
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Number of unique undirected edges.
    pub fn num_edges(&self) -> usize {
        self.edges.len()
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.face_edges.len()
    }

    /// All edges as sorted vertex pairs, in lexicographic order.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// The sorted vertex pair of edge `e`.
    #[inline]
    pub fn edge(&self, e: usize) -> [u32; 2] {
        self.edges[e]
    }

    /// Index of the edge joining `a` and `b` (either order), if it exists.
    pub fn find_edge(&self, a: u32, b: u32) -> Option<usize> {
        self.edges.binary_search(&[a.min(b), a.max(b)]).ok()
    }

    /// Faces incident to edge `e` (one for boundary, two for interior, more for non-manifold).
    #[inline]
    pub fn edge_faces(&self, e: usize) -> &[u32] {
        &self.edge_faces[self.edge_face_offsets[e] as usize..self.edge_face_offsets[e + 1] as usize]
    }

    /// For each face of [`Topology::edge_faces`]: whether it runs edge `e` from
    /// its smaller to its larger vertex.
    #[inline]
    pub fn edge_face_forward(&self, e: usize) -> &[bool] {
        &self.edge_forward
            [self.edge_face_offsets[e] as usize..self.edge_face_offsets[e + 1] as usize]
    }

    /// The three edges of face `f`; edge `i` joins corners `i` and `(i + 1) % 3`.
    #[inline]
    pub fn face_edges(&self, f: usize) -> [u32; 3] {
        self.face_edges[f]
    }

    /// The corner of face `f` that is not on its edge `e`; `None` when `e`
    /// is not one of `f`'s edges or the face repeats a corner.
    pub fn opposite_vertex(&self, f: usize, e: usize) -> Option<u32> {
        let [a, b] = self.edge(e);
        self.face_edges(f)
            .contains(&(e as u32))
            .then(|| {
                self.face_edges(f)
                    .iter()
                    .flat_map(|&g| self.edge(g as usize))
                    .find(|&v| v != a && v != b)
            })
            .flatten()
    }

    /// The face across edge `e` from face `f`, when `e` is an interior manifold edge.
    pub fn opposite_face(&self, e: usize, f: u32) -> Option<u32> {
        match self.edge_faces(e) {
            [a, b] if *a == f => Some(*b),
            [a, b] if *b == f => Some(*a),
            _ => None,
        }
    }

    /// Faces incident to vertex `v` (a face with a repeated corner appears once per corner).
    #[inline]
    pub fn vertex_faces(&self, v: usize) -> &[u32] {
        &self.vertex_faces
            [self.vertex_face_offsets[v] as usize..self.vertex_face_offsets[v + 1] as usize]
    }

    /// Vertices joined to `v` by an edge.
    #[inline]
    pub fn vertex_neighbors(&self, v: usize) -> &[u32] {
        &self.vertex_neighbors
            [self.vertex_neighbor_offsets[v] as usize..self.vertex_neighbor_offsets[v + 1] as usize]
    }

    /// Adds to `marked` (one flag per vertex) every vertex within `rings`
    /// edges of a marked one: the neighbourhood a local operation works on.
    pub fn grow_rings(&self, marked: &mut [bool], rings: usize) {
        let mut frontier: Vec<usize> = (0..marked.len()).filter(|&v| marked[v]).collect();
        for _ in 0..rings {
            let mut next = Vec::new();
            for v in frontier {
                for &u in self.vertex_neighbors(v) {
                    if !marked[u as usize] {
                        marked[u as usize] = true;
                        next.push(u as usize);
                    }
                }
            }
            if next.is_empty() {
                break;
            }
            frontier = next;
        }
    }

    /// Edges with exactly one face.
    pub fn boundary_edges(&self) -> &[u32] {
        &self.boundary_edges
    }

    /// Whether edge `e` has exactly one face.
    #[inline]
    pub fn is_boundary_edge(&self, e: usize) -> bool {
        self.edge_face_offsets[e + 1] - self.edge_face_offsets[e] == 1
    }

    /// Boundary loops as ordered vertex cycles (first vertex not repeated at the end).
    ///
    /// Each loop runs like the face on its first edge. Where boundaries touch at a
    /// vertex the split into loops is arbitrary, and a chain may stay open.
    pub fn boundary_loops(&self) -> &[Vec<u32>] {
        &self.boundary_loops
    }

    /// Edges with more than two faces.
    pub fn non_manifold_edges(&self) -> &[u32] {
        &self.non_manifold_edges
    }

    /// Whether every edge has at most two faces.
    pub fn is_manifold(&self) -> bool {
        self.non_manifold_edges.is_empty()
    }

    /// Whether the mesh has no boundary edges (it may still be non-manifold).
    pub fn is_closed(&self) -> bool {
        self.boundary_edges.is_empty()
    }

    /// Interior (two-face) edges that both faces traverse in the same direction.
    pub fn inconsistent_edges(&self) -> &[u32] {
        &self.inconsistent_edges
    }

    /// Whether all interior edges are traversed oppositely by their two faces.
    pub fn is_consistently_oriented(&self) -> bool {
        self.inconsistent_edges.is_empty()
    }

    /// Connected-component label of every face (faces sharing an edge are connected),
    /// numbered in order of each component's first face.
    pub fn face_components(&self) -> &[u32] {
        &self.face_component
    }

    /// Number of edge-connected components.
    pub fn num_components(&self) -> usize {
        self.num_components
    }

    /// Number of vertices used by at least one face.
    pub fn num_referenced_vertices(&self) -> usize {
        (0..self.num_vertices)
            .filter(|&v| self.vertex_face_offsets[v + 1] > self.vertex_face_offsets[v])
            .count()
    }

    /// Euler characteristic V - E + F over referenced vertices.
    pub fn euler_characteristic(&self) -> i64 {
        self.num_referenced_vertices() as i64 - self.edges.len() as i64
            + self.face_edges.len() as i64
    }

    /// Total genus (sum over components) of a closed manifold mesh, from
    /// chi = 2 C - 2 g; `None` when the mesh is open or non-manifold.
    pub fn genus(&self) -> Option<i64> {
        if !self.is_closed() || !self.is_manifold() {
            return None;
        }
        let twice = 2 * self.num_components as i64 - self.euler_characteristic();
        (twice >= 0 && twice % 2 == 0).then_some(twice / 2)
    }
}
