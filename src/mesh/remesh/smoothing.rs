//! Tangential relaxation of the remeshed vertices and the finishing pass
//! that raises the smallest angles, each move projected back onto the input.

use super::*;

impl Remesher {
    /// Whether `v` at `p` keeps its edges within the finishing bound (or no
    /// longer than they are now).
    pub(super) fn edges_short_enough(&self, v: u32, p: DVec3) -> bool {
        let old = self.m.pos[v as usize];
        self.m.outgoing(v).all(|h| {
            let w = self.m.to[h as usize];
            let pw = self.m.pos[w as usize];
            p.distance(pw) <= old.distance(pw).max(FINISH_FACTOR * self.target(v, w))
        })
    }

    /// The smallest angle of the faces around `v` if `v` were at `p`.
    pub(super) fn ring_min_angle(&self, v: u32, p: DVec3) -> f64 {
        let mut worst = std::f64::consts::PI;
        for h in self.m.outgoing(v) {
            if self.m.is_boundary_h(h) {
                continue;
            }
            let a = self.m.pos[self.m.to[h as usize] as usize];
            let b = self.m.pos[self.m.to[self.m.next[h as usize] as usize] as usize];
            worst = worst.min(min_angle(p, a, b));
        }
        worst
    }

    /// Where relaxation would move `v` (before projection), or `None` when it stays.
    pub(super) fn relaxed_position(&self, v: u32) -> Option<DVec3> {
        let p = self.m.pos[v as usize];
        match self.m.kind[v as usize] {
            Kind::Corner => None,
            Kind::Smooth => {
                let (mut c, mut n) = (DVec3::ZERO, 0usize);
                for h in self.m.outgoing(v) {
                    c += self.m.pos[self.m.to[h as usize] as usize];
                    n += 1;
                }
                if n == 0 || self.m.is_boundary_v(v) {
                    return None;
                }
                let u = c / n as f64 - p;
                let normal = self.m.vertex_normal(v);
                Some(p + (u - normal * normal.dot(u)))
            }
            Kind::Curve => {
                let ([w0, w1], k) = self.curve_neighbours(v);
                if k != 2 {
                    return None;
                }
                let (e0, e1) = (self.m.pos[w0 as usize], self.m.pos[w1 as usize]);
                let t = ((e0 - p).normalize_or_zero() - (e1 - p).normalize_or_zero())
                    .normalize_or_zero();
                // Toward the point that splits the chord in the ratio of the
                // neighbours' targets, i.e. equal edges in target units.
                let (s0, s1) = (self.m.size[w0 as usize], self.m.size[w1 as usize]);
                let u = (e0 * s1 + e1 * s0) / (s0 + s1) - p;
                Some(p + t * t.dot(u))
            }
        }
    }

    /// The far ends of the feature edges at `v` (the first two) and their count.
    pub(super) fn curve_neighbours(&self, v: u32) -> ([u32; 2], usize) {
        let mut ends = [NONE; 2];
        let mut k = 0;
        for h in self.m.outgoing(v) {
            if self.m.is_feature_e(h / 2) {
                if k < 2 {
                    ends[k] = self.m.to[h as usize];
                }
                k += 1;
            }
        }
        (ends, k)
    }

    /// Moves `v` to the projection of `p` when that folds no face; returns
    /// whether it moved.
    pub(super) fn try_move(&mut self, v: u32, p: DVec3) -> bool {
        let kind = self.m.kind[v as usize];
        let target = self.m.target[v as usize];
        let Some((q, raw)) = self.project(kind, target, p) else {
            return false;
        };
        if q.is_finite() && self.move_keeps_faces(v, q, NONE, 0.0) {
            self.m.pos[v as usize] = q;
            self.m.raw[v as usize] = raw;
            true
        } else {
            false
        }
    }

    /// Tangential relaxation sweeps: smooth vertices move toward the centroid
    /// of their neighbours within their tangent plane, curve vertices toward
    /// the midpoint of their two curve neighbours along the curve; each is
    /// projected back onto the input and kept only if no face folds.
    pub(super) fn relax(&mut self, steps: usize) {
        for _ in 0..steps {
            for v in 0..self.m.pos.len() as u32 {
                if self.m.vh[v as usize] == NONE {
                    continue;
                }
                if let Some(p) = self.relaxed_position(v) {
                    self.try_move(v, p);
                }
            }
        }
    }

    /// Raises the smallest angles left: every vertex of a face below
    /// `threshold` (radians) tries the relaxed position and a pattern search
    /// of tangential steps (along its curve, for curve vertices), projected
    /// back onto the input, and keeps whichever raises the smallest angle
    /// of its faces the most. Returns the number of moves.
    pub(super) fn improve_angles(&mut self, threshold: f64) -> usize {
        let mut moves = 0;
        for v in 0..self.m.pos.len() as u32 {
            if self.m.vh[v as usize] == NONE || self.m.kind[v as usize] == Kind::Corner {
                continue;
            }
            let p = self.m.pos[v as usize];
            let mut best = self.ring_min_angle(v, p);
            if best >= threshold {
                continue;
            }
            let mut scale = 0.0;
            let mut n = 0;
            for h in self.m.outgoing(v) {
                scale += p.distance(self.m.pos[self.m.to[h as usize] as usize]);
                n += 1;
            }
            if n == 0 {
                continue;
            }
            scale /= n as f64;
            // Search directions: the curve tangent, or a tangent-plane basis.
            let mut dirs = [DVec3::ZERO; 8];
            let nd = match self.m.kind[v as usize] {
                Kind::Curve => {
                    let ([w0, w1], k) = self.curve_neighbours(v);
                    if k != 2 {
                        continue;
                    }
                    let t = (self.m.pos[w0 as usize] - self.m.pos[w1 as usize]).normalize_or_zero();
                    dirs[0] = t;
                    dirs[1] = -t;
                    2
                }
                _ => {
                    let normal = self.m.vertex_normal(v);
                    let (t1, t2) = normal.any_orthonormal_pair();
                    let s = std::f64::consts::FRAC_1_SQRT_2;
                    dirs = [
                        t1,
                        -t1,
                        t2,
                        -t2,
                        (t1 + t2) * s,
                        -(t1 + t2) * s,
                        (t1 - t2) * s,
                        -(t1 - t2) * s,
                    ];
                    8
                }
            };
            let mut improved = false;
            if let Some(r) = self.relaxed_position(v)
                && let Some((q, raw)) =
                    self.project(self.m.kind[v as usize], self.m.target[v as usize], r)
            {
                let a = self.ring_min_angle(v, q);
                if a > best
                    && self.edges_short_enough(v, q)
                    && self.move_keeps_faces(v, q, NONE, 0.0)
                {
                    self.m.pos[v as usize] = q;
                    self.m.raw[v as usize] = raw;
                    best = a;
                    improved = true;
                }
            }
            let mut step = 0.2 * scale;
            for _ in 0..5 {
                let cur = self.m.pos[v as usize];
                let mut pick: Option<(DVec3, f64, f64)> = None;
                for d in &dirs[..nd] {
                    let kind = self.m.kind[v as usize];
                    let target = self.m.target[v as usize];
                    let Some((q, raw)) = self.project(kind, target, cur + *d * step) else {
                        continue;
                    };
                    let a = self.ring_min_angle(v, q);
                    if a > pick.map_or(best, |x| x.1)
                        && self.edges_short_enough(v, q)
                        && self.move_keeps_faces(v, q, NONE, 0.0)
                    {
                        pick = Some((q, a, raw));
                    }
                }
                match pick {
                    Some((q, a, raw)) => {
                        self.m.pos[v as usize] = q;
                        self.m.raw[v as usize] = raw;
                        best = a;
                        improved = true;
                    }
                    None => step *= 0.5,
                }
            }
            moves += usize::from(improved);
        }
        moves
    }
}
