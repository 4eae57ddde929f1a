//! Continuing a run from an earlier step: what each step hands to the next
//! besides the positions, kept per step so that a rewound run goes on as
//! the first one did.

use super::*;

/// The state a step leaves for the next one, other than the positions.
#[derive(Clone, Debug)]
pub(super) struct StepCarry {
    plan: Vec<f64>,
    plan_shares: Vec<Option<BTreeMap<u32, f64>>>,
    compensations: usize,
    compensation_stopped: bool,
    stalled_steps: usize,
    ever_held: Vec<bool>,
    lambda: f64,
    report: OffsetReport,
}

impl Offsetter {
    /// What the next step starts from, besides the positions.
    pub(super) fn carry(&self) -> StepCarry {
        StepCarry {
            plan: self.plan.clone(),
            plan_shares: self.plan_shares.clone(),
            compensations: self.compensations,
            compensation_stopped: self.compensation_stopped,
            stalled_steps: self.stalled_steps,
            ever_held: self.ever_held.clone(),
            lambda: self.lambda,
            report: self.report.clone(),
        }
    }

    /// Goes back to the run as it was after `step` completed steps (0: the
    /// input), forgetting the later ones; the next [`Offsetter::step`] then
    /// computes step `step + 1` from there as the run first did. The editor's
    /// "continue from this step" calls it.
    ///
    /// Errors: `step` is beyond the steps done.
    pub fn rewind(&mut self, step: usize) -> Result<(), OffsetError> {
        let Some(carry) = self.carries.get(step).cloned() else {
            return Err(OffsetError::NoSuchStep {
                step,
                done: self.steps_done(),
            });
        };
        self.history.truncate(step + 1);
        self.carries.truncate(step + 1);
        let StepCarry {
            plan,
            plan_shares,
            compensations,
            compensation_stopped,
            stalled_steps,
            ever_held,
            lambda,
            report,
        } = carry;
        self.plan = plan;
        self.plan_shares = plan_shares;
        self.compensations = compensations;
        self.compensation_stopped = compensation_stopped;
        self.stalled_steps = stalled_steps;
        self.ever_held = ever_held;
        self.lambda = lambda;
        self.report = report;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::box_mesh;
    use crate::offset::{Distance, NoProgress};

    /// A run rewound to step 1 and continued ends where the uninterrupted
    /// run ends, with the same report.
    #[test]
    fn a_rewound_run_continues_as_the_first_did() {
        let mesh = box_mesh(DVec3::ZERO, DVec3::new(1.0, 0.7, 0.5), 6);
        let params = OffsetParams {
            distance: Distance::Relative(0.02),
            ..OffsetParams::default()
        };
        let cancel = CancelToken::new();
        let mut straight = Offsetter::new(&mesh, &params).unwrap();
        straight.run(&mut NoProgress, &cancel).unwrap();
        assert!(
            straight.steps_done() >= 3,
            "{} steps",
            straight.steps_done()
        );
        let mut rewound = Offsetter::new(&mesh, &params).unwrap();
        rewound.run(&mut NoProgress, &cancel).unwrap();
        rewound.rewind(1).unwrap();
        assert_eq!(rewound.steps_done(), 1);
        assert_eq!(rewound.report().steps.len(), 1);
        assert!(!rewound.is_done());
        rewound.run(&mut NoProgress, &cancel).unwrap();
        assert_eq!(rewound.steps_done(), straight.steps_done());
        let (a, b) = (rewound.mesh(), straight.mesh());
        let worst = a
            .positions
            .iter()
            .zip(&b.positions)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-12, "the continued run is {worst:e} off");
        assert_eq!(rewound.report().steps.len(), straight.report().steps.len());
        assert!(matches!(
            rewound.rewind(99),
            Err(OffsetError::NoSuchStep { step: 99, .. })
        ));
    }
}
