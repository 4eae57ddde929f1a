//! One step of Algorithm 1 as a sequence of named stages: plan, solve,
//! relax, guard, repair, replan, record. The `offset` module doc lists
//! them with their purpose.

use super::*;
use crate::least_squares::LmReport;

/// What a step's solve left (stage `solve`).
struct Solved {
    positions: Vec<DVec3>,
    lm: LmReport,
    sharp_targets: usize,
    motion: Motion,
    field_rms: f64,
    cancelled: bool,
}

/// What the guard and the repairs after it did (stages `guard`, `repair`).
struct Guarded {
    untangled: UntangleReport,
    slivers: Option<(SliverReport, UntangleReport)>,
    held_shape: Option<(HeldShapeReport, UntangleReport)>,
    untangle_time: f64,
    sliver_time: f64,
    held_shape_time: f64,
}

impl Offsetter {
    /// Runs the next step; `Ok(None)` when the run is complete, or when
    /// `cancel` fired during the step's solve: that step is then not taken
    /// (the report says `cancelled`, and [`Offsetter::is_done`] tells the two apart).
    pub fn step(
        &mut self,
        progress: &mut dyn Progress,
        cancel: &CancelToken,
    ) -> Result<Option<StepReport>, OffsetError> {
        let Some((step, o_hat, compensating)) = self.plan_next() else {
            return Ok(None);
        };
        progress.event(&ProgressEvent::StepStarted {
            step,
            planned: self.plan.len(),
            o_hat,
        });
        let t_step = Instant::now();
        let mesh_k = self.current_unit();
        if self.params.relax.enabled && step > 1 {
            self.follow_smooth_hinges(&mesh_k);
        }
        let solved = self.solve(step, &mesh_k, o_hat, progress, cancel)?;
        if solved.cancelled {
            // A step cancelled in its solve is not taken: the run goes back
            // to the last finished step at once (no guard or repair for half
            // a step), as if this one had never started.
            self.rewind(self.steps_done())?;
            self.report.cancelled = true;
            return Ok(None);
        }
        let mut mesh = mesh_k;
        mesh.positions = solved.positions.clone();
        let t_relax = Instant::now();
        self.relax(&mut mesh);
        let relax_time = t_relax.elapsed().as_secs_f64();
        let splittable = !compensating && o_hat.abs() > self.params.o_hat.abs() / MAX_STEP_SPLIT;
        let guarded = self.guard_and_repair(&mut mesh, splittable)?;
        let replanned = guarded.untangled.step_given_back && splittable;
        if replanned {
            self.replan(step, o_hat);
        }
        self.history.push(mesh.positions);
        let Solved { lm, .. } = &solved;
        let report = StepReport {
            step,
            o_hat,
            compensating,
            iterations: lm.iterations,
            accepted: lm.accepted,
            median_step_ratio: median(&mut lm.step_ratios.clone()),
            energies: std::iter::once(lm.initial_energy)
                .chain(lm.energies.iter().copied())
                .collect(),
            sharp_targets: solved.sharp_targets,
            motion: solved.motion,
            converged: lm.converged,
            linear_iterations: lm.linear_iterations,
            solves: lm.solves,
            field_rms: solved.field_rms,
            seconds: StepTimes {
                total: t_step.elapsed().as_secs_f64(),
                residuals: lm.time_residuals,
                jacobian: lm.time_jacobian,
                solve: lm.time_solve,
                relax: relax_time,
                untangle: guarded.untangle_time,
                slivers: guarded.sliver_time,
                held_shape: guarded.held_shape_time,
            },
            untangle: guarded.untangled,
            slivers: guarded.slivers,
            held_shape: guarded.held_shape,
            given_back: false,
            replanned,
        };
        progress.event(&ProgressEvent::StepFinished {
            step,
            iterations: lm.iterations,
            energy: lm.final_energy,
        });
        let recorded = self.record(report, compensating);
        self.carries.push(self.carry());
        Ok(Some(recorded))
    }

    /// Plan: the next step's number, expected offset and whether it
    /// compensates; a compensating step is added once the plan is done and
    /// the measured distance misses. `None`: the run is complete.
    fn plan_next(&mut self) -> Option<(usize, f64, bool)> {
        if self.report.stalled {
            return None;
        }
        if self.steps_done() >= self.plan.len() {
            if self.report.measured.is_empty() && self.params.compensate {
                self.record_measurement();
            }
            if !self.wants_compensation() {
                return None;
            }
            if let Some(short) = self.group_shortfalls() {
                // One step for every group: the largest shortfall sets the step,
                // the others take their share of it.
                let (_, reference) = short
                    .iter()
                    .map(|(k, c)| (*k, *c))
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                    .unwrap_or((0, 0.0));
                let o = compensation(reference, 0.0, self.params.sigma, self.params.o_hat);
                let shares = short
                    .iter()
                    .map(|(k, c)| (*k, if reference != 0.0 { c / reference } else { 0.0 }))
                    .collect();
                self.plan.push(o);
                self.plan_shares.push(Some(shares));
            } else {
                let m = self.last_unheld_measurement().unwrap_or(0.0);
                let o = compensation(self.target_unit, m, self.params.sigma, self.params.o_hat);
                self.plan.push(o);
                self.plan_shares.push(None);
            }
            self.compensations += 1;
        }
        let step = self.steps_done() + 1;
        let compensating = step > self.plan.len() - self.compensations;
        Some((step, self.plan[step - 1], compensating))
    }

    /// Solve: the step's least-squares system (field, hinges, quadrics) over
    /// each vertex's free axes, by trust-region LM from the step's start.
    fn solve(
        &mut self,
        step: usize,
        mesh_k: &TriMesh,
        o_hat: f64,
        progress: &mut dyn Progress,
        cancel: &CancelToken,
    ) -> Result<Solved, OffsetError> {
        let mut system = self.build_system(step, mesh_k, o_hat)?;
        let sharp_targets = system.sharp_targets;
        let lm_options = system.lm_options;
        let start = system.start.clone();
        let (mut reduced, mut t) = system.reduced();
        let fixed_columns: Vec<bool> = match &self.groups {
            Some(g) => {
                let mut fixed = vec![false; t.len()];
                for (v, cols) in reduced.vertex_columns().into_iter().enumerate() {
                    if g.fixed_vertex[v] {
                        fixed[cols].iter_mut().for_each(|f| *f = true);
                    }
                }
                fixed
            }
            None => Vec::new(),
        };
        let mut pinned = FixedUnknowns::new(&mut reduced, &fixed_columns);
        let stop = || cancel.is_cancelled();
        let lm = levenberg_marquardt_until(
            &mut pinned,
            &mut t,
            &lm_options,
            &mut |it| {
                progress.event(&ProgressEvent::Iteration {
                    step,
                    iteration: it.iteration,
                    energy: it.energy,
                    lambda: it.lambda,
                    accepted: it.accepted,
                });
                !cancel.is_cancelled()
            },
            &stop,
        )?;
        let cancelled = cancel.is_cancelled();
        let field_rms = reduced.field_error_rms(&lm.residuals).unwrap_or(f64::NAN);
        let positions = reduced.positions(&t);
        // The problem borrows `self`: done with it before `self` changes.
        drop(reduced);
        drop(system);
        // Warm start, but never from a value so small the next step starts undamped.
        self.lambda = lm.lambda.clamp(1e-6, 1e2);
        if positions.iter().any(|p| !p.is_finite()) {
            return Err(OffsetError::NonFinite { step });
        }
        Ok(Solved {
            motion: Motion::of(&mesh_k.positions, &start, &positions),
            positions,
            lm,
            sharp_targets,
            field_rms,
            cancelled,
        })
    }

    /// Relax: tangential relaxation (A.5), more of it around the vertices
    /// the guard has held, then back onto the fitted primitives.
    fn relax(&self, mesh: &mut TriMesh) {
        if self.params.relax.enabled {
            let before = mesh.positions.clone();
            relax_and_project(mesh, &self.topo, &self.roles, self.params.relax.passes);
            self.relax_around_held(mesh);
            self.miter.onto_primitives(&before, &mut mesh.positions);
        }
    }

    /// Guard and repair: the untangle guard shortens the step around any
    /// intersection or fold it made, then the shape solve and the sliver
    /// repair place the vertices the guard held and the slivers.
    /// `splittable`: a step the guard would give back whole is to be split
    /// (replanned) rather than held in wider regions.
    fn guard_and_repair(
        &mut self,
        mesh: &mut TriMesh,
        splittable: bool,
    ) -> Result<Guarded, OffsetError> {
        // With the surfaces' miter the sliver repair comes before the guard,
        // which then checks the whole step. A rim there can slide far along
        // a plane (00007974_5's groove meets its plane at 12 degrees offset,
        // 77 as input), and the relaxation leaves folds next to it that the
        // repair removes: guarded first, 2,848 vertices were held at half
        // their step (46 after the repair), and the groove's radius missed
        // by 8.4% of d instead of 0.1%. With the facets' miter the order
        // stays: repairing first made fandisk -2% (min angle 4.9 -> 0.3) and
        // the nut -2% (kept creases 1.11 -> 1.58 degrees) worse.
        let repair_first = self.params.start.surface_miter;
        let t_slivers = Instant::now();
        let mut slivers = if repair_first {
            self.repair_slivers(mesh, false, false)?
        } else {
            None
        };
        let mut sliver_time = t_slivers.elapsed().as_secs_f64();
        let t_untangle = Instant::now();
        let untangled = self.guard(mesh, splittable)?;
        let untangle_time = t_untangle.elapsed().as_secs_f64();
        let t_held = Instant::now();
        let held_shape = self.solve_held_shape(mesh, untangled.step_given_back)?;
        let held_shape_time = t_held.elapsed().as_secs_f64();
        if !repair_first {
            let t_slivers = Instant::now();
            slivers = self.repair_slivers(mesh, untangled.step_given_back, true)?;
            sliver_time = t_slivers.elapsed().as_secs_f64();
        }
        Ok(Guarded {
            untangled,
            slivers,
            held_shape,
            untangle_time,
            sliver_time,
            held_shape_time,
        })
    }

    /// The untangle guard (ours, the last resort): shortens the step around
    /// every new intersection and fold; the vertices it shortens are
    /// remembered as ever held.
    fn guard(
        &mut self,
        mesh: &mut TriMesh,
        splittable: bool,
    ) -> Result<UntangleReport, OffsetError> {
        if !self.params.guard.untangle {
            return Ok(UntangleReport::default());
        }
        // A step the guard would give back whole is split in two while it
        // can be (`replan`); one that can no longer be split holds wider
        // regions at their start instead, so that the rest of the surface
        // moves on (the v8 engine's parts: 14 of its 22 steps were given
        // back whole and the run stalled at 0.81 of the distance).
        let start = &self.history[self.steps_done()];
        let stepped = mesh.positions.clone();
        let options = UntangleOptions {
            max_widened_rings: if splittable {
                0
            } else {
                UntangleOptions::default().max_widened_rings
            },
            ..UntangleOptions::default()
        };
        let (report, pairs) = untangle(start, mesh, &self.topo, &self.allowed, &options)?;
        self.allowed.advance(&pairs, mesh)?;
        // A step given back whole is replanned, not held anywhere.
        if !report.step_given_back {
            for ((held, now), full) in self.ever_held.iter_mut().zip(&mesh.positions).zip(&stepped)
            {
                *held |= now != full;
            }
        }
        Ok(report)
    }

    /// Replan: a step the guard gave back whole would be given back again
    /// from the same start, so two half steps replace it (ours; on the nut
    /// at -2% four full steps in a row were given back and the offset
    /// stopped at 0.74 of its target).
    fn replan(&mut self, step: usize, o_hat: f64) {
        let sigma = self.params.sigma;
        let half = o_hat_for(sigma, 0.5 * plane_step(sigma, o_hat));
        let shares = self.plan_shares[step - 1].clone();
        for _ in 0..2 {
            self.plan.insert(step, half);
            self.plan_shares.insert(step, shares.clone());
        }
    }

    /// Record and measure: at the end of the plan the distance is measured,
    /// and a compensating step that moved it away from the target is given
    /// back; a run whose steps keep being given back whole stops.
    fn record(&mut self, mut report: StepReport, compensating: bool) -> StepReport {
        if self.steps_done() >= self.plan.len() && self.params.compensate {
            self.record_measurement();
            // A compensating step is a small correction; on coarse or crowded
            // parts the step's own noise (relaxation, LM) can exceed it. Never
            // keep one that made the distance worse (ours).
            if compensating && self.last_compensation_made_it_worse() {
                self.give_back_last_step();
                report.given_back = true;
            }
        }
        self.count_stalled_steps(report.untangle.step_given_back);
        self.report.steps.push(report.clone());
        report
    }
}
