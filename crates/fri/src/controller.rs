//! Tandem's controller as the link's command source: every measurement accepted in command
//! mode runs one control step, and its joint position command goes back to the KRC.
//!
//! What is stepped is a [`CycleStep`]: the controller with its live inputs
//! ([`LiveController`]), or a whole simulated world around it (the simulator's experiments run
//! through FRI, `tandem run --fri`). The source keeps the *commanded* state (position and
//! velocity of the last command), as for any position-controlled robot; the measured position
//! re-syncs it when the link (re-)enters command mode, after a measurement timeout, and
//! whenever the robot has not followed the command (more than `max_tracking_error`).

use std::net::SocketAddr;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use std::sync::Arc;
use std::sync::atomic::Ordering;

use tandem_control::runtime::{LoopEnds, RuntimeIo, RuntimeStats, hand_overs};
use tandem_control::{Controller, ControllerParams, StepOutput};
use tandem_model::RobotModel;

use tandem_rt::Scheduling;

use crate::link::{JointCommandSource, Link, LinkConfig, LinkPhase, MeasuredState};
use crate::packet::JOINTS;
use crate::runner::{Runner, RunnerHandle};

/// One control cycle of whatever drives the robot through the link.
pub trait CycleStep {
    /// The robot being driven.
    fn model(&self) -> &RobotModel;
    /// Adopts the link's cycle time (s); `false` when it cannot (the cycle then fails).
    fn follow_cycle(&mut self, cycle: f64) -> bool;
    /// One step from the commanded state `q`, `qd`; `None` when there is no command this
    /// cycle (the link holds the last one).
    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<StepOutput>;
    /// After the command has been sent: work that need not delay it.
    fn after_answer(&mut self) {}
}

/// The controller on the wall clock, with its live inputs — head samples, depth frames and
/// operator commands — arriving from other threads through the control loop's hand-overs
/// ([`tandem_control::runtime::hand_overs`]): a ROS 2 node's subscribers (`tandem ros` with
/// `[fri]`), or nobody (`tandem fri`: no head, so stop mode, the arm held). The same cycle as
/// the timed runtime's, paced by the link's packets instead of a timer.
pub struct LiveController {
    controller: Controller,
    ends: LoopEnds,
}

impl LiveController {
    /// `controller` with `cameras` depth frames of `size` each to come; the other threads'
    /// ends of the hand-overs. The clock starts now.
    pub fn new(
        controller: Controller,
        cameras: usize,
        size: (u32, u32),
    ) -> Result<(LiveController, RuntimeIo), String> {
        let (ends, io) = hand_overs(&controller, cameras, size)?;
        Ok((LiveController { controller, ends }, io))
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Live figures of the loop (a deadline miss: a step longer than the cycle).
    pub fn stats(&self) -> Arc<RuntimeStats> {
        self.ends.stats.clone()
    }

    /// Seconds on the clock of the hand-overs' time stamps.
    pub fn now(&self) -> f64 {
        self.ends.now()
    }
}

impl CycleStep for LiveController {
    fn model(&self) -> &RobotModel {
        self.controller.model()
    }

    fn follow_cycle(&mut self, cycle: f64) -> bool {
        if (self.controller.params().period - cycle).abs() < 1e-6 {
            return true;
        }
        let params = ControllerParams { period: cycle, ..self.controller.params().clone() };
        self.controller.set_params(params).is_ok()
    }

    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<StepOutput> {
        let began = Instant::now();
        let t = self.ends.now();
        let out = self.ends.cycle(&mut self.controller, t, Some((q, qd)));
        if out.is_some() {
            // The link's guard acts after this returns; it counts its own interventions.
            self.ends.publish(&self.controller, false);
        }
        if began.elapsed().as_secs_f64() > self.controller.params().period {
            self.ends.stats.deadline_misses.fetch_add(1, Ordering::Relaxed);
        }
        out
    }
}

/// Counters of the controller source.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControllerSourceStats {
    /// Control steps run.
    pub steps: u64,
    /// Steps that returned no command (the link held the last one).
    pub failed_steps: u64,
    /// Re-syncs to the measured state.
    pub resyncs: u64,
    /// Measurement timeouts reported by the link.
    pub stale: u64,
}

/// A [`CycleStep`] as a [`JointCommandSource`].
pub struct ControllerSource<C: CycleStep> {
    stepper: C,
    q: [f64; JOINTS],
    qd: [f64; JOINTS],
    synced: bool,
    /// Re-sync when the measured position is farther than this from the command (rad).
    pub max_tracking_error: f64,
    /// Counters.
    pub stats: ControllerSourceStats,
}

impl<C: CycleStep> ControllerSource<C> {
    /// Wraps `stepper` (a 7-joint robot).
    pub fn new(stepper: C) -> Result<Self, String> {
        LinkConfig::for_model(stepper.model(), 1)?;
        Ok(ControllerSource {
            stepper,
            q: [0.0; JOINTS],
            qd: [0.0; JOINTS],
            synced: false,
            max_tracking_error: 0.05,
            stats: ControllerSourceStats::default(),
        })
    }

    /// What is stepped.
    pub fn stepper(&self) -> &C {
        &self.stepper
    }

    /// What is stepped, by value.
    pub fn into_stepper(self) -> C {
        self.stepper
    }

    /// The link's bounds from the robot description (position and velocity limits).
    pub fn link_config(&self, stale_cycles: u32) -> LinkConfig {
        LinkConfig::for_model(self.stepper.model(), stale_cycles)
            .expect("a 7-joint robot (checked by ControllerSource::new)")
    }

    fn sync(&mut self, q: &[f64; JOINTS]) {
        self.q = *q;
        self.qd = [0.0; JOINTS];
        self.synced = true;
        self.stats.resyncs += 1;
    }
}

impl<C: CycleStep> JointCommandSource for ControllerSource<C> {
    fn on_measurement(&mut self, m: &MeasuredState) -> Option<[f64; JOINTS]> {
        if m.phase != LinkPhase::Command {
            // Monitor, waiting or re-sync: track the robot, command nothing of our own.
            self.synced = false;
            return Some(m.q_krc);
        }
        if self.synced && m.last_braked {
            // The link's guard braked (or this source missed a cycle): continue from what
            // really left, never from an output that did not.
            self.q = m.q_sent;
            self.qd = m.qd_sent;
        }
        let tracking = (0..JOINTS).map(|j| (m.q[j] - self.q[j]).abs()).fold(0.0, f64::max);
        if !self.synced || tracking > self.max_tracking_error {
            self.sync(&m.q);
        }
        if !self.stepper.follow_cycle(m.cycle) {
            self.stats.failed_steps += 1;
            return None;
        }
        self.stats.steps += 1;
        match self.stepper.step(&self.q, &self.qd) {
            Some(o) => {
                self.q.copy_from_slice(o.q());
                self.qd.copy_from_slice(o.qd());
                Some(self.q)
            }
            None => {
                self.stats.failed_steps += 1;
                None
            }
        }
    }

    fn on_stale(&mut self, _age: Duration) {
        self.stats.stale += 1;
        self.synced = false;
    }

    fn after_answer(&mut self) {
        self.stepper.after_answer();
    }
}

/// A link on its own thread, stepping a [`CycleStep`] once per measurement packet: the FRI
/// counterpart of the timed [`tandem_control::runtime::Runtime`] (a ROS 2 node's or an operator
/// interface's controller on a KRC).
pub struct LinkThread<C: CycleStep> {
    handle: RunnerHandle,
    local: SocketAddr,
    thread: Option<JoinHandle<Result<ControllerSource<C>, String>>>,
}

impl<C: CycleStep + Send + 'static> LinkThread<C> {
    /// Binds `listen` for `model`'s link (its bounds, `stale_cycles`), makes the stepper (it
    /// may keep the handle, to end the link itself) and starts the thread, scheduled as
    /// `scheduling` says. An error, before any packet, when the address, the robot or the
    /// scheduling is refused.
    pub fn start(
        model: &RobotModel,
        listen: SocketAddr,
        stale_cycles: u32,
        scheduling: Scheduling,
        make: impl FnOnce(RunnerHandle) -> C,
    ) -> Result<Self, String> {
        let link =
            Link::new(LinkConfig::for_model(model, stale_cycles)?).map_err(|e| e.to_string())?;
        let mut runner =
            Runner::bind(listen, link).map_err(|e| format!("binding {listen}: {e}"))?;
        let local = runner.local_addr().map_err(|e| e.to_string())?;
        let handle = runner.handle();
        let mut source = ControllerSource::new(make(handle.clone()))?;
        let (scheduled_tx, scheduled) = std::sync::mpsc::sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("tandem-fri-link".into())
            .spawn(move || {
                let applied = scheduling.apply_to_current_thread().map_err(|e| e.to_string());
                let _ = scheduled_tx.send(applied.clone());
                applied?;
                runner.run(&mut source).map_err(|e| e.to_string())?;
                Ok(source)
            })
            .map_err(|e| e.to_string())?;
        match scheduled.recv() {
            Ok(Ok(())) => Ok(LinkThread { handle, local, thread: Some(thread) }),
            Ok(Err(e)) => Err(format!("link thread ({}): {e}", scheduling.describe())),
            Err(_) => Err("the link thread ended before it started".into()),
        }
    }

    /// The runner's handle: live statistics, stop.
    pub fn handle(&self) -> &RunnerHandle {
        &self.handle
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Whether the link has ended (stopped, or a socket error).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Stops the link if it runs and returns what it stepped, or why it ended.
    pub fn stop(mut self) -> Result<ControllerSource<C>, String> {
        self.handle.stop();
        let thread = self.thread.take().ok_or("the link thread was already joined")?;
        thread.join().map_err(|_| "the link thread panicked".to_owned())?
    }
}

impl<C: CycleStep> Drop for LinkThread<C> {
    fn drop(&mut self) {
        self.handle.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::{InterfaceState, Quality, RobotStatus};
    use tandem_control::{Mode, Perception};

    fn measurement(phase: LinkPhase, q: [f64; JOINTS]) -> MeasuredState {
        MeasuredState {
            seq: 0,
            lost_before: 0,
            krc_time: 0.0,
            cycle: 0.005,
            interface: InterfaceState::Command,
            quality: Quality::Ok,
            robot: RobotStatus::default(),
            phase,
            q,
            q_krc: [0.3; JOINTS],
            tau: [0.0; JOINTS],
            tau_ext: [0.0; JOINTS],
            q_sent: q,
            qd_sent: [0.0; JOINTS],
            last_braked: false,
        }
    }

    fn source() -> ControllerSource<LiveController> {
        let model = RobotModel::builtin("lwr4").unwrap();
        let mut controller =
            Controller::new(model, ControllerParams::default(), Perception::Disabled).unwrap();
        controller.set_mode(Mode::Follow, 0.0);
        ControllerSource::new(LiveController::new(controller, 0, (1, 1)).unwrap().0).unwrap()
    }

    #[test]
    fn monitor_mirrors_the_krc_and_command_starts_from_the_measured_state() {
        let mut s = source();
        let q = [0.1, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0];
        assert_eq!(s.on_measurement(&measurement(LinkPhase::Monitor, q)), Some([0.3; JOINTS]));
        // Without a head the controller holds: the command is the measured position.
        let c = s.on_measurement(&measurement(LinkPhase::Command, q)).unwrap();
        assert!(c.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-12), "{c:?}");
        assert_eq!(s.stats.resyncs, 1);
        // The robot lags by more than the tracking bound: re-sync to where it is.
        let far = [0.2, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0];
        let c = s.on_measurement(&measurement(LinkPhase::Command, far)).unwrap();
        assert_eq!(s.stats.resyncs, 2);
        // (the step starts from it: one cycle's motion at most a T² away).
        assert!(c.iter().zip(&far).all(|(a, b)| (a - b).abs() < 1e-3), "{c:?}");
        // A stale report forces a re-sync at the next command cycle.
        s.on_stale(Duration::from_millis(20));
        s.on_measurement(&measurement(LinkPhase::Command, far)).unwrap();
        assert_eq!((s.stats.resyncs, s.stats.stale), (3, 1));
    }

    #[test]
    fn the_cycle_time_comes_from_the_packets_and_a_bad_one_fails_the_cycle() {
        let mut s = source();
        let q = [0.0, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0];
        let mut m = measurement(LinkPhase::Command, q);
        m.cycle = 0.001;
        assert!(s.on_measurement(&m).is_some());
        assert_eq!(s.stepper().controller().params().period, 0.001);
        m.cycle = 0.5;
        assert_eq!(s.on_measurement(&m), None);
        assert_eq!(s.stats.failed_steps, 1);
    }

    #[test]
    fn only_seven_joint_robots_are_driven() {
        let joint = |i: usize| {
            format!(
                r#"<link name="l{n}"/><joint name="j{n}" type="revolute"><parent link="l{i}"/><child link="l{n}"/><axis xyz="0 0 1"/><origin xyz="0 0 0.1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
                n = i + 1
            )
        };
        let urdf =
            format!(r#"<robot name="two"><link name="l0"/>{}{}</robot>"#, joint(0), joint(1));
        let toml = "format = 1\n[limits.acceleration]\n\"*\" = 2.0\n[[control_point]]\nname = \"tool_tip\"\nbetween = [\"j1\", \"j2\"]\nfraction = 1.0\nradius = 0.05\n";
        let config = tandem_model::RobotConfig::parse(toml, "two.toml").unwrap();
        let model = RobotModel::from_parts(&urdf, Some((&config, "two.toml")), &Default::default())
            .unwrap();
        let c = Controller::new(model, ControllerParams::default(), Perception::Disabled).unwrap();
        let err =
            ControllerSource::new(LiveController::new(c, 0, (1, 1)).unwrap().0).err().unwrap();
        assert!(err.contains("7 joints"), "{err}");
    }
}
