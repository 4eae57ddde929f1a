//! Removing the self-intersections and flipped faces an offset step created
//! (ours: the paper only penalises intersections through the field and admits
//! shallow ones remain, Sec. VII).
//!
//! After a step, the face pairs that intersect (exact predicates, BVH) and were
//! not allowed at the step's start are found, and so are the faces whose normal
//! now points against the input's normal of the same face but did not at the
//! step's start (a thin strip between feature lines that an inward offset
//! squeezes turns its needles over; on fandisk at -2% 34 faces did). The
//! vertices of those faces and
//! their one-ring then take only part of the step, `x = b + t (x_new - b)`,
//! with `t` halved each round while the held region grows by a ring.
//!
//! The base `b` is first `x_k + c`, where the carry `c` continues the free
//! vertices' moves smoothly into the held region: a region held only at its
//! start stays behind its surroundings step after step (the nut's chamfer
//! tips at -2% stood as fins at their input place). Where that still
//! offends, the offending part moves by one translation per connected piece
//! (its mean carry: a translation turns no face over and makes no pair
//! inside the piece), and where even that offends, `b = x_k`. Why this and
//! not a barrier term: the step-start mesh `x_k` has no new intersections (by
//! induction from the input), so holding at `x_k` always ends clean. Where
//! the rounds' one ring each is not enough (a front deeper than they reach:
//! the free vertices overrun the held ones), ever wider neighbourhoods of what
//! still offends are held at `x_k` (2, 4, 8, ... rings); only when even that
//! fails is the whole step given back, and the next step moves the region
//! again with a field that now sees its neighbours. Everything else
//! keeps its full step, so the shape terms' result stands wherever nothing
//! collided.

use crate::mesh::{Topology, TriMesh};
use crate::metrics::{MetricsError, flipped_faces, self_intersections};
use glam::DVec3;
use serde::Serialize;
use std::collections::{HashMap, HashSet};

/// The untangle guard after each step (the guard stage).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct GuardOptions {
    /// After each step, shorten the step around any new self-intersection until
    /// none is left (ours, `untangle.rs`). Default true. With it off the solve does not check
    /// intersections either.
    pub untangle: bool,
}

impl Default for GuardOptions {
    fn default() -> Self {
        Self { untangle: true }
    }
}

/// Tuning of [`untangle`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UntangleOptions {
    /// Rounds of halving before the held region falls back to its start
    /// positions outright. Default 6 (the step shrinks to 1/64 first).
    pub max_rounds: usize,
    /// Factor applied to the held vertices' share of the step each round. Default 0.5.
    pub shrink: f64,
    /// Gauss-Seidel sweeps of the move that carries a held region along with
    /// its surroundings (see [`untangle`]); 0 holds it at its start only.
    /// Default 100.
    pub carry_sweeps: usize,
    /// Most rings of the widened hold that comes before giving the whole step
    /// back (2, 4, 8, ... up to this; see [`untangle`]); 0 turns it off.
    /// Default 256. The offset engine turns it on only for a step it can no
    /// longer split, since a step given back whole is retried as two half
    /// steps, while a held region loses its step for good.
    pub max_widened_rings: usize,
}

impl Default for UntangleOptions {
    fn default() -> Self {
        Self {
            max_rounds: 6,
            shrink: 0.5,
            carry_sweeps: 100,
            max_widened_rings: 256,
        }
    }
}

/// What [`untangle`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct UntangleReport {
    /// New intersecting face pairs the step produced (before any repair).
    pub new_pairs: usize,
    /// Faces the step turned over against the input's normal (before any repair).
    pub new_flipped: usize,
    /// Rounds of shrinking run (0 when the step was clean).
    pub rounds: usize,
    /// Vertices whose step was shortened.
    pub held_vertices: usize,
    /// Smallest share of its step a vertex kept (1 when nothing was held).
    pub min_share: f64,
    /// New pairs left at the end (0 unless the step start itself had them).
    pub remaining_pairs: usize,
    /// Newly flipped faces left at the end (0 unless the step start itself had them).
    pub remaining_flipped: usize,
    /// No partial hold cleared the new pairs: the whole step was given back.
    pub step_given_back: bool,
    /// Held vertices carried along with their surroundings at the end
    /// (the others of `held_vertices` kept part of their step from its start).
    pub carried_vertices: usize,
    /// Rings around what still offended that were held at their start after
    /// the rounds, before the step would have been given back whole (0: not
    /// needed).
    pub widened_rings: usize,
}

/// Which intersecting face pairs and flipped faces are not the step's fault.
#[derive(Clone, Debug, Default)]
pub struct AllowedPairs {
    /// The input, against whose face normals a face counts as flipped (the
    /// metric's definition, [`flipped_faces`]); `None`: flips are not checked.
    reference: Option<TriMesh>,
    /// Faces flipped against `reference` at the step start.
    flipped: HashSet<u32>,
    /// Face pairs (sorted, smaller id first) that intersected at the step
    /// start, and whether they crossed there.
    faces: HashMap<[u32; 2], bool>,
    /// Component pairs (sorted) that crossed in the input: an assembly's
    /// interpenetrating parts may keep crossing wherever their faces move.
    crossing_components: HashSet<[u32; 2]>,
    /// Component pairs that only touched in the input (parts resting on
    /// each other): they may touch anywhere, but not cross (paper VI-C,
    /// Fig. 12: touching parts offset as a whole stay separate).
    touching_components: HashSet<[u32; 2]>,
}

impl AllowedPairs {
    /// The pairs of `mesh` that intersect now: they are allowed from here on
    /// (a touching pair only to touch), and so is any future pair between
    /// two components that cross now, and any touching one between two that
    /// touch now. The normals of `mesh` become the reference a face must not
    /// turn against.
    pub fn of(mesh: &TriMesh, topo: &Topology) -> Result<Self, MetricsError> {
        let found = self_intersections(mesh, topo, None)?;
        let comp = topo.face_components();
        let mut allowed = Self {
            reference: Some(mesh.clone()),
            ..Self::default()
        };
        for (&[a, b], &crosses) in found.pairs.iter().zip(&found.crossing) {
            allowed.faces.insert(sorted(a, b), crosses);
            let (ca, cb) = (comp[a as usize], comp[b as usize]);
            if ca != cb {
                if crosses {
                    allowed.crossing_components.insert(sorted(ca, cb));
                } else {
                    allowed.touching_components.insert(sorted(ca, cb));
                }
            }
        }
        Ok(allowed)
    }

    /// Replaces the face pairs by `pairs`, those intersecting at the next step's
    /// start, and the flipped faces by those of `mesh` (that start), keeping the
    /// input's component pairs and normals. Errors only when `mesh` does not
    /// share the input's connectivity.
    pub fn advance(&mut self, pairs: &[FacePair], mesh: &TriMesh) -> Result<(), MetricsError> {
        self.faces = pairs.iter().map(|&([a, b], c)| (sorted(a, b), c)).collect();
        self.flipped = self.flipped_faces(mesh)?.into_iter().collect();
        Ok(())
    }

    /// Faces of `mesh` flipped against the input (none when flips are not checked).
    fn flipped_faces(&self, mesh: &TriMesh) -> Result<Vec<u32>, MetricsError> {
        match &self.reference {
            Some(input) => Ok(flipped_faces(input, mesh)?.faces),
            None => Ok(Vec::new()),
        }
    }

    /// The input whose face normals a face must not turn against (`None`:
    /// flips are not checked).
    pub fn reference(&self) -> Option<&TriMesh> {
        self.reference.as_ref()
    }

    /// Number of allowed face pairs.
    pub fn num_face_pairs(&self) -> usize {
        self.faces.len()
    }

    /// The faces of `mesh` (with connectivity `topo`) in intersecting pairs
    /// that are not allowed: a step's new intersections.
    pub fn offending_faces(
        &self,
        mesh: &TriMesh,
        topo: &Topology,
    ) -> Result<Vec<u32>, MetricsError> {
        let comp = topo.face_components();
        let si = self_intersections(mesh, topo, None)?;
        Ok(si
            .pairs
            .iter()
            .zip(&si.crossing)
            .filter(|&(&[a, b], &crosses)| !self.allows(a, b, crosses, comp))
            .flat_map(|(&[a, b], _)| [a, b])
            .collect())
    }

    /// Whether faces `a` and `b` may intersect (cross, if `crosses`).
    fn allows(&self, a: u32, b: u32, crosses: bool, comp: &[u32]) -> bool {
        let parts = sorted(comp[a as usize], comp[b as usize]);
        let between = parts[0] != parts[1];
        match self.faces.get(&sorted(a, b)) {
            Some(&crossed) if crossed || !crosses => return true,
            _ => {}
        }
        between
            && (self.crossing_components.contains(&parts)
                || (!crosses && self.touching_components.contains(&parts)))
    }
}

fn sorted(a: u32, b: u32) -> [u32; 2] {
    if a <= b { [a, b] } else { [b, a] }
}

/// An intersecting face pair, and whether the two faces cross (not only touch).
pub type FacePair = ([u32; 2], bool);

/// Shortens the step `start -> mesh.positions` around every new intersecting
/// face pair until none is left (see the module documentation).
///
/// `start`: positions at the step start, one per vertex of `mesh`; `mesh`: the
/// stepped mesh, repaired in place (connectivity untouched); `allowed`: pairs
/// that do not count. Returns what was done and every intersecting pair of the
/// repaired mesh with whether it crosses (allowed ones included, for
/// [`AllowedPairs::advance`]).
/// Errors only for malformed meshes (bad indices, NaN).
pub fn untangle(
    start: &[DVec3],
    mesh: &mut TriMesh,
    topo: &Topology,
    allowed: &AllowedPairs,
    options: &UntangleOptions,
) -> Result<(UntangleReport, Vec<FacePair>), MetricsError> {
    let comp = topo.face_components();
    let mut all = Vec::new();
    // The faces to hold back: those of new pairs and the newly flipped ones.
    let mut offending = |m: &TriMesh| -> Result<Offending, MetricsError> {
        let si = self_intersections(m, topo, None)?;
        all = si.pairs.into_iter().zip(si.crossing).collect();
        let mut found = Offending::default();
        for &([a, b], crosses) in &all {
            if !allowed.allows(a, b, crosses, comp) {
                found.pairs += 1;
                found.faces.extend([a, b]);
            }
        }
        for f in allowed.flipped_faces(m)? {
            if !allowed.flipped.contains(&f) {
                found.flipped += 1;
                found.faces.push(f);
            }
        }
        Ok(found)
    };
    let mut found = offending(mesh)?;
    let mut report = UntangleReport {
        new_pairs: found.pairs,
        new_flipped: found.flipped,
        min_share: 1.0,
        ..UntangleReport::default()
    };
    if found.faces.is_empty() || start.len() != mesh.positions.len() {
        report.remaining_pairs = found.pairs;
        report.remaining_flipped = found.flipped;
        return Ok((report, all));
    }
    let full: Vec<DVec3> = mesh.positions.clone();
    let mut hold = Hold::new(full.len(), options.carry_sweeps > 0);
    // Rounds 1..=max_rounds halve the held share and the next one sets it to
    // 0: the held region is at its carry, or its start. When carrying, the
    // region that still offends is then moved rigidly (one translation per
    // connected piece, which keeps its faces as they were at the start), then
    // held at its start, and the last round drops every carry: each held
    // vertex then blends from its start as when not carrying.
    let at_base = options.max_rounds + 1;
    let (rigid_until, last) = if hold.carrying {
        (
            at_base + CARRY_FALLBACK_ROUNDS,
            at_base + 2 * CARRY_FALLBACK_ROUNDS + 1,
        )
    } else {
        (at_base, at_base)
    };
    while !found.faces.is_empty() && hold.round < last {
        hold.round += 1;
        let round = hold.round;
        // The vertices of what offends and their one-ring, so that the
        // shortened step blends into its surroundings.
        let hit = rings_around(&found.faces, mesh, topo, 1);
        for v in (0..full.len()).filter(|&v| hit[v]) {
            hold.held[v] = true;
            hold.share[v] = if round >= at_base {
                0.0
            } else {
                hold.share[v] * options.shrink
            };
            if round > rigid_until {
                hold.carried[v] = false;
            } else if round > at_base {
                hold.rigid[v] = true;
            }
        }
        if round == last {
            hold.carried.fill(false);
        }
        hold.carry_along(start, &full, topo, options.carry_sweeps);
        hold.apply(start, &full, mesh);
        found = offending(mesh)?;
    }
    // Held at its start, the region can still offend where the collision
    // front is deeper than the one ring the rounds add each (two parts of an
    // assembly closing over a whole face). Before the whole step goes back,
    // ever wider neighbourhoods of what offends (doubling the rings) are held
    // at their start: the rest of the mesh keeps its step.
    let mut rings = 2;
    while !found.faces.is_empty() && rings <= options.max_widened_rings {
        let hit = rings_around(&found.faces, mesh, topo, rings);
        if (0..hit.len()).all(|v| hit[v] || hold.held[v]) {
            break;
        }
        for v in (0..hit.len()).filter(|&v| hit[v]) {
            hold.held[v] = true;
            hold.share[v] = 0.0;
            hold.carried[v] = false;
        }
        hold.apply(start, &full, mesh);
        found = offending(mesh)?;
        report.widened_rings = rings;
        rings *= 2;
    }
    report.carried_vertices = (0..full.len())
        .filter(|&v| hold.held[v] && hold.carried[v])
        .count();
    let Hold {
        mut share,
        mut held,
        round,
        ..
    } = hold;
    if !found.faces.is_empty() {
        // Still tangled after holding the region at its start: the region was
        // too small (a long collision front); give the whole step back.
        mesh.positions.copy_from_slice(start);
        share.fill(0.0);
        held.fill(true);
        report.carried_vertices = 0;
        report.step_given_back = true;
        found = offending(mesh)?;
    }
    report.rounds = round;
    report.held_vertices = held.iter().filter(|&&h| h).count();
    report.min_share = share.iter().copied().fold(1.0, f64::min);
    report.remaining_pairs = found.pairs;
    report.remaining_flipped = found.flipped;
    Ok((report, all))
}

/// The vertices of `faces` and their neighbours up to `rings` edges away.
fn rings_around(faces: &[u32], mesh: &TriMesh, topo: &Topology, rings: usize) -> Vec<bool> {
    let mut hit = vec![false; mesh.positions.len()];
    for &f in faces {
        for &v in &mesh.faces[f as usize] {
            hit[v as usize] = true;
        }
    }
    topo.grow_rings(&mut hit, rings);
    hit
}

/// Rounds in which the part of a carried region that still offends is
/// translated rigidly, and then as many in which it is held at its start,
/// before every held vertex is.
const CARRY_FALLBACK_ROUNDS: usize = 3;

/// What a step did wrong, for [`untangle`].
#[derive(Default)]
struct Offending {
    /// New intersecting pairs.
    pairs: usize,
    /// Newly flipped faces.
    flipped: usize,
    /// The faces of both (with repeats).
    faces: Vec<u32>,
}

/// The rounds of [`untangle`]: which vertices are held, by how much.
struct Hold {
    /// Share of its step each vertex keeps beyond its base.
    share: Vec<f64>,
    held: Vec<bool>,
    /// Whether a held vertex's base is its start plus its carry (else its start).
    carried: Vec<bool>,
    /// What a carried vertex moves by at share 0.
    carry: Vec<DVec3>,
    /// Carried vertices that move with one translation per connected piece.
    rigid: Vec<bool>,
    /// Whether carrying is on at all.
    carrying: bool,
    round: usize,
}

impl Hold {
    fn new(n: usize, carrying: bool) -> Self {
        Self {
            share: vec![1.0; n],
            held: vec![false; n],
            carried: vec![carrying; n],
            carry: vec![DVec3::ZERO; n],
            rigid: vec![false; n],
            carrying,
            round: 0,
        }
    }

    /// What vertex `v` moves by now.
    fn moved(&self, v: usize, start: &[DVec3], full: &[DVec3]) -> DVec3 {
        let base = if self.held[v] && self.carried[v] {
            self.carry[v]
        } else {
            DVec3::ZERO
        };
        base + self.share[v] * (full[v] - start[v] - base)
    }

    /// The carry of each carried held vertex continues its other neighbours'
    /// moves smoothly into the region: their harmonic extension, by `sweeps`
    /// Gauss-Seidel sweeps of the graph Laplacian from the previous carry.
    /// A smooth move whose change across a face is small against the face
    /// keeps the face turned the way it was, however thin: a strip squeezed
    /// to a sliver is carried without being turned over.
    fn carry_along(&mut self, start: &[DVec3], full: &[DVec3], topo: &Topology, sweeps: usize) {
        if !self.carrying {
            return;
        }
        self.translate_rigid_pieces(topo);
        let members: Vec<usize> = (0..self.held.len())
            .filter(|&v| self.held[v] && self.carried[v] && !self.rigid[v])
            .collect();
        for _ in 0..sweeps {
            for &v in &members {
                let ring = topo.vertex_neighbors(v);
                if ring.is_empty() {
                    continue;
                }
                let sum: DVec3 = ring
                    .iter()
                    .map(|&u| {
                        let u = u as usize;
                        if self.held[u] && self.carried[u] {
                            self.carry[u]
                        } else {
                            self.moved(u, start, full)
                        }
                    })
                    .sum();
                self.carry[v] = sum / ring.len() as f64;
            }
        }
    }

    /// Gives every connected piece of carried rigid vertices the mean of its
    /// carries: a translation turns no face and makes no new pair inside it.
    fn translate_rigid_pieces(&mut self, topo: &Topology) {
        let n = self.held.len();
        let member = |s: &Self, v: usize| s.rigid[v] && s.carried[v] && s.held[v];
        let mut seen = vec![false; n];
        let mut piece = Vec::new();
        for root in 0..n {
            if seen[root] || !member(self, root) {
                continue;
            }
            piece.clear();
            piece.push(root);
            seen[root] = true;
            let mut i = 0;
            while let Some(&v) = piece.get(i) {
                i += 1;
                for &u in topo.vertex_neighbors(v) {
                    let u = u as usize;
                    if !seen[u] && member(self, u) {
                        seen[u] = true;
                        piece.push(u);
                    }
                }
            }
            let mean = piece.iter().map(|&v| self.carry[v]).sum::<DVec3>() / piece.len() as f64;
            for &v in &piece {
                self.carry[v] = mean;
            }
        }
    }

    /// Puts every held vertex where its base and share say.
    fn apply(&self, start: &[DVec3], full: &[DVec3], mesh: &mut TriMesh) {
        for v in (0..full.len()).filter(|&v| self.held[v]) {
            mesh.positions[v] = start[v] + self.moved(v, start, full);
        }
    }
}

#[cfg(test)]
mod tests;
