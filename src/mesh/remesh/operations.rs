//! The local operations of one remeshing iteration: split long edges,
//! collapse short ones, flip toward valence 6 and Delaunay, each guarded so
//! faces keep their orientation and features stay where they are.

use super::*;

/// The remeshing state: the mesh, the reference, bounds, counters, scratch.
pub(super) struct Remesher {
    pub(super) m: HalfEdgeMesh,
    pub(super) reference: Reference,
    pub(super) gradation: f64,
    /// Shortest edge the size rule asks for; a feature edge between two
    /// corners that is shorter still is collapsed (see `collapse_allowed`).
    pub(super) min_edge: f64,
    pub(super) stats: RemeshStats,
    pub(super) stack: Vec<u32>,
    pub(super) heap: BinaryHeap<(Reverse<u64>, u32)>,
    /// Vertex budget (live and deleted) and whether splitting hit it.
    pub(super) max_vertices: usize,
    pub(super) exhausted: bool,
}

/// Remeshing iterations that run on the primitives (see `snap_to_primitives`);
/// the ones before work on the input triangles.
pub(super) const SNAPPED_ITERATIONS: usize = 3;

/// How far, in multiples of its own length, a vertex's snap onto a primitive
/// pushes the unmoved vertices around it.
pub(super) const PUSH_REACH: f64 = 3.0;

/// Split above this multiple of the local target (Botsch & Kobbelt).
pub(super) const SPLIT_FACTOR: f64 = 4.0 / 3.0;
/// Collapse below this multiple of the local target (Botsch & Kobbelt).
pub(super) const COLLAPSE_FACTOR: f64 = 4.0 / 5.0;
/// The finishing passes (Delaunay flips, angle improvement) may lengthen an
/// edge up to this multiple of its target, not beyond: a little slack over
/// the split bound buys angle, more would starve the field of vertices.
pub(super) const FINISH_FACTOR: f64 = 1.5;

impl Remesher {
    /// Where `p` lands when a vertex of `kind` / `target` is projected onto
    /// the input, and the edge length the input asks for there.
    pub(super) fn project(&mut self, kind: Kind, target: u32, p: DVec3) -> Option<(DVec3, f64)> {
        let t = target as usize;
        match kind {
            Kind::Smooth => self.reference.patches[t]
                .closest(p, &mut self.stack)
                .map(|(i, q)| {
                    (
                        self.reference.onto_patch(t, p, q),
                        self.reference.patch_size[t][i],
                    )
                }),
            Kind::Curve => self.reference.curves[t]
                .closest(p, &mut self.stack)
                .map(|(i, q)| {
                    (
                        self.reference.onto_curve(t, p, q),
                        self.reference.curve_size[t][i],
                    )
                }),
            Kind::Corner => None,
        }
    }

    /// Moves every vertex of a patch with an exact primitive onto it (curve
    /// vertices onto the intersection of their patches' primitives), all at
    /// once: the vertices sit on the primitive's chords, and moving them all
    /// along the primitive's normals maps the chords onto it without folding
    /// the faces between them. The vertices of the patches next to them
    /// that have no curved primitive are pushed along ([`Self::push_neighbours`]).
    /// Projections snap from then on.
    pub(super) fn snap_to_primitives(&mut self) {
        self.reference.snap = true;
        let old = self.m.pos.clone();
        for v in 0..self.m.pos.len() {
            if self.m.vh[v] == NONE {
                continue;
            }
            let (t, p) = (self.m.target[v] as usize, self.m.pos[v]);
            self.m.pos[v] = match self.m.kind[v] {
                Kind::Smooth => self.reference.onto_patch(t, p, p),
                Kind::Curve => self.reference.onto_curve(t, p, p),
                Kind::Corner => p,
            };
        }
        self.push_neighbours(&old);
    }

    /// Carries the snap's moves (`old`: positions before it) over to the
    /// smooth vertices that did not move, fading out within `PUSH_REACH`
    /// times the move: a rim snapped outward by the chords' sag pushes the
    /// plane's vertices next to it ahead of it, instead of passing them.
    /// Each vertex takes the move of the source that reaches it with the
    /// most left (multi-source Dijkstra on distance / reach), then is
    /// projected onto its patch.
    pub(super) fn push_neighbours(&mut self, old: &[DVec3]) {
        let n = self.m.pos.len();
        let mut key = vec![f64::INFINITY; n];
        let mut source = vec![NONE; n];
        self.heap.clear();
        for v in 0..n {
            if self.m.vh[v] != NONE && self.m.pos[v] != old[v] {
                key[v] = 0.0;
                source[v] = v as u32;
                self.heap.push((Reverse(0f64.to_bits()), v as u32));
            }
        }
        while let Some((Reverse(bits), v)) = self.heap.pop() {
            let k = f64::from_bits(bits);
            if k > key[v as usize] {
                continue;
            }
            let s = source[v as usize] as usize;
            let reach = PUSH_REACH * self.m.pos[s].distance(old[s]);
            for h in self.m.outgoing(v) {
                let w = self.m.to[h as usize] as usize;
                let cand = k + old[v as usize].distance(old[w]) / reach;
                if cand < 1.0 && cand < key[w] {
                    key[w] = cand;
                    source[w] = s as u32;
                    self.heap.push((Reverse(cand.to_bits()), w as u32));
                }
            }
        }
        for v in 0..n {
            let s = source[v];
            if s == NONE || key[v] == 0.0 || self.m.kind[v] != Kind::Smooth {
                continue;
            }
            let s = s as usize;
            let p = old[v] + (self.m.pos[s] - old[s]) * (1.0 - key[v]);
            if let Some((q, raw)) = self.project(Kind::Smooth, self.m.target[v], p)
                && q.is_finite()
            {
                self.m.pos[v] = q;
                self.m.raw[v] = raw;
            }
        }
    }

    /// Local target length of the edge between `a` and `b`.
    #[inline]
    pub(super) fn target(&self, a: u32, b: u32) -> f64 {
        0.5 * (self.m.size[a as usize] + self.m.size[b as usize])
    }

    /// Grades the size field: no vertex asks for more than its neighbour's
    /// size plus `gradation` times their distance (Dijkstra over the edges),
    /// so short edges near small features blend into the target smoothly.
    pub(super) fn grade(&mut self) {
        let m = &mut self.m;
        self.heap.clear();
        for v in 0..m.pos.len() {
            if m.vh[v] != NONE {
                m.size[v] = m.raw[v];
                // Positive floats order like their bit patterns.
                self.heap.push((Reverse(m.size[v].to_bits()), v as u32));
            }
        }
        while let Some((Reverse(bits), v)) = self.heap.pop() {
            let s = f64::from_bits(bits);
            if s > m.size[v as usize] {
                continue;
            }
            let p = m.pos[v as usize];
            let mut h = m.vh[v as usize];
            let start = h;
            for _ in 0..MAX_VALENCE {
                let w = m.to[h as usize];
                let cand = s + self.gradation * p.distance(m.pos[w as usize]);
                if cand < m.size[w as usize] {
                    m.size[w as usize] = cand;
                    self.heap.push((Reverse(cand.to_bits()), w));
                }
                h = m.next[(h ^ 1) as usize];
                if h == start {
                    break;
                }
            }
        }
    }

    /// Splits every edge longer than its split bound at its (projected)
    /// midpoint, longest first, until none is. Longest-first bisection
    /// (Rivara) cuts the needles of raw tessellations across instead of
    /// fanning them out, which creates several times fewer vertices than
    /// splitting in edge order, and later collapses have less to undo.
    pub(super) fn split_long_edges(&mut self) {
        let mut queue: BinaryHeap<(u64, u32)> = BinaryHeap::new();
        for e in 0..self.m.num_edges() {
            if !self.m.edel[e as usize] {
                let len = self.m.edge_length(e);
                if len > SPLIT_FACTOR * self.edge_target(e) {
                    queue.push((len.to_bits(), e));
                }
            }
        }
        while let Some((bits, e)) = queue.pop() {
            let len = self.m.edge_length(e);
            // Entries go stale when a split shortens their edge.
            if self.m.edel[e as usize]
                || len.to_bits() != bits
                || len <= SPLIT_FACTOR * self.edge_target(e)
            {
                continue;
            }
            let h = 2 * e;
            let (a, b) = (self.m.to[(h + 1) as usize], self.m.to[h as usize]);
            let mid = 0.5 * (self.m.pos[a as usize] + self.m.pos[b as usize]);
            let (kind, target) = match self.m.curve[e as usize] {
                NONE => {
                    let f = match self.m.hf[h as usize] {
                        NONE => self.m.hf[(h + 1) as usize],
                        f => f,
                    };
                    (Kind::Smooth, self.m.label[f as usize])
                }
                c => (Kind::Curve, c),
            };
            let fallback = self.target(a, b);
            let (mut p, mut raw) = self.project(kind, target, mid).unwrap_or((mid, fallback));
            // Where the edge is far from its patch (it spans a fold, or a
            // patch thinner than the edge) the projection can land next to an
            // end or off to the side; splitting there would not shorten
            // anything and could repeat forever, so such an edge is split at
            // its midpoint and relaxation projects that later.
            if p.distance(mid) > 0.25 * len {
                (p, raw) = (mid, fallback);
            }
            if self.m.pos.len() >= self.max_vertices {
                self.exhausted = true;
                return;
            }
            let first_new = self.m.num_edges();
            self.m.split(e, p, kind, target, raw);
            self.stats.splits += 1;
            for g in std::iter::once(e).chain(first_new..self.m.num_edges()) {
                let len = self.m.edge_length(g);
                if len > SPLIT_FACTOR * self.edge_target(g) {
                    queue.push((len.to_bits(), g));
                }
            }
        }
    }

    /// Local target length of edge `e`.
    #[inline]
    pub(super) fn edge_target(&self, e: u32) -> f64 {
        let h = (2 * e) as usize;
        self.target(self.m.to[h], self.m.to[h + 1])
    }

    /// Whether moving vertex `v` to `p` keeps every face around it (except
    /// those containing `skip`) facing the same way and not degenerate.
    pub(super) fn move_keeps_faces(&self, v: u32, p: DVec3, skip: u32, min_dot: f64) -> bool {
        let old = self.m.pos[v as usize];
        for h in self.m.outgoing(v) {
            if self.m.is_boundary_h(h) {
                continue;
            }
            let a = self.m.to[h as usize];
            let b = self.m.to[self.m.next[h as usize] as usize];
            if a == skip || b == skip {
                continue;
            }
            let (pa, pb) = (self.m.pos[a as usize], self.m.pos[b as usize]);
            let n_old = cross3(old, pa, pb).normalize_or_zero();
            let n_new = cross3(p, pa, pb);
            let len = n_new.length();
            // Degenerate within rounding of the edge lengths involved.
            let scale = (pa - p).length_squared().max((pb - p).length_squared());
            if len <= 1e-10 * scale || n_old.dot(n_new) <= min_dot * len {
                return false;
            }
        }
        true
    }

    /// Feature rules on top of the link condition for collapsing `h`.
    pub(super) fn collapse_allowed(&self, h: u32) -> bool {
        let v0 = self.m.tail(h);
        let v1 = self.m.to[h as usize];
        let e = h / 2;
        match self.m.kind[v0 as usize] {
            // Two corners joined by a feature edge shorter than any edge the
            // size rule asks for (the end of a merged sliver strip) can only
            // be met by slivers: they become one corner, moving by less than
            // that length.
            Kind::Corner => {
                if !(self.m.is_feature_e(e)
                    && self.m.kind[v1 as usize] == Kind::Corner
                    && self.m.edge_length(e) < self.min_edge)
                {
                    return false;
                }
            }
            // A curve vertex only slides along its curve.
            Kind::Curve => {
                if !self.m.is_feature_e(e) {
                    return false;
                }
            }
            Kind::Smooth => {}
        }
        // Both other edges of an adjacent face feature: collapsing would merge
        // two feature edges (a feature curve of three edges around one face).
        for g in [h, h ^ 1] {
            if self.m.is_boundary_h(g) {
                continue;
            }
            let g1 = self.m.next[g as usize];
            let g2 = self.m.next[g1 as usize];
            if self.m.is_feature_e(g1 / 2) && self.m.is_feature_e(g2 / 2) {
                return false;
            }
        }
        if !self.m.is_collapse_topologically_ok(h) {
            return false;
        }
        let p1 = self.m.pos[v1 as usize];
        if self.m.outgoing(v0).any(|g| {
            let w = self.m.to[g as usize];
            self.m.pos[w as usize].distance(p1) > SPLIT_FACTOR * self.target(v1, w)
        }) {
            return false;
        }
        self.move_keeps_faces(v0, p1, v1, 0.2)
    }

    /// Collapses every edge shorter than its collapse bound whose collapse
    /// is allowed, removing the endpoint of lower valence.
    pub(super) fn collapse_short_edges(&mut self) {
        for _ in 0..16 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] {
                    continue;
                }
                let h01 = 2 * e;
                let h10 = h01 + 1;
                let v0 = self.m.tail(h01);
                let v1 = self.m.to[h01 as usize];
                if self.m.edge_length(e) >= COLLAPSE_FACTOR * self.target(v0, v1) {
                    continue;
                }
                let ok01 = self.collapse_allowed(h01);
                let ok10 = self.collapse_allowed(h10);
                let h = match (ok01, ok10) {
                    (true, true) => {
                        if self.m.valence(v0) < self.m.valence(v1) {
                            h01
                        } else {
                            h10
                        }
                    }
                    (true, false) => h01,
                    (false, true) => h10,
                    (false, false) => continue,
                };
                self.m.collapse(h);
                self.stats.collapses += 1;
                any = true;
            }
            if !any {
                break;
            }
        }
    }

    /// Whether flipping interior smooth edge `e` is allowed geometrically:
    /// no new face inverted or degenerate, and no sharper fold than before
    /// (beyond 60 degrees) on curved patches.
    pub(super) fn flip_geometry_ok(&self, e: u32) -> bool {
        let a0 = 2 * e;
        let b0 = a0 + 1;
        let p = self.m.pos[self.m.to[b0 as usize] as usize];
        let q = self.m.pos[self.m.to[a0 as usize] as usize];
        let c = self.m.pos[self.m.to[self.m.next[a0 as usize] as usize] as usize];
        let d = self.m.pos[self.m.to[self.m.next[b0 as usize] as usize] as usize];
        let na = cross3(p, q, c).normalize_or_zero();
        let nb = cross3(q, p, d).normalize_or_zero();
        let n = (na + nb).normalize_or_zero();
        let n1 = cross3(c, p, d);
        let n2 = cross3(d, q, c);
        let scale = (c - d).length_squared();
        let (l1, l2) = (n1.length(), n2.length());
        if l1 <= 1e-10 * scale || l2 <= 1e-10 * scale {
            return false;
        }
        let (n1, n2) = (n1 / l1, n2 / l2);
        if n1.dot(n) <= 0.1 || n2.dot(n) <= 0.1 {
            return false;
        }
        n1.dot(n2) >= na.dot(nb).min(0.5)
    }

    pub(super) fn flip_allowed(&self, e: u32) -> bool {
        !self.m.is_feature_e(e)
            && self.m.is_flip_topologically_ok(e)
            && {
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let v0 = self.m.to[a0 as usize];
                let v1 = self.m.to[b0 as usize];
                self.m.valence(v0) > 3 && self.m.valence(v1) > 3
            }
            && self.flip_geometry_ok(e)
    }

    /// Flips edges that bring the four vertices' valences closer to ideal.
    pub(super) fn equalize_valences(&mut self) {
        for _ in 0..32 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] || self.m.is_feature_e(e) || self.m.is_boundary_e(e) {
                    continue;
                }
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let vs = [
                    self.m.to[a0 as usize],
                    self.m.to[b0 as usize],
                    self.m.to[self.m.next[a0 as usize] as usize],
                    self.m.to[self.m.next[b0 as usize] as usize],
                ];
                let dev = |v: u32, delta: i64| {
                    let d = self.m.valence(v) as i64 + delta - i64::from(self.m.ideal[v as usize]);
                    d * d
                };
                let before = dev(vs[0], 0) + dev(vs[1], 0) + dev(vs[2], 0) + dev(vs[3], 0);
                let after = dev(vs[0], -1) + dev(vs[1], -1) + dev(vs[2], 1) + dev(vs[3], 1);
                if after < before && self.flip_allowed(e) {
                    self.m.flip(e);
                    self.stats.flips += 1;
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
    }

    /// Delaunay flips on smooth edges: flip where the two opposite angles
    /// sum to more than pi and the flip raises the pair's smallest angle,
    /// which maximises the smallest angle of a planar triangulation.
    pub(super) fn delaunay_flips(&mut self) {
        for _ in 0..32 {
            let mut any = false;
            for e in 0..self.m.num_edges() {
                if self.m.edel[e as usize] || self.m.is_feature_e(e) || self.m.is_boundary_e(e) {
                    continue;
                }
                let a0 = 2 * e;
                let b0 = a0 + 1;
                let p = self.m.pos[self.m.to[b0 as usize] as usize];
                let q = self.m.pos[self.m.to[a0 as usize] as usize];
                let c = self.m.pos[self.m.to[self.m.next[a0 as usize] as usize] as usize];
                let d = self.m.pos[self.m.to[self.m.next[b0 as usize] as usize] as usize];
                let sum = angle_at(c, p, q) + angle_at(d, q, p);
                if sum > std::f64::consts::PI + 1e-9 {
                    // Only when it actually improves the worst angle of the pair,
                    // so curved quads cannot flip back and forth.
                    let before = min_angle(p, q, c).min(min_angle(q, p, d));
                    let after = min_angle(c, p, d).min(min_angle(d, q, c));
                    let (vc, vd) = (
                        self.m.to[self.m.next[a0 as usize] as usize],
                        self.m.to[self.m.next[b0 as usize] as usize],
                    );
                    let short_enough =
                        c.distance(d) <= p.distance(q).max(FINISH_FACTOR * self.target(vc, vd));
                    if after > before && short_enough && self.flip_allowed(e) {
                        self.m.flip(e);
                        self.stats.flips += 1;
                        any = true;
                    }
                }
            }
            if !any {
                break;
            }
        }
    }
}
