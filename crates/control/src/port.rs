//! The command side of a position-controlled robot port, shared by every port that sends the
//! controller's [`StepOutput`] (the ROS 2 node's joint commands, the simulated robot, the
//! operator interface's live session): the command guard ([`tandem_sns::guard`],
//! docs/controller.md "The guard at the port", (G1)–(G4)) as the last line before a command leaves, and the *commanded*
//! state the next step starts from.
//!
//! A position-controlled arm is stepped from its previous command, never from a measurement
//! (docs/controller.md, "The guard at the port"): a measurement only (re-)synchronises the
//! stream ([`CommandStream::sync`]). When the guard brakes, the braking command becomes the
//! commanded state, so the controller continues from what really left.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use tandem_model::MAX_DOF;
use tandem_sns::{Breach, CommandGuard, GuardError, GuardStats, JointBounds, Verdict};

use crate::StepOutput;

/// A port's live counters, readable from any thread (diagnostics, status lines).
#[derive(Debug, Default)]
pub struct PortCounters {
    /// Commands that left the port.
    pub commands: AtomicU64,
    /// Proposals the guard replaced by braking (not the braking of a cycle without one).
    pub guard_interventions: AtomicU64,
    /// (Re-)synchronisations to the robot's measured state.
    pub resyncs: AtomicU64,
    /// Stops because the robot did not follow its commands (tracking error beyond the bound).
    pub tracking_faults: AtomicU64,
    /// Cycles without a usable robot state while synchronised (the command brakes).
    pub stale_states: AtomicU64,
    /// Commands the port could not hand to its transport (full; a streaming port's publisher
    /// fell behind).
    pub commands_dropped: AtomicU64,
    /// The latest breach: `joint << 8 | kind + 1` (0: none), see [`PortCounters::last_breach`].
    last_breach: AtomicU64,
}

const BREACHES: [Breach; 6] = [
    Breach::Malformed,
    Breach::Position,
    Breach::Velocity,
    Breach::Acceleration,
    Breach::Viability,
    Breach::Missing,
];

impl PortCounters {
    /// The latest breach the guard braked for: joint and bound.
    pub fn last_breach(&self) -> Option<(usize, Breach)> {
        let v = self.last_breach.load(Ordering::Relaxed);
        let kind = (v & 0xff) as usize;
        (kind > 0).then(|| ((v >> 8) as usize, BREACHES[(kind - 1).min(BREACHES.len() - 1)]))
    }

    fn record(&self, verdict: Verdict) {
        self.commands.fetch_add(1, Ordering::Relaxed);
        if let Verdict::Braked(b) = verdict
            && b.kind != Breach::Missing
        {
            self.guard_interventions.fetch_add(1, Ordering::Relaxed);
            let kind = BREACHES.iter().position(|k| *k == b.kind).unwrap_or(0) as u64 + 1;
            self.last_breach.store((b.joint as u64) << 8 | kind, Ordering::Relaxed);
        }
    }
}

/// A port's stream of joint position commands (module doc). Never allocates.
#[derive(Debug, Clone)]
pub struct CommandStream {
    guard: CommandGuard,
    sent: StepOutput,
    last_verdict: Option<Verdict>,
    counters: Arc<PortCounters>,
}

impl CommandStream {
    /// A stream for joints with `limits` (the controller's, [`crate::Controller::joint_limits`])
    /// at `period` (s); not synchronised yet.
    pub fn new(limits: &[JointBounds], period: f64) -> Result<Self, GuardError> {
        let guard = CommandGuard::new(limits, period)?;
        Ok(CommandStream {
            sent: StepOutput { n: limits.len(), ..StepOutput::default() },
            guard,
            last_verdict: None,
            counters: Arc::new(PortCounters::default()),
        })
    }

    /// Whether a state was given.
    pub fn is_synced(&self) -> bool {
        self.guard.is_started()
    }

    /// Re-starts the stream at the robot's state (start-up, re-synchronisation): position `q`,
    /// velocity `qd` (limited as [`CommandGuard::reset`] says).
    pub fn sync(&mut self, q: &[f64], qd: &[f64]) -> Result<(), GuardError> {
        self.guard.reset(q, qd)?;
        self.counters.resyncs.fetch_add(1, Ordering::Relaxed);
        let n = self.guard.dof();
        self.sent.q[..n].copy_from_slice(self.guard.command());
        self.guard.velocity(&mut self.sent.qd[..n]);
        self.sent.qdd = [0.0; MAX_DOF];
        Ok(())
    }

    /// Changes the period, keeping the commanded velocity.
    pub fn set_period(&mut self, period: f64) -> Result<(), GuardError> {
        self.guard.set_period(period)?;
        let n = self.guard.dof();
        self.guard.velocity(&mut self.sent.qd[..n]);
        Ok(())
    }

    /// The commanded state `(q, q̇)` the next step starts from: the last command that left.
    pub fn state(&self) -> (&[f64], &[f64]) {
        (self.sent.q(), self.sent.qd())
    }

    /// Passes `proposed` (or, with `None`, the missed cycle's absence of one) through the
    /// guard and returns what leaves: the proposal, or the braking command from the previous
    /// command (its `qd` the braking step's velocity, `qdd` its second difference over `T²`).
    pub fn send(
        &mut self,
        proposed: Option<&StepOutput>,
    ) -> Result<(&StepOutput, Verdict), GuardError> {
        let n = self.guard.dof();
        let period = self.guard.period();
        let mut before = [0.0; MAX_DOF];
        self.guard.velocity(&mut before[..n]);
        let (_, verdict) = self.guard.admit(proposed.map(|p| p.q()))?;
        match (verdict, proposed) {
            (Verdict::Passed, Some(p)) => self.sent = *p,
            _ => {
                self.sent.q[..n].copy_from_slice(self.guard.command());
                self.guard.velocity(&mut self.sent.qd[..n]);
                for j in 0..n {
                    self.sent.qdd[j] = (self.sent.qd[j] - before[j]) / period;
                }
            }
        }
        self.last_verdict = Some(verdict);
        self.counters.record(verdict);
        Ok((&self.sent, verdict))
    }

    /// The last command that left.
    pub fn sent(&self) -> &StepOutput {
        &self.sent
    }

    /// The verdict on the last command.
    pub fn last_verdict(&self) -> Option<Verdict> {
        self.last_verdict
    }

    /// Whether the last command stood still.
    pub fn at_rest(&self) -> bool {
        self.guard.at_rest()
    }

    /// The guard's counters.
    pub fn stats(&self) -> &GuardStats {
        self.guard.stats()
    }

    /// The live counters, shared with other threads.
    pub fn counters(&self) -> &Arc<PortCounters> {
        &self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> [JointBounds; 2] {
        [JointBounds { q_min: -2.0, q_max: 2.0, v_max: 1.0, a_max: 5.0 }; 2]
    }

    #[test]
    fn a_passed_command_becomes_the_state_and_a_braked_one_too() {
        let mut s = CommandStream::new(&limits(), 0.01).unwrap();
        assert!(!s.is_synced());
        assert!(s.send(None).is_err(), "nothing leaves before a sync");
        s.sync(&[0.0, 0.0], &[0.5, 0.0]).unwrap();
        assert_eq!(s.state().1, &[0.5, 0.0]);
        // The controller's command from (q, q̇) = (0, 0.5) with q̈ = 0.
        let mut ok = StepOutput { n: 2, ..Default::default() };
        ok.q[0] = 0.005;
        ok.qd[0] = 0.5;
        let (out, v) = s.send(Some(&ok)).unwrap();
        assert_eq!((out.q(), v), (&[0.005, 0.0][..], Verdict::Passed));
        // A jump: braked from the previous command, and the state follows the brake.
        let mut jump = StepOutput { n: 2, ..Default::default() };
        jump.q[0] = 1.0;
        let (out, v) = s.send(Some(&jump)).map(|(o, v)| (*o, v)).unwrap();
        assert!(matches!(v, Verdict::Braked(_)));
        let c = 5.0 * 0.01 * 0.01;
        assert!((out.q[0] - (0.005 + 0.005 - c)).abs() < 1e-15, "{:?}", out.q());
        assert!((out.qd[0] - (0.005 - c) / 0.01).abs() < 1e-12);
        assert!((out.qdd[0] + 5.0).abs() < 1e-9, "decelerating at A: {}", out.qdd[0]);
        assert_eq!(s.state().0, out.q());
        assert_eq!(s.stats().interventions, 1);
        let c = s.counters();
        assert_eq!(c.guard_interventions.load(Ordering::Relaxed), 1);
        assert_eq!(c.last_breach(), Some((0, Breach::Velocity)));
        assert_eq!(c.commands.load(Ordering::Relaxed), 2);
    }
}
