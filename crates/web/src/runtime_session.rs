//! The live-inputs session: a [`Runtime`] (the control loop on its own real-time thread) with
//! whatever robot port it was started with. The page's head stream replaces the head input;
//! without it, an optional [`OperatorScript`] plays the operator (a dry run with the simulated
//! robot: `sim_session::dry_run`), else the head input stays empty and the controller stops
//! (head lost). Nothing here needs the simulator.

use std::time::{Duration, Instant};

use tandem_control::runtime::{OperatorCommand, Runtime, RuntimeIo};
use tandem_control::{ControllerParams, Diagnostics, HeadSample, Mode};
use tandem_model::RobotModel;

use crate::calibration::Calibration;
use crate::protocol::Applied;
use crate::session::{Session, SessionError, View};
use crate::state::WireSolid;

/// A scripted operator for a dry run, looped.
pub trait OperatorScript: Send {
    /// The script's length (s): its time is the runtime's modulo this (0: not looped).
    fn duration_s(&self) -> f64;
    /// The operator's head at script time `t`.
    fn head(&self, t: f64) -> HeadSample;
    /// The operator's body and the obstacles at script time `t`, as the page draws them.
    fn solids(&mut self, t: f64, operator: &mut Vec<WireSolid>, obstacles: &mut Vec<WireSolid>);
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
    script: Option<Box<dyn OperatorScript>>,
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
        script: Option<Box<dyn OperatorScript>>,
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
            calibration,
        }
    }

    fn script_time(&self, t: f64) -> Option<f64> {
        self.script.as_ref().map(|s| if s.duration_s() > 0.0 { t % s.duration_s() } else { t })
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

    fn advance(&mut self, _dt: f64) -> Result<(), SessionError> {
        let now = self.now();
        if let Some(h) = self.head {
            if !self.head_sent {
                self.io.head.publish(Some(h));
                self.head_sent = true;
            }
        } else if let (Some(tw), Some(s)) = (self.script_time(now), &self.script) {
            self.io.head.publish(Some(HeadSample { t: now, ..s.head(tw) }));
        }
        Ok(())
    }

    fn apply(
        &mut self,
        mode: Option<Mode>,
        theta_d_deg: Option<f64>,
    ) -> Result<Applied, SessionError> {
        let current = self.diagnostics();
        let mut next = self.params.clone();
        if let Some(th) = theta_d_deg {
            next.theta_d_deg = th;
            next.validate()?;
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
                return Err(SessionError::NotApplied);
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
        if let Some(tw) = self.script_time(now)
            && let Some(s) = &mut self.script
        {
            s.solids(tw, &mut out.operator, &mut out.obstacles);
        }
    }

    fn default_calibration(&self) -> Calibration {
        self.calibration
    }
}
