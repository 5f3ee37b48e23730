//! The simulator's world on an FRI link: a [`Simulation`] stepped once per command packet with
//! the KRC's state (the simulated robot's place taken by `tandem krc-sim` or a real KRC), for
//! `tandem run --fri-listen` and `tandem serve --fri-listen`. The link's thread owns the
//! simulation and never waits for anyone: an operator interface reaches it through lock-free
//! hand-overs ([`SimPorts`]) — its menu choices and head poses in, the simulated clock and
//! snapshots of the world out (taken after the cycle's answer has left, when asked for).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use tandem_control::HeadSample;
use tandem_control::handover::{Reader, Writer, handover};
use tandem_control::runtime::OperatorCommand;
use tandem_fri::cycle::{CycleStep, JointTarget};
use tandem_fri::{JOINTS, RunnerHandle};
use tandem_sim::{RunOptions, Scenario, SimError, Simulation};
use tandem_web::sim_session::SimSnapshot;

/// What happens when the scenario ends.
pub enum AtEnd {
    /// Stop the link (a run).
    Stop,
    /// Start the scenario again, keeping the operator's mode and `θ_d` (a live session).
    Restart(Box<(Scenario, RunOptions)>),
}

/// The other threads' ends of a linked simulation.
pub struct SimPorts {
    /// The operator's menu state (mode and `θ_d` whole, numbered: the newest is applied at the
    /// next cycle, so two choices within one cycle lose nothing).
    pub choices: Writer<OperatorCommand>,
    /// A head pose that replaces the simulated tracker's (`None`: the tracker's).
    pub head: Writer<Option<HeadSample>>,
    /// Snapshots of the world, one after each request ([`SimPorts::request_snapshot`]).
    pub snapshot: Reader<SimSnapshot>,
    wanted: Arc<AtomicBool>,
    clock: Arc<AtomicU64>,
}

impl SimPorts {
    /// Asks the link's thread for a snapshot after its next cycle.
    pub fn request_snapshot(&self) {
        self.wanted.store(true, Ordering::Relaxed);
    }

    /// The simulated time of the next cycle (s): the clock head poses are stamped on.
    pub fn now(&self) -> f64 {
        f64::from_bits(self.clock.load(Ordering::Relaxed))
    }
}

/// A simulation as the FRI link's [`CycleStep`].
pub struct LinkedSimulation {
    sim: Simulation,
    runner: RunnerHandle,
    at_end: AtEnd,
    choices: Reader<OperatorCommand>,
    applied: u64,
    head: Reader<Option<HeadSample>>,
    snapshot: Writer<SimSnapshot>,
    wanted: Arc<AtomicBool>,
    clock: Arc<AtomicU64>,
    /// The error that ended the run, if one did.
    pub error: Option<SimError>,
}

impl LinkedSimulation {
    /// `sim` driven through the link of `runner`, and the other threads' ends.
    pub fn new(sim: Simulation, runner: RunnerHandle, at_end: AtEnd) -> (Self, SimPorts) {
        let (mode, theta_d_deg) = sim.chosen();
        let (choices_w, choices) = handover(OperatorCommand { seq: 0, mode, theta_d_deg });
        let (head_w, head) = handover(None);
        let (snapshot, snapshot_r) = handover(SimSnapshot::of(&sim));
        let wanted = Arc::new(AtomicBool::new(false));
        let clock = Arc::new(AtomicU64::new(sim.time().to_bits()));
        let ports = SimPorts {
            choices: choices_w,
            head: head_w,
            snapshot: snapshot_r,
            wanted: wanted.clone(),
            clock: clock.clone(),
        };
        let linked = LinkedSimulation {
            sim,
            runner,
            at_end,
            choices,
            applied: 0,
            head,
            snapshot,
            wanted,
            clock,
            error: None,
        };
        (linked, ports)
    }

    /// The simulation (to finish its record once the link has stopped).
    pub fn into_simulation(self) -> Simulation {
        self.sim
    }

    fn fail(&mut self, e: SimError) -> Option<JointTarget> {
        self.error = Some(e);
        self.runner.stop();
        None
    }

    /// Starts the scenario again with the operator's choices (a live session's end).
    fn restart(&mut self) -> Result<(), SimError> {
        let AtEnd::Restart(what) = &self.at_end else {
            return Ok(());
        };
        let (scenario, options) = &**what;
        let ((mode, theta), period) = (self.sim.chosen(), self.sim.controller().params().period);
        let mut fresh = Simulation::new(scenario, options)?;
        fresh.set_period(period)?;
        fresh.choose(Some(mode), Some(theta)).map_err(|e| SimError::Scenario(e.to_string()))?;
        self.sim = fresh;
        Ok(())
    }
}

impl CycleStep for LinkedSimulation {
    fn follow_cycle(&mut self, cycle: f64) -> bool {
        (self.sim.controller().params().period - cycle).abs() < 1e-6
            || self.sim.set_period(cycle).is_ok()
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget> {
        if self.error.is_some() {
            return None;
        }
        if self.sim.finished() {
            if matches!(self.at_end, AtEnd::Stop) {
                self.runner.stop();
                return None;
            }
            if let Err(e) = self.restart() {
                return self.fail(e);
            }
        }
        let (choice, fresh) = self.choices.latest();
        if fresh && choice.seq != self.applied {
            self.applied = choice.seq;
            // Checked by the sender against the same parameters; a refused θ_d changes nothing.
            let _ = self.sim.choose(Some(choice.mode), Some(choice.theta_d_deg));
        }
        self.sim.set_head_override(*self.head.latest().0);
        let out = self.sim.step_measured(q, qd);
        self.clock.store(self.sim.time().to_bits(), Ordering::Relaxed);
        match out {
            Ok(o) => o.map(|o| JointTarget {
                q: std::array::from_fn(|j| o.q()[j]),
                qd: std::array::from_fn(|j| o.qd()[j]),
            }),
            Err(e) => self.fail(e),
        }
    }

    fn after_answer(&mut self) {
        // Ground truth and the row of the cycle, once its command is on its way; then the
        // snapshot the page asked for.
        self.sim.complete_cycle();
        if self.wanted.swap(false, Ordering::Relaxed) {
            let sim = &self.sim;
            self.snapshot.publish_with(|s| s.fill(sim));
        }
    }
}
