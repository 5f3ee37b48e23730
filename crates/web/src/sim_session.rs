//! The simulated session (the default of `tandem serve`): a [`Simulation`] of a scenario —
//! simulated depth cameras, head tracker and robot — paced at real time by the driver. The
//! scenario loops: at its end a fresh simulation starts (robot back at its start, the
//! operator's script from the beginning) with the operator's menu choices carried over.

use nalgebra::Vector3;
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode};
use tandem_model::RobotModel;
use tandem_sim::world::BODY_PARTS;
use tandem_sim::{RunOptions, Scenario, Simulation};

use crate::calibration::Calibration;
use crate::protocol::Applied;
use crate::runtime_session::operator_origin;
use crate::session::{Session, View};
use crate::state::{WireSolid, depth_risk};

/// The most depth points sent per snapshot (all cameras together).
pub const MAX_DEPTH_POINTS: usize = 4000;

/// The longest lag (s) the simulation catches up on; beyond it the lag is dropped and counted
/// as a deadline miss (the machine cannot run the scenario in real time).
const MAX_LAG_S: f64 = 0.1;

/// A scenario simulated in real time.
pub struct SimSession {
    scenario: Scenario,
    options: RunOptions,
    sim: Simulation,
    model: RobotModel,
    /// Simulated time owed to the wall clock (s).
    owed: f64,
    misses: u64,
    head: Option<HeadSample>,
    points: Vec<Vector3<f64>>,
}

impl SimSession {
    /// A session of `scenario`.
    pub fn new(scenario: &Scenario) -> Result<SimSession, String> {
        let options = RunOptions { live: true, ..RunOptions::default() };
        let sim = Simulation::new(scenario, &options).map_err(|e| e.to_string())?;
        Ok(SimSession {
            model: sim.world().model.clone(),
            scenario: scenario.clone(),
            options,
            sim,
            owed: 0.0,
            misses: 0,
            head: None,
            points: Vec::new(),
        })
    }

    /// Starts the scenario again, keeping the operator's mode, `θ_d` and head override.
    fn restart(&mut self) -> Result<(), String> {
        let (mode, theta) = self.sim.chosen();
        self.sim = Simulation::new(&self.scenario, &self.options).map_err(|e| e.to_string())?;
        self.sim.choose(Some(mode), Some(theta)).map_err(|e| e.to_string())?;
        // The old sample is stamped on the old clock: in the future now, so rejected until
        // the page's next pose.
        self.sim.set_head_override(self.head);
        Ok(())
    }
}

impl Session for SimSession {
    fn kind(&self) -> &'static str {
        "simulation"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn params(&self) -> ControllerParams {
        self.sim.controller().params().clone()
    }

    fn now(&self) -> f64 {
        self.sim.time()
    }

    fn advance(&mut self, dt: f64) -> Result<(), String> {
        let period = self.sim.controller().params().period;
        self.owed += dt.max(0.0);
        if self.owed > MAX_LAG_S {
            self.misses += 1;
            self.owed = period;
        }
        while self.owed >= period {
            if !self.sim.step().map_err(|e| e.to_string())? {
                self.restart()?;
            }
            self.owed -= period;
        }
        Ok(())
    }

    fn apply(&mut self, mode: Option<Mode>, theta_d_deg: Option<f64>) -> Result<Applied, String> {
        let (mode, theta_d_deg) =
            self.sim.choose(mode, theta_d_deg).map_err(|e| e.to_string())?;
        Ok(Applied { mode, theta_d_deg })
    }

    fn set_head(&mut self, head: Option<HeadSample>) {
        self.head = head;
        self.sim.set_head_override(head);
    }

    fn diagnostics(&mut self) -> Diagnostics {
        *self.sim.controller().diagnostics()
    }

    fn view(&mut self, out: &mut View) {
        simulation_view(&self.sim, &self.model, &mut self.points, out);
        out.deadline_misses = self.misses;
    }

    fn default_calibration(&self) -> Calibration {
        Calibration::standing_at(operator_origin(&self.scenario))
    }
}

/// What the page shows of a simulation besides the diagnostics: the operator's body, the
/// obstacles and the depth points of every camera, decimated to about [`MAX_DEPTH_POINTS`]
/// and coloured by risk. `points` is scratch space.
pub fn simulation_view(
    sim: &Simulation,
    model: &RobotModel,
    points: &mut Vec<Vector3<f64>>,
    out: &mut View,
) {
    let scene = sim.scene();
    let parts = BODY_PARTS.min(scene.len());
    let obstacles = sim.world().obstacles.len().min(scene.len() - parts);
    out.operator.clear();
    out.operator.extend(scene[..parts].iter().map(WireSolid::from_solid));
    out.obstacles.clear();
    out.obstacles.extend(scene[parts..parts + obstacles].iter().map(WireSolid::from_solid));
    points.clear();
    let pixels: usize = sim.depth_frames().map(|(_, im)| im.valid_count()).sum();
    let stride = ((pixels as f64 / MAX_DEPTH_POINTS as f64).sqrt().ceil() as u32).max(1);
    for (cam, image) in sim.depth_frames() {
        let intr = cam.intrinsics();
        for v in (0..image.height()).step_by(stride as usize) {
            for u in (0..image.width()).step_by(stride as usize) {
                if let Some(z) = image.get(u, v) {
                    let p = intr.unproject(u as f64, v as f64, z as f64);
                    points.push(cam.cam_to_world(&p));
                }
            }
        }
    }
    out.depth_points.clear();
    let diag = sim.controller().diagnostics();
    let params = sim.controller().params();
    depth_risk(points.iter().copied(), diag, model, params, &mut out.depth_points);
}
