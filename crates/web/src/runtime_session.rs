//! The live-inputs session: a [`Runtime`] (the control loop on its own real-time thread) with
//! whatever robot port it was started with. The page's head stream replaces the head input;
//! without it, an optional scripted [`World`] plays the operator (a dry run with the simulated
//! robot), else the head input stays empty and the controller stops (head lost).

use std::time::{Duration, Instant};

use tandem_control::runtime::{OperatorCommand, Runtime, RuntimeIo};
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode};
use tandem_model::RobotModel;
use tandem_sim::World;
use tandem_sim::geometry::Solid;

use crate::calibration::Calibration;
use crate::protocol::Applied;
use crate::session::{Session, View};
use crate::state::WireSolid;

/// A scripted operator for a dry run: the world and the length of its script (looped).
pub struct Script {
    /// The world (operator and obstacles).
    pub world: World,
    /// The script's length (s): the world's time is the runtime's modulo this.
    pub duration_s: f64,
}

/// The live session.
pub struct RuntimeSession {
    runtime: Option<Runtime>,
    io: RuntimeIo,
    model: RobotModel,
    params: ControllerParams,
    seq: u64,
    head: Option<HeadSample>,
    head_sent: bool,
    script: Option<Script>,
    scene: Vec<Solid>,
    calibration: Calibration,
}

/// How long `apply` waits for the control loop to take a command.
const APPLY_TIMEOUT: Duration = Duration::from_millis(500);

impl RuntimeSession {
    /// Wraps a started runtime; `params` are the controller's, `calibration` the default
    /// headset calibration.
    pub fn new(
        runtime: Runtime,
        io: RuntimeIo,
        model: RobotModel,
        params: ControllerParams,
        script: Option<Script>,
        calibration: Calibration,
    ) -> RuntimeSession {
        RuntimeSession {
            runtime: Some(runtime),
            io,
            model,
            params,
            seq: 0,
            head: None,
            head_sent: true,
            script,
            scene: Vec::new(),
            calibration,
        }
    }

    fn script_time(&self, t: f64) -> Option<f64> {
        self.script.as_ref().map(|s| if s.duration_s > 0.0 { t % s.duration_s } else { t })
    }
}

impl Drop for RuntimeSession {
    fn drop(&mut self) {
        if let Some(r) = self.runtime.take() {
            r.stop();
        }
    }
}

impl Session for RuntimeSession {
    fn kind(&self) -> &'static str {
        "live"
    }

    fn model(&self) -> &RobotModel {
        &self.model
    }

    fn params(&self) -> ControllerParams {
        self.params.clone()
    }

    fn now(&self) -> f64 {
        self.runtime.as_ref().map_or(0.0, Runtime::now)
    }

    fn advance(&mut self, _dt: f64) -> Result<(), String> {
        let now = self.now();
        if let Some(h) = self.head {
            if !self.head_sent {
                self.io.head.publish(Some(h));
                self.head_sent = true;
            }
        } else if let (Some(tw), Some(s)) = (self.script_time(now), &self.script) {
            let pose = s.world.head(tw);
            self.io.head.publish(Some(HeadSample {
                t: now,
                position: pose.position,
                rotation: pose.rotation,
                valid: true,
            }));
        }
        Ok(())
    }

    fn apply(&mut self, mode: Option<Mode>, theta_d_deg: Option<f64>) -> Result<Applied, String> {
        let current = self.diagnostics();
        let mut next = self.params.clone();
        if let Some(th) = theta_d_deg {
            next.theta_d_deg = th;
            next.validate().map_err(|e| e.to_string())?;
        }
        let mode = mode.unwrap_or(current.requested_mode);
        self.seq += 1;
        self.io.command.publish(OperatorCommand {
            seq: self.seq,
            mode,
            theta_d_deg: next.theta_d_deg,
        });
        let deadline = Instant::now() + APPLY_TIMEOUT;
        loop {
            let d = self.diagnostics();
            if d.requested_mode == mode && (d.theta_d - next.theta_d_deg.to_radians()).abs() < 1e-9
            {
                self.params = next;
                return Ok(Applied { mode, theta_d_deg: self.params.theta_d_deg });
            }
            if Instant::now() > deadline {
                return Err(
                    "the control loop did not take the command (is the robot state arriving?)"
                        .into(),
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn set_head(&mut self, head: Option<HeadSample>) {
        self.head = head;
        self.head_sent = false;
    }

    fn diagnostics(&mut self) -> Diagnostics {
        *self.io.diagnostics.latest().0
    }

    fn view(&mut self, out: &mut View) {
        out.operator.clear();
        out.obstacles.clear();
        out.depth_points.clear();
        out.deadline_misses = self
            .runtime
            .as_ref()
            .map_or(0, |r| r.stats.deadline_misses.load(std::sync::atomic::Ordering::Relaxed));
        let now = self.now();
        if let (Some(tw), Some(s)) = (self.script_time(now), &self.script) {
            s.world.scene(tw, &mut self.scene);
            let parts = tandem_sim::world::BODY_PARTS.min(self.scene.len());
            let obstacles = s.world.obstacles.len().min(self.scene.len() - parts);
            out.operator.extend(self.scene[..parts].iter().map(WireSolid::from_solid));
            out.obstacles
                .extend(self.scene[parts..parts + obstacles].iter().map(WireSolid::from_solid));
        }
    }

    fn default_calibration(&self) -> Calibration {
        self.calibration
    }
}

/// The operator's floor point at the start of `scenario`: where the default calibration puts
/// the headset's reference-space origin.
pub fn operator_origin(scenario: &tandem_sim::Scenario) -> nalgebra::Vector3<f64> {
    let [x, y] = scenario.operator.keyframe.first().and_then(|k| k.position).unwrap_or([1.3, 0.0]);
    nalgebra::Vector3::new(x, y, scenario.world.floor_z)
}

/// A dry run: `scenario`'s robot, controller and scripted operator under the real-time
/// runtime, with the simulated robot as the robot port and no obstacle sensing
/// ([`tandem_control::Perception::Disabled`]: never near a person).
pub fn dry_run(scenario: &tandem_sim::Scenario) -> Result<RuntimeSession, String> {
    let world = World::new(scenario).map_err(|e| e.to_string())?;
    let model = world.model.clone();
    let params = scenario.controller.clone();
    let q0: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
    let robot =
        tandem_sim::robot::SimRobot::new(&model, &q0, params.period).map_err(|e| e.to_string())?;
    let controller = tandem_control::Controller::new(
        model.clone(),
        params.clone(),
        tandem_control::Perception::Disabled,
    )
    .map_err(|e| e.to_string())?;
    let port = tandem_sim::live::SimRobotPort::new(robot, controller.joint_limits(), params.period)
        .map_err(|e| e.to_string())?;
    let (runtime, io) = Runtime::start(controller, port, 0, (1, 1)).map_err(|e| e.to_string())?;
    let calibration = Calibration::standing_at(operator_origin(scenario));
    let script = Script { world, duration_s: scenario.duration_s };
    Ok(RuntimeSession::new(runtime, io, model, params, Some(script), calibration))
}
