//! The mutable half-edge mesh the remesher works on: halfedges come in pairs
//! (`h`, `h ^ 1`, edge `h / 2`), deleted elements are flagged and compacted
//! once at the end, and all per-element data lives in flat vectors, so one
//! operation (split, collapse, flip) costs no allocation.

use super::*;

/// Classification of a vertex, fixed at creation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    /// Inside a patch: moves in its tangent plane, projected onto its patch.
    Smooth,
    /// On a feature curve: slides along it, projected onto that curve.
    Curve,
    /// Fixed.
    Corner,
}

/// The half-edge mesh being remeshed.
pub(super) struct HalfEdgeMesh {
    pub(super) pos: Vec<DVec3>,
    /// One outgoing halfedge (a boundary one if the vertex is on the boundary), NONE once deleted.
    pub(super) vh: Vec<u32>,
    pub(super) kind: Vec<Kind>,
    /// Smooth: dense patch label; Curve: curve id; Corner: unused.
    pub(super) target: Vec<u32>,
    /// Ideal valence (6 inside, 4 on the boundary, from the angle sum at corners).
    pub(super) ideal: Vec<u8>,
    /// Edge length the input asks for at the vertex (curvature bounds).
    pub(super) raw: Vec<f64>,
    /// `raw` after grading: the local target edge length.
    pub(super) size: Vec<f64>,
    pub(super) to: Vec<u32>,
    pub(super) next: Vec<u32>,
    pub(super) prev: Vec<u32>,
    /// Face of a halfedge, NONE for a boundary halfedge.
    pub(super) hf: Vec<u32>,
    /// Curve id of a feature edge, NONE for a smooth edge.
    pub(super) curve: Vec<u32>,
    pub(super) edel: Vec<bool>,
    pub(super) fh: Vec<u32>,
    pub(super) label: Vec<u32>,
    pub(super) fdel: Vec<bool>,
}

/// Outgoing halfedges of a vertex, rotating with `next(opposite(h))`.
pub(super) struct Outgoing<'a> {
    pub(super) m: &'a HalfEdgeMesh,
    pub(super) start: u32,
    pub(super) cur: u32,
    pub(super) left: usize,
}

impl Iterator for Outgoing<'_> {
    type Item = u32;
    #[inline]
    fn next(&mut self) -> Option<u32> {
        if self.left == 0 || self.cur == NONE {
            return None;
        }
        let h = self.cur;
        let n = self.m.next[(h ^ 1) as usize];
        self.cur = if n == self.start { NONE } else { n };
        self.left -= 1;
        Some(h)
    }
}

/// Twice the signed area vector of a triangle.
#[inline]
pub(super) fn cross3(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a)
}

/// Angle at `a` in triangle (a, b, c), radians (0 for a degenerate corner).
#[inline]
pub(super) fn angle_at(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (u, v) = (b - a, c - a);
    u.cross(v).length().atan2(u.dot(v))
}

/// Smallest angle of triangle (a, b, c), radians.
#[inline]
pub(super) fn min_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    angle_at(a, b, c)
        .min(angle_at(b, c, a))
        .min(angle_at(c, a, b))
}

impl HalfEdgeMesh {
    #[inline]
    pub(super) fn tail(&self, h: u32) -> u32 {
        self.to[(h ^ 1) as usize]
    }

    #[inline]
    pub(super) fn is_boundary_h(&self, h: u32) -> bool {
        self.hf[h as usize] == NONE
    }

    #[inline]
    pub(super) fn is_boundary_e(&self, e: u32) -> bool {
        self.hf[(2 * e) as usize] == NONE || self.hf[(2 * e + 1) as usize] == NONE
    }

    #[inline]
    pub(super) fn is_boundary_v(&self, v: u32) -> bool {
        let h = self.vh[v as usize];
        h != NONE && self.hf[h as usize] == NONE
    }

    #[inline]
    pub(super) fn is_feature_e(&self, e: u32) -> bool {
        self.curve[e as usize] != NONE
    }

    #[inline]
    pub(super) fn outgoing(&self, v: u32) -> Outgoing<'_> {
        let start = self.vh[v as usize];
        Outgoing {
            m: self,
            start,
            cur: start,
            left: MAX_VALENCE,
        }
    }

    pub(super) fn valence(&self, v: u32) -> usize {
        self.outgoing(v).count()
    }

    pub(super) fn find_halfedge(&self, a: u32, b: u32) -> Option<u32> {
        self.outgoing(a).find(|&h| self.to[h as usize] == b)
    }

    #[inline]
    pub(super) fn set_next(&mut self, h: u32, n: u32) {
        self.next[h as usize] = n;
        self.prev[n as usize] = h;
    }

    /// Makes the vertex's stored halfedge a boundary one when it has any, which
    /// keeps `is_boundary_v` O(1).
    pub(super) fn adjust_outgoing(&mut self, v: u32) {
        if self.vh[v as usize] == NONE {
            return;
        }
        if let Some(h) = self.outgoing(v).find(|&h| self.is_boundary_h(h)) {
            self.vh[v as usize] = h;
        }
    }

    pub(super) fn new_edge(&mut self, a: u32, b: u32, curve: u32) -> u32 {
        let h = self.to.len() as u32;
        self.to.extend_from_slice(&[b, a]);
        self.next.extend_from_slice(&[NONE, NONE]);
        self.prev.extend_from_slice(&[NONE, NONE]);
        self.hf.extend_from_slice(&[NONE, NONE]);
        self.curve.push(curve);
        self.edel.push(false);
        h
    }

    pub(super) fn new_face(&mut self, label: u32) -> u32 {
        self.fh.push(NONE);
        self.label.push(label);
        self.fdel.push(false);
        (self.fh.len() - 1) as u32
    }

    pub(super) fn new_vertex(
        &mut self,
        p: DVec3,
        kind: Kind,
        target: u32,
        ideal: u8,
        raw: f64,
    ) -> u32 {
        self.pos.push(p);
        self.vh.push(NONE);
        self.kind.push(kind);
        self.target.push(target);
        self.ideal.push(ideal);
        self.raw.push(raw);
        self.size.push(raw);
        (self.pos.len() - 1) as u32
    }

    /// Builds the structure from a manifold, consistently oriented face list.
    pub(super) fn build(mesh: &TriMesh, topo: &Topology) -> Result<Self, RemeshError> {
        let nv = mesh.positions.len();
        let ne = topo.num_edges();
        let mut m = HalfEdgeMesh {
            pos: mesh.positions.clone(),
            vh: vec![NONE; nv],
            kind: vec![Kind::Smooth; nv],
            target: vec![0; nv],
            ideal: vec![6; nv],
            raw: vec![0.0; nv],
            size: vec![0.0; nv],
            to: Vec::with_capacity(2 * ne),
            next: vec![NONE; 2 * ne],
            prev: vec![NONE; 2 * ne],
            hf: vec![NONE; 2 * ne],
            curve: vec![NONE; ne],
            edel: vec![false; ne],
            fh: Vec::with_capacity(mesh.faces.len()),
            label: vec![0; mesh.faces.len()],
            fdel: vec![false; mesh.faces.len()],
        };
        for &[a, b] in topo.edges() {
            m.to.extend_from_slice(&[b, a]);
        }
        for (f, tri) in mesh.faces.iter().enumerate() {
            let edges = topo.face_edges(f);
            let mut hs = [0u32; 3];
            for i in 0..3 {
                let e = edges[i];
                let from = tri[i];
                let h = if topo.edge(e as usize)[0] == from {
                    2 * e
                } else {
                    2 * e + 1
                };
                if m.hf[h as usize] != NONE {
                    return Err(RemeshError::InconsistentOrientation(
                        topo.inconsistent_edges().len().max(1),
                    ));
                }
                m.hf[h as usize] = f as u32;
                hs[i] = h;
                m.vh[from as usize] = h;
            }
            for i in 0..3 {
                m.set_next(hs[i], hs[(i + 1) % 3]);
            }
            m.fh.push(hs[0]);
        }
        // Boundary halfedges: the one leaving the end of a boundary halfedge is
        // the next one along the boundary loop; a vertex with two of them
        // joins two fans and cannot be represented.
        let mut bnd_out = vec![NONE; nv];
        let mut bad_vertices = 0usize;
        for h in 0..(2 * ne) as u32 {
            if m.hf[h as usize] == NONE {
                let v = m.tail(h) as usize;
                if bnd_out[v] != NONE {
                    bad_vertices += 1;
                }
                bnd_out[v] = h;
            }
        }
        if bad_vertices > 0 {
            return Err(RemeshError::NonManifoldVertices(bad_vertices));
        }
        for h in 0..(2 * ne) as u32 {
            if m.hf[h as usize] == NONE {
                let w = m.to[h as usize] as usize;
                let n = bnd_out[w];
                if n == NONE {
                    return Err(RemeshError::NonManifoldVertices(1));
                }
                m.set_next(h, n);
                let v = m.tail(h) as usize;
                m.vh[v] = h;
            }
        }
        // A vertex whose rotation does not reach all its edges joins fans
        // that touch only there (e.g. two cones tip to tip).
        let bad = (0..nv as u32)
            .filter(|&v| {
                m.vh[v as usize] != NONE && m.valence(v) != topo.vertex_neighbors(v as usize).len()
            })
            .count();
        if bad > 0 {
            return Err(RemeshError::NonManifoldVertices(bad));
        }
        Ok(m)
    }

    pub(super) fn num_edges(&self) -> u32 {
        (self.to.len() / 2) as u32
    }

    #[inline]
    pub(super) fn edge_length(&self, e: u32) -> f64 {
        let h = 2 * e;
        self.pos[self.to[h as usize] as usize]
            .distance(self.pos[self.to[(h + 1) as usize] as usize])
    }

    /// Area-weighted vertex normal (unit; zero if all faces are degenerate).
    pub(super) fn vertex_normal(&self, v: u32) -> DVec3 {
        let p = self.pos[v as usize];
        let mut n = DVec3::ZERO;
        for h in self.outgoing(v) {
            if self.hf[h as usize] != NONE {
                let a = self.pos[self.to[h as usize] as usize];
                let b = self.pos[self.to[self.next[h as usize] as usize] as usize];
                n += cross3(p, a, b);
            }
        }
        n.normalize_or_zero()
    }

    /// Splits edge `e` at `p`, the new vertex having `kind` / `target`
    /// (pmp-library's `SurfaceMesh::split(Edge, Vertex)` for triangles).
    pub(super) fn split(&mut self, e: u32, p: DVec3, kind: Kind, target: u32, raw: f64) -> u32 {
        let ideal = if self.is_boundary_e(e) { 4 } else { 6 };
        let h0 = 2 * e;
        let o0 = h0 + 1;
        let v2 = self.to[o0 as usize];
        let mean = 0.5 * (self.size[v2 as usize] + self.size[self.to[h0 as usize] as usize]);
        let v = self.new_vertex(p, kind, target, ideal, raw);
        self.size[v as usize] = raw.min(mean);
        let e1 = self.new_edge(v, v2, self.curve[e as usize]);
        let t1 = e1 + 1;
        let f0 = self.hf[h0 as usize];
        let f3 = self.hf[o0 as usize];
        self.vh[v as usize] = h0;
        self.to[o0 as usize] = v;

        if f0 != NONE {
            let h1 = self.next[h0 as usize];
            let h2 = self.next[h1 as usize];
            let v1 = self.to[h1 as usize];
            let e0 = self.new_edge(v, v1, NONE);
            let t0 = e0 + 1;
            let f1 = self.new_face(self.label[f0 as usize]);
            self.fh[f0 as usize] = h0;
            self.fh[f1 as usize] = h2;
            self.hf[h1 as usize] = f0;
            self.hf[t0 as usize] = f0;
            self.hf[h0 as usize] = f0;
            self.hf[h2 as usize] = f1;
            self.hf[t1 as usize] = f1;
            self.hf[e0 as usize] = f1;
            self.set_next(h0, h1);
            self.set_next(h1, t0);
            self.set_next(t0, h0);
            self.set_next(e0, h2);
            self.set_next(h2, t1);
            self.set_next(t1, e0);
        } else {
            let p0 = self.prev[h0 as usize];
            self.set_next(p0, t1);
            self.set_next(t1, h0);
        }

        if f3 != NONE {
            let o1 = self.next[o0 as usize];
            let o2 = self.next[o1 as usize];
            let v3 = self.to[o1 as usize];
            let e2 = self.new_edge(v, v3, NONE);
            let t2 = e2 + 1;
            let f2 = self.new_face(self.label[f3 as usize]);
            self.fh[f2 as usize] = o1;
            self.fh[f3 as usize] = o0;
            self.hf[o1 as usize] = f2;
            self.hf[t2 as usize] = f2;
            self.hf[e1 as usize] = f2;
            self.hf[o2 as usize] = f3;
            self.hf[o0 as usize] = f3;
            self.hf[e2 as usize] = f3;
            self.set_next(e1, o1);
            self.set_next(o1, t2);
            self.set_next(t2, e1);
            self.set_next(o0, e2);
            self.set_next(e2, o2);
            self.set_next(o2, o0);
        } else {
            let n0 = self.next[o0 as usize];
            self.set_next(e1, n0);
            self.set_next(o0, e1);
            self.vh[v as usize] = e1;
        }

        if self.vh[v2 as usize] == h0 {
            self.vh[v2 as usize] = t1;
        }
        v
    }

    /// pmp-library's link condition: collapsing `h` (its start into its end)
    /// keeps the mesh a manifold of the same topology.
    pub(super) fn is_collapse_topologically_ok(&self, h: u32) -> bool {
        let o = h ^ 1;
        let v0 = self.to[o as usize];
        let v1 = self.to[h as usize];
        let mut vl = NONE;
        let mut vr = NONE;
        if !self.is_boundary_h(h) {
            let h1 = self.next[h as usize];
            let h2 = self.next[h1 as usize];
            vl = self.to[h1 as usize];
            if self.is_boundary_h(h1 ^ 1) && self.is_boundary_h(h2 ^ 1) {
                return false;
            }
            // A valence-3 neighbour would be left with two edges.
            if self.valence(vl) <= 3 {
                return false;
            }
        }
        if !self.is_boundary_h(o) {
            let o1 = self.next[o as usize];
            let o2 = self.next[o1 as usize];
            vr = self.to[o1 as usize];
            if self.is_boundary_h(o1 ^ 1) && self.is_boundary_h(o2 ^ 1) {
                return false;
            }
            if self.valence(vr) <= 3 {
                return false;
            }
        }
        if vl == vr {
            return false;
        }
        if self.is_boundary_v(v0)
            && self.is_boundary_v(v1)
            && !self.is_boundary_h(h)
            && !self.is_boundary_h(o)
        {
            return false;
        }
        for g in self.outgoing(v0) {
            let w = self.to[g as usize];
            if w != v1 && w != vl && w != vr && self.find_halfedge(w, v1).is_some() {
                return false;
            }
        }
        true
    }

    /// Collapses `h`: its start vertex is removed, its end vertex stays where
    /// it is (pmp-library's `collapse`). A feature flag on a removed edge moves
    /// to the edge it merges with, so no feature edge is lost.
    pub(super) fn collapse(&mut self, h: u32) {
        let h0 = h;
        let h1 = self.prev[h0 as usize];
        let o0 = h0 ^ 1;
        let o1 = self.next[o0 as usize];
        self.remove_edge(h0);
        if self.next[self.next[h1 as usize] as usize] == h1 {
            self.remove_loop(h1);
        }
        if self.next[self.next[o1 as usize] as usize] == o1 {
            self.remove_loop(o1);
        }
    }

    pub(super) fn remove_edge(&mut self, h: u32) {
        let hn = self.next[h as usize];
        let hp = self.prev[h as usize];
        let o = h ^ 1;
        let on = self.next[o as usize];
        let op = self.prev[o as usize];
        let fh = self.hf[h as usize];
        let fo = self.hf[o as usize];
        let vh = self.to[h as usize];
        let vo = self.to[o as usize];
        // Every halfedge arriving at `vo` now arrives at `vh`.
        let mut g = self.vh[vo as usize];
        let start = g;
        for _ in 0..MAX_VALENCE {
            self.to[(g ^ 1) as usize] = vh;
            g = self.next[(g ^ 1) as usize];
            if g == start {
                break;
            }
        }
        self.set_next(hp, hn);
        self.set_next(op, on);
        if fh != NONE {
            self.fh[fh as usize] = hn;
        }
        if fo != NONE {
            self.fh[fo as usize] = on;
        }
        if self.vh[vh as usize] == o {
            self.vh[vh as usize] = hn;
        }
        self.adjust_outgoing(vh);
        self.vh[vo as usize] = NONE;
        self.edel[(h / 2) as usize] = true;
    }

    pub(super) fn remove_loop(&mut self, h: u32) {
        let h0 = h;
        let h1 = self.next[h0 as usize];
        let o0 = h0 ^ 1;
        let o1 = h1 ^ 1;
        let v0 = self.to[h0 as usize];
        let v1 = self.to[h1 as usize];
        let fh = self.hf[h0 as usize];
        let fo = self.hf[o0 as usize];
        let (e_removed, e_kept) = ((h0 / 2) as usize, (h1 / 2) as usize);
        if self.curve[e_kept] == NONE {
            self.curve[e_kept] = self.curve[e_removed];
        }
        let on = self.next[o0 as usize];
        let op = self.prev[o0 as usize];
        self.set_next(h1, on);
        self.set_next(op, h1);
        self.hf[h1 as usize] = fo;
        self.vh[v0 as usize] = h1;
        self.adjust_outgoing(v0);
        self.vh[v1 as usize] = o1;
        self.adjust_outgoing(v1);
        if fo != NONE && self.fh[fo as usize] == o0 {
            self.fh[fo as usize] = h1;
        }
        if fh != NONE {
            self.fdel[fh as usize] = true;
        }
        self.edel[e_removed] = true;
    }

    /// pmp-library's flip test: interior edge whose flipped diagonal is new.
    pub(super) fn is_flip_topologically_ok(&self, e: u32) -> bool {
        if self.is_boundary_e(e) {
            return false;
        }
        let h0 = 2 * e;
        let h1 = h0 + 1;
        let v0 = self.to[self.next[h0 as usize] as usize];
        let v1 = self.to[self.next[h1 as usize] as usize];
        v0 != v1 && self.find_halfedge(v0, v1).is_none()
    }

    pub(super) fn flip(&mut self, e: u32) {
        let a0 = 2 * e;
        let b0 = a0 + 1;
        let a1 = self.next[a0 as usize];
        let a2 = self.next[a1 as usize];
        let b1 = self.next[b0 as usize];
        let b2 = self.next[b1 as usize];
        let va0 = self.to[a0 as usize];
        let va1 = self.to[a1 as usize];
        let vb0 = self.to[b0 as usize];
        let vb1 = self.to[b1 as usize];
        let fa = self.hf[a0 as usize];
        let fb = self.hf[b0 as usize];
        self.to[a0 as usize] = va1;
        self.to[b0 as usize] = vb1;
        self.set_next(a0, a2);
        self.set_next(a2, b1);
        self.set_next(b1, a0);
        self.set_next(b0, b2);
        self.set_next(b2, a1);
        self.set_next(a1, b0);
        self.hf[a1 as usize] = fb;
        self.hf[b1 as usize] = fa;
        self.fh[fa as usize] = a0;
        self.fh[fb as usize] = b0;
        if self.vh[va0 as usize] == b0 {
            self.vh[va0 as usize] = a1;
        }
        if self.vh[vb0 as usize] == a0 {
            self.vh[vb0 as usize] = b1;
        }
    }

    /// Drops deleted elements and renumbers the rest (order kept), so
    /// later sweeps do not walk the debris of the first iteration, which on
    /// raw input deletes most of what it creates.
    // In-place compaction reads slot `v` and writes slot `n <= v` of the same
    // vectors, which index loops say more plainly than iterators.
    #[allow(clippy::needless_range_loop)]
    pub(super) fn compact(&mut self) {
        let mut vmap = vec![NONE; self.pos.len()];
        let mut nv = 0usize;
        for v in 0..self.pos.len() {
            if self.vh[v] != NONE {
                vmap[v] = nv as u32;
                self.pos[nv] = self.pos[v];
                self.vh[nv] = self.vh[v];
                self.kind[nv] = self.kind[v];
                self.target[nv] = self.target[v];
                self.ideal[nv] = self.ideal[v];
                self.raw[nv] = self.raw[v];
                self.size[nv] = self.size[v];
                nv += 1;
            }
        }
        let mut fmap = vec![NONE; self.fh.len()];
        let mut nf = 0usize;
        for f in 0..self.fh.len() {
            if !self.fdel[f] {
                fmap[f] = nf as u32;
                self.fh[nf] = self.fh[f];
                self.label[nf] = self.label[f];
                nf += 1;
            }
        }
        let ne_old = self.edel.len();
        let mut emap = vec![NONE; ne_old];
        let mut ne = 0usize;
        for (slot, &deleted) in emap.iter_mut().zip(&self.edel) {
            if !deleted {
                *slot = ne as u32;
                ne += 1;
            }
        }
        let hmap = |h: u32| -> u32 {
            if h == NONE {
                NONE
            } else {
                2 * emap[(h / 2) as usize] + (h & 1)
            }
        };
        for e in 0..ne_old {
            let n = emap[e];
            if n == NONE {
                continue;
            }
            for side in 0..2u32 {
                let (old, new) = ((2 * e as u32 + side) as usize, (2 * n + side) as usize);
                self.to[new] = vmap[self.to[old] as usize];
                self.next[new] = hmap(self.next[old]);
                self.prev[new] = hmap(self.prev[old]);
                self.hf[new] = match self.hf[old] {
                    NONE => NONE,
                    f => fmap[f as usize],
                };
            }
            self.curve[n as usize] = self.curve[e];
        }
        for v in 0..nv {
            self.vh[v] = hmap(self.vh[v]);
        }
        for f in 0..nf {
            self.fh[f] = hmap(self.fh[f]);
        }
        self.vh.truncate(nv);
        self.pos.truncate(nv);
        self.kind.truncate(nv);
        self.target.truncate(nv);
        self.ideal.truncate(nv);
        self.raw.truncate(nv);
        self.size.truncate(nv);
        self.fh.truncate(nf);
        self.label.truncate(nf);
        self.fdel.clear();
        self.fdel.resize(nf, false);
        self.to.truncate(2 * ne);
        self.next.truncate(2 * ne);
        self.prev.truncate(2 * ne);
        self.hf.truncate(2 * ne);
        self.curve.truncate(ne);
        self.edel.clear();
        self.edel.resize(ne, false);
    }

    /// Live faces as vertex triples with their labels, vertices renumbered.
    pub(super) fn to_faces(&self) -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<u32>) {
        let mut index = vec![NONE; self.pos.len()];
        let mut positions = Vec::new();
        for (v, &h) in self.vh.iter().enumerate() {
            if h != NONE {
                index[v] = positions.len() as u32;
                positions.push(self.pos[v]);
            }
        }
        let mut faces = Vec::new();
        let mut labels = Vec::new();
        for (f, &h) in self.fh.iter().enumerate() {
            if self.fdel[f] {
                continue;
            }
            let h1 = self.next[h as usize];
            let h2 = self.next[h1 as usize];
            faces.push([
                index[self.to[h2 as usize] as usize],
                index[self.to[h as usize] as usize],
                index[self.to[h1 as usize] as usize],
            ]);
            labels.push(self.label[f]);
        }
        (positions, faces, labels)
    }
}
