//! The simulator's world on an FRI link: a [`Simulation`] stepped once per command packet with
//! the KRC's state (the simulated robot's place taken by `tandem krc-sim` or a real KRC), for
//! `tandem run --fri-listen` and `tandem serve --fri-listen`. The simulation sits behind a
//! mutex so that an operator interface can read it and change its mode between cycles.

use std::sync::{Arc, Mutex, MutexGuard};

use tandem_control::StepOutput;
use tandem_fri::controller::CycleStep;
use tandem_fri::{JOINTS, RunnerHandle};
use tandem_model::RobotModel;
use tandem_sim::{RunOptions, Scenario, SimError, Simulation};

/// What happens when the scenario ends.
pub enum AtEnd {
    /// Stop the link (a run).
    Stop,
    /// Start the scenario again, keeping the operator's mode and `θ_d` (a live session).
    Restart(Box<(Scenario, RunOptions)>),
}

/// A simulation as the FRI link's [`CycleStep`].
pub struct LinkedSimulation {
    sim: Arc<Mutex<Simulation>>,
    model: RobotModel,
    runner: RunnerHandle,
    at_end: AtEnd,
    /// The error that ended the run, if one did.
    pub error: Option<SimError>,
}

/// Locks `sim`, also after a panic elsewhere (the simulation stays usable: each cycle is
/// self-contained).
pub fn lock(sim: &Mutex<Simulation>) -> MutexGuard<'_, Simulation> {
    sim.lock().unwrap_or_else(|e| e.into_inner())
}

impl LinkedSimulation {
    /// `sim` driven through the link of `runner`.
    pub fn new(sim: Arc<Mutex<Simulation>>, runner: RunnerHandle, at_end: AtEnd) -> Self {
        let model = lock(&sim).controller().model().clone();
        LinkedSimulation { sim, model, runner, at_end, error: None }
    }

    fn fail(&mut self, e: SimError) -> Option<StepOutput> {
        self.error = Some(e);
        self.runner.stop();
        None
    }
}

impl CycleStep for LinkedSimulation {
    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn follow_cycle(&mut self, cycle: f64) -> bool {
        let mut sim = lock(&self.sim);
        (sim.controller().params().period - cycle).abs() < 1e-6 || sim.set_period(cycle).is_ok()
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<StepOutput> {
        if self.error.is_some() {
            return None;
        }
        let mut sim = lock(&self.sim);
        if sim.finished() {
            let AtEnd::Restart(what) = &self.at_end else {
                drop(sim);
                self.runner.stop();
                return None;
            };
            let (scenario, options) = &**what;
            let ((mode, theta), period) = (sim.chosen(), sim.controller().params().period);
            let fresh = Simulation::new(scenario, options).and_then(|mut s| {
                s.set_period(period)?;
                s.choose(Some(mode), Some(theta))
                    .map_err(|e| SimError::Scenario(e.to_string()))?;
                Ok(s)
            });
            match fresh {
                Ok(s) => *sim = s,
                Err(e) => {
                    drop(sim);
                    return self.fail(e);
                }
            }
        }
        let out = sim.step_measured(q, qd);
        drop(sim);
        out.unwrap_or_else(|e| self.fail(e))
    }

    fn after_answer(&mut self) {
        // Ground truth and the row of the cycle, once its command is on its way.
        lock(&self.sim).complete_cycle();
    }
}
