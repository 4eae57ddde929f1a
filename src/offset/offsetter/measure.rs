//! How far a run has come: the smooth-region distance after each step (per
//! group of an assembly too), and the decisions it drives: compensate, give
//! a step back, stop a stalled run.

use super::*;

impl Offsetter {
    /// Median distances (normalised units, signed like the target) of the
    /// current mesh's smooth-region vertices to the input, where the exact
    /// offset keeps surface for them: over all of them, and over those the
    /// guard never held (`None` when it held every one). One closest-point
    /// pass serves both.
    ///
    /// Why only where the exact offset keeps surface (ours): elsewhere (a
    /// groove narrower than twice the distance offset outward, a wall
    /// thinner than it offset inward) no position is at the target from
    /// the input, so those vertices pull the median short, and compensating
    /// that drives the rest past the target. NH-Rep 00007974_5 at +2%,
    /// whose fine strip along a narrow groove holds most smooth vertices:
    /// measured over all of them the median stayed at 0.07 of the target,
    /// two compensating steps followed, and the surface that has an offset
    /// ended at a median of 1.216 of the target. Where the exact offset
    /// keeps no surface, every smooth vertex is measured, and the run does
    /// not compensate ([`Offsetter::wants_compensation`]).
    pub(super) fn measure(&self) -> (f64, Option<f64>) {
        let x = &self.history[self.steps_done()];
        let found: Vec<(f64, bool)> = (0..x.len())
            .into_par_iter()
            .filter(|&v| {
                self.roles[v] == VertexRole::Free
                    && self.kept.as_ref().is_none_or(|k| k[v])
                    && !self.topo.vertex_faces(v).is_empty()
            })
            .filter_map(|v| {
                let c = self.locator.closest(x[v])?;
                Some((c.distance, self.ever_held[v]))
            })
            .collect();
        let mut all: Vec<f64> = found.iter().map(|&(d, _)| d).collect();
        let mut unheld: Vec<f64> = found
            .iter()
            .filter(|(_, held)| !held)
            .map(|&(d, _)| d)
            .collect();
        let sign = self.target_unit.signum();
        (
            median(&mut all).map_or(0.0, |m| m * sign),
            median(&mut unheld).map(|m| m * sign),
        )
    }

    /// Measures the current mesh: the medians of [`Offsetter::measure`]
    /// (all and unheld), and per group.
    pub(super) fn record_measurement(&mut self) {
        let (all, unheld) = self.measure();
        self.report.measured.push(all * self.norm.scale);
        self.report
            .measured_unheld
            .push(unheld.map(|m| m * self.norm.scale));
        if let Some(g) = &self.groups {
            let x = &self.history[self.steps_done()];
            let per = g.measure(x, &self.roles, &self.topo);
            self.report
                .measured_groups
                .push(per.iter().map(|(k, d)| (*k, d * self.norm.scale)).collect());
        }
    }

    /// With groups: each group's shortfall `target - measured` (normalised units).
    pub(super) fn group_shortfalls(&self) -> Option<BTreeMap<u32, f64>> {
        self.group_shortfalls_at(self.report.measured_groups.len().checked_sub(1)?)
    }

    /// With groups: each group's shortfall at measurement `i` (normalised
    /// units); 0 for a group whose exact offset keeps no surface.
    pub(super) fn group_shortfalls_at(&self, i: usize) -> Option<BTreeMap<u32, f64>> {
        let g = self.groups.as_ref()?;
        let last = self.report.measured_groups.get(i)?;
        Some(
            g.targets
                .iter()
                .map(|(k, t)| {
                    let short = if g.keeps_surface(*k) {
                        t - last.get(k).copied().unwrap_or(0.0) / self.norm.scale
                    } else {
                        0.0
                    };
                    (*k, short)
                })
                .collect(),
        )
    }

    /// How far measurement `i` is from its target, relative to it: the worst
    /// group's with per-group control, else the measured median's.
    pub(super) fn relative_miss(&self, i: usize) -> Option<f64> {
        if let Some(g) = &self.groups {
            return self
                .group_shortfalls_at(i)?
                .iter()
                .filter_map(|(k, short)| {
                    let t = g.targets.get(k).copied().filter(|t| *t != 0.0)?;
                    Some((short / t).abs())
                })
                .reduce(f64::max);
        }
        let m = self.unheld_measurement(i)?;
        (self.target_unit != 0.0).then(|| ((self.target_unit - m) / self.target_unit).abs())
    }

    /// Measurement `i` over the vertices the guard never held (normalised units).
    pub(super) fn unheld_measurement(&self, i: usize) -> Option<f64> {
        let m = self.report.measured_unheld.get(i).copied().flatten()?;
        Some(m / self.norm.scale)
    }

    /// The last measurement over the vertices the guard never held.
    pub(super) fn last_unheld_measurement(&self) -> Option<f64> {
        self.unheld_measurement(self.report.measured_unheld.len().checked_sub(1)?)
    }

    /// Whether the last measurement (after a compensating step) is further from
    /// the target than the one before it.
    pub(super) fn last_compensation_made_it_worse(&self) -> bool {
        let n = self.report.measured.len();
        n >= 2
            && matches!(
                (self.relative_miss(n - 1), self.relative_miss(n - 2)),
                (Some(now), Some(before)) if now > before
            )
    }

    /// Undoes the last step (its mesh becomes the one before it), measures
    /// again and stops compensating.
    pub(super) fn give_back_last_step(&mut self) {
        let n = self.history.len();
        if n >= 2 {
            self.history[n - 1] = self.history[n - 2].clone();
        }
        self.compensation_stopped = true;
        self.record_measurement();
    }

    /// Whether the plan is done and its measured distance misses the
    /// target by more than [`COMPENSATE_ABOVE`] (per group with per-group
    /// control), so that a compensating step follows.
    pub(super) fn wants_compensation(&self) -> bool {
        if self.compensation_stopped {
            return false;
        }
        if let Some(short) = self.group_shortfalls() {
            let targets = self.groups.as_ref().map(|g| &g.targets);
            return self.params.compensate
                && self.compensations < MAX_COMPENSATIONS
                && self.steps_done() >= self.plan.len()
                && short.iter().any(|(k, c)| {
                    let t = targets.and_then(|t| t.get(k)).copied().unwrap_or(0.0);
                    t != 0.0 && c.abs() > COMPENSATE_ABOVE * t.abs()
                });
        }
        // Where the exact offset keeps no surface (every wall thinner than
        // the distance inward), no vertex can reach the target, and a
        // compensating step only squeezes the walls further.
        self.params.compensate
            && self.kept.is_some()
            && self.compensations < MAX_COMPENSATIONS
            && self.steps_done() >= self.plan.len()
            && self.target_unit != 0.0
            && self.last_unheld_measurement().is_some_and(|m| {
                (m - self.target_unit).abs() > COMPENSATE_ABOVE * self.target_unit.abs()
            })
    }

    /// Counts the steps given back whole in a row, and stops the run after
    /// [`MAX_STALLED_STEPS`] of them.
    pub(super) fn count_stalled_steps(&mut self, given_back_whole: bool) {
        self.stalled_steps = if given_back_whole {
            self.stalled_steps + 1
        } else {
            0
        };
        if self.stalled_steps >= MAX_STALLED_STEPS && !self.report.stalled {
            self.report.stalled = true;
            if self.params.compensate && self.steps_done() < self.plan.len() {
                // The plan's end measurement will not come: measure here.
                self.record_measurement();
            }
        }
    }
}

/// Per-group targets and measurement.
pub(super) struct GroupControl {
    /// Group of each face.
    pub(super) face_group: Vec<u32>,
    /// Target per non-fixed group, normalised units (signed).
    pub(super) targets: BTreeMap<u32, f64>,
    /// Vertices touching a fixed group.
    pub(super) fixed_vertex: Vec<bool>,
    /// Input positions, model units (fixed vertices are written back from them).
    pub(super) input: Vec<DVec3>,
    /// Per non-fixed group, what its distance is measured on.
    pub(super) locators: Vec<GroupSurface>,
}

/// What one group's distance is measured on.
pub(super) struct GroupSurface {
    /// The group's id.
    group: u32,
    /// A locator over the group's own input faces.
    locator: SurfaceLocator,
    /// The vertices measured against it: those with all faces in the group.
    verts: Vec<u32>,
    /// Of `verts`, those for which the exact offset of the input by the
    /// group's target has surface ([`crate::metrics::kept_vertices`]'s
    /// test); empty when it has none.
    kept: Vec<u32>,
}

impl GroupControl {
    /// Groups of `controls` over `mesh` (model units) and `unit` (its
    /// normalised copy, which `whole` locates), the default target
    /// `default_target` (normalised) and `scale` between the two.
    pub(super) fn new(
        mesh: &TriMesh,
        unit: &TriMesh,
        whole: &SurfaceLocator,
        controls: &Controls,
        default_target: f64,
        scale: f64,
    ) -> Self {
        let face_group = controls.groups.clone().unwrap_or_default();
        let mut targets = BTreeMap::new();
        for &g in &face_group {
            if controls.fixed.contains(&g) {
                continue;
            }
            let t = controls
                .distances
                .get(&g)
                .map_or(default_target, |d| d.absolute(mesh.major_axis()) / scale);
            targets.insert(g, t);
        }
        let mut fixed_vertex = vec![false; mesh.num_vertices()];
        let mut all_in: Vec<Option<u32>> = vec![None; mesh.num_vertices()];
        let mut mixed = vec![false; mesh.num_vertices()];
        for (face, &g) in mesh.faces.iter().zip(&face_group) {
            for &v in face {
                let v = v as usize;
                fixed_vertex[v] |= controls.fixed.contains(&g);
                match all_in[v] {
                    None => all_in[v] = Some(g),
                    Some(h) if h != g => mixed[v] = true,
                    _ => {}
                }
            }
        }
        let normals = unit.vertex_normals();
        let locators = targets
            .iter()
            .map(|(&g, &target)| {
                let faces: Vec<[u32; 3]> = unit
                    .faces
                    .iter()
                    .zip(&face_group)
                    .filter(|(_, h)| **h == g)
                    .map(|(f, _)| *f)
                    .collect();
                let sub = TriMesh::new(unit.positions.clone(), faces);
                let verts: Vec<u32> = (0..mesh.num_vertices() as u32)
                    .filter(|&v| all_in[v as usize] == Some(g) && !mixed[v as usize])
                    .collect();
                let kept = verts
                    .par_iter()
                    .copied()
                    .filter(|&v| {
                        let v = v as usize;
                        is_kept(whole, unit.positions[v], normals[v], target)
                    })
                    .collect();
                GroupSurface {
                    group: g,
                    locator: SurfaceLocator::new(&sub),
                    verts,
                    kept,
                }
            })
            .collect();
        Self {
            face_group,
            targets,
            fixed_vertex,
            input: mesh.positions.clone(),
            locators,
        }
    }

    /// The reference distance of the plan: the group target of largest magnitude.
    pub(super) fn reference(&self) -> f64 {
        self.targets
            .values()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(0.0)
    }

    /// Each group's share of a step planned for `reference`.
    pub(super) fn shares(&self, reference: f64) -> BTreeMap<u32, f64> {
        self.targets
            .iter()
            .map(|(k, t)| (*k, if reference != 0.0 { t / reference } else { 0.0 }))
            .collect()
    }

    /// A vertex's share: the mean over its faces' groups (fixed groups count 0).
    pub(super) fn vertex_share(
        &self,
        v: usize,
        shares: &BTreeMap<u32, f64>,
        topo: &Topology,
    ) -> f64 {
        let faces = topo.vertex_faces(v);
        if faces.is_empty() {
            return 0.0;
        }
        faces
            .iter()
            .map(|&f| {
                shares
                    .get(&self.face_group[f as usize])
                    .copied()
                    .unwrap_or(0.0)
            })
            .sum::<f64>()
            / faces.len() as f64
    }

    /// Median distance (normalised, signed like each target) of each group's
    /// vertices to its own input faces; smooth-region vertices when it has any.
    pub(super) fn measure(
        &self,
        x: &[DVec3],
        roles: &[VertexRole],
        topo: &Topology,
    ) -> BTreeMap<u32, f64> {
        self.locators
            .par_iter()
            .filter_map(|s| {
                // As the whole run's measurement: where the exact offset has
                // surface for the group, else (no compensation then) all of it.
                let verts = if s.kept.is_empty() { &s.verts } else { &s.kept };
                let free: Vec<u32> = verts
                    .iter()
                    .copied()
                    .filter(|&v| roles[v as usize] == VertexRole::Free)
                    .collect();
                let pick = if free.is_empty() { verts } else { &free };
                let mut d: Vec<f64> = pick
                    .iter()
                    .filter(|&&v| !topo.vertex_faces(v as usize).is_empty())
                    .filter_map(|&v| s.locator.closest(x[v as usize]).map(|c| c.distance))
                    .collect();
                let sign = self.targets.get(&s.group).copied().unwrap_or(1.0).signum();
                Some((s.group, median(&mut d)? * sign))
            })
            .collect()
    }

    /// Whether the exact offset by group `g`'s target keeps any of its
    /// measured surface: a group that keeps none cannot reach its target
    /// and is not compensated.
    pub(super) fn keeps_surface(&self, g: u32) -> bool {
        self.locators
            .iter()
            .any(|s| s.group == g && !s.kept.is_empty())
    }
}

/// The upper median of `d` (reordered in place); `None` when it is empty.
pub(super) fn median(d: &mut [f64]) -> Option<f64> {
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(d[mid])
}
