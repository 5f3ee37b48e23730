//! The real-time runtime: the step on its own thread at a fixed rate (200 Hz by default, up
//! to 1 kHz), with deadline monitoring, while head samples, depth frames and operator commands
//! arrive from other threads through lock-free latest-value hand-overs ([`crate::handover`]).
//! Nothing in the loop allocates or takes a lock.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tandem_depth::DepthImage;
use tandem_model::MAX_DOF;
use tandem_rt::Scheduling;

use crate::handover::{Reader, Writer, handover};
use crate::{
    Controller, ControllerParams, DepthInput, Diagnostics, HeadSample, Mode, StepInput, StepOutput,
};

/// The robot as the runtime sees it: the state to step from in, joint command out.
pub trait RobotPort: Send {
    /// Writes the state the step starts from (for a position-controlled arm, its previous
    /// command: [`crate::CommandStream::state`]); `false` when there is none (the step is
    /// then skipped and counted).
    fn read_state(&mut self, t: f64, q: &mut [f64], qd: &mut [f64]) -> bool;
    /// Sends the command of this cycle through the port's guard, or — with `None`, a cycle
    /// without a step — whatever the port sends then (a streaming port brakes). Returns
    /// whether the guard replaced the command by braking.
    fn send_command(&mut self, t: f64, command: Option<&StepOutput>) -> bool;
}

/// The depth frames of all cameras with their capture time: what the perception stage hands
/// to the step (`tandem ros`'s depth thread, the simulator's cameras).
#[derive(Clone)]
pub struct DepthFrames {
    /// One processed frame per camera (robot removed).
    pub frames: Vec<DepthImage>,
    /// The version of each frame (0: none yet): which frames a hand-over slot must copy.
    pub versions: Vec<u64>,
    /// Capture time of the set (s) on the loop's clock: its oldest frame's; NaN until every
    /// camera has delivered one ([`set_stamp`]).
    pub stamp: f64,
}

/// One camera's latest frame as the perception stage offers it to [`DepthFrames::update_from`].
pub struct LatestFrame<'a> {
    /// The processed frame (`None`: none yet).
    pub image: Option<&'a DepthImage>,
    /// Its version: changes whenever the image does (0: none yet).
    pub version: u64,
    /// Its capture time (s; NaN: none yet).
    pub captured: f64,
}

impl DepthFrames {
    /// Brings this hand-over slot up to date with every camera's latest frame: copies a frame
    /// only when its version is not the slot's (a slot may be two publications old), and sets
    /// the set's stamp by [`set_stamp`]. Without allocation when the sizes are unchanged.
    pub fn update_from<'a>(&mut self, latest: impl IntoIterator<Item = LatestFrame<'a>>) {
        let mut oldest = f64::INFINITY;
        let mut complete = true;
        for (i, l) in latest.into_iter().enumerate().take(self.frames.len()) {
            if let Some(image) = l.image
                && self.versions[i] != l.version
            {
                self.frames[i].clone_from(image);
                self.versions[i] = l.version;
            }
            complete &= l.captured.is_finite();
            oldest = oldest.min(l.captured);
        }
        self.stamp = if complete && oldest.is_finite() { oldest } else { f64::NAN };
    }
}

/// The stamp of a set of frames captured at `stamps`: its oldest frame's, so staleness is
/// judged by the oldest view; none until every camera has delivered a frame (a camera that
/// never did must not count as seeing nothing).
pub fn set_stamp(stamps: &[f64]) -> Option<f64> {
    if stamps.iter().any(|s| !s.is_finite()) {
        return None;
    }
    Some(stamps.iter().copied().fold(f64::INFINITY, f64::min))
}

/// The operator's latest choice (the menu): mode and pointing half-angle, with a sequence
/// number so the runtime applies each choice once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorCommand {
    /// Increases with every new command.
    pub seq: u64,
    /// The mode.
    pub mode: Mode,
    /// `θ_d` (deg).
    pub theta_d_deg: f64,
}

/// Live figures of the loop, readable from any thread.
#[derive(Debug, Default)]
pub struct RuntimeStats {
    /// Cycles run.
    pub cycles: AtomicU64,
    /// Cycles whose step finished after the cycle's deadline.
    pub deadline_misses: AtomicU64,
    /// Cycles skipped: no robot state, or a step error.
    pub skipped: AtomicU64,
    /// Longest step (ns).
    pub max_step_ns: AtomicU64,
    /// Sum of step times (ns) (mean = sum / cycles).
    pub total_step_ns: AtomicU64,
}

/// The other threads' ends of the runtime's inputs and outputs.
pub struct RuntimeIo {
    /// Head samples (from the tracker thread).
    pub head: Writer<Option<HeadSample>>,
    /// Depth frames (from the perception thread).
    pub depth: Writer<DepthFrames>,
    /// Operator commands (from the UI).
    pub command: Writer<OperatorCommand>,
    /// The diagnostics of every cycle (for the UI, ROS, recordings).
    pub diagnostics: Reader<Diagnostics>,
}

/// A running control loop.
pub struct Runtime {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Controller>>,
    /// Live figures.
    pub stats: Arc<RuntimeStats>,
    start: Instant,
}

/// The most cameras the runtime hands to the step.
pub const MAX_CAMERAS: usize = 8;

/// Why a control loop could not be set up or started.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// More cameras than the loop hands to the step.
    #[error("{cameras} cameras; at most {MAX_CAMERAS}")]
    TooManyCameras {
        /// The cameras asked for.
        cameras: usize,
    },
    /// The depth frames' size is refused.
    #[error("depth frame size: {0}")]
    FrameSize(#[from] tandem_depth::DepthError),
    /// The controller's period gives a rate outside [`RATE_RANGE`].
    #[error("control rate {rate} Hz outside {RATE_RANGE:?}")]
    Rate {
        /// The rate (Hz).
        rate: f64,
    },
    /// The system refused the loop thread's scheduling (`SCHED_FIFO`, the CPU).
    #[error("control thread ({scheduling}): {error}")]
    Scheduling {
        /// What was asked for.
        scheduling: String,
        /// The refusal.
        error: tandem_rt::RtError,
    },
    /// The loop thread could not be started, or ended before its first cycle.
    #[error("the control thread could not start: {0}")]
    Thread(String),
}

/// Rates the runtime accepts (Hz).
pub const RATE_RANGE: (f64, f64) = (100.0, 1000.0);

/// The control loop's ends of the hand-overs, whatever paces the loop (the runtime's timer, or
/// the robot's own cycle, e.g. an FRI link stepping once per measurement packet): each cycle
/// applies a new operator command and steps the controller with the latest head sample and
/// depth frames ([`LoopEnds::cycle`]); once the port has sent the command, the diagnostics
/// are published ([`LoopEnds::publish`]). No allocation, no lock.
pub struct LoopEnds {
    head: Reader<Option<HeadSample>>,
    depth: Reader<DepthFrames>,
    command: Reader<OperatorCommand>,
    diagnostics: Writer<Diagnostics>,
    applied_seq: u64,
    start: Instant,
    /// Live figures of the loop (a cycle's step time against the controller's period).
    pub stats: Arc<RuntimeStats>,
}

/// The hand-overs of a control loop around `controller`: the loop's ends and the other threads'
/// ([`RuntimeIo`]). `cameras` depth frames of `width × height` each; the clock starts now.
pub fn hand_overs(
    controller: &Controller,
    cameras: usize,
    (width, height): (u32, u32),
) -> Result<(LoopEnds, RuntimeIo), RuntimeError> {
    if cameras > MAX_CAMERAS {
        return Err(RuntimeError::TooManyCameras { cameras });
    }
    let blank = DepthImage::new(width, height)?;
    let (head_w, head_r) = handover(None);
    let (depth_w, depth_r) = handover(DepthFrames {
        frames: vec![blank; cameras],
        versions: vec![0; cameras],
        stamp: f64::NAN,
    });
    let initial = OperatorCommand {
        seq: 0,
        mode: controller.requested_mode(),
        theta_d_deg: controller.params().theta_d_deg,
    };
    let (command_w, command_r) = handover(initial);
    let (diag_w, diag_r) = handover(*controller.diagnostics());
    let ends = LoopEnds {
        head: head_r,
        depth: depth_r,
        command: command_r,
        diagnostics: diag_w,
        applied_seq: 0,
        start: Instant::now(),
        stats: Arc::new(RuntimeStats::default()),
    };
    Ok((ends, RuntimeIo { head: head_w, depth: depth_w, command: command_w, diagnostics: diag_r }))
}

impl LoopEnds {
    /// Seconds since the hand-overs were made: the clock of every time stamp they carry.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// One cycle at time `t` on the hand-overs' clock ([`LoopEnds::now`] for a loop on the
    /// wall clock; the simulated time in the simulator) and the robot state `q`, `qd` (`None`:
    /// no state this cycle, skipped): the step's command, or `None` when it failed (counted as
    /// skipped). Counts the cycle and its step time; what a deadline miss is depends on what
    /// paces the loop (the caller counts). Publish the diagnostics with [`LoopEnds::publish`]
    /// once the command is sent.
    pub fn cycle(
        &mut self,
        controller: &mut Controller,
        t: f64,
        state: Option<(&[f64], &[f64])>,
    ) -> Option<StepOutput> {
        let began = Instant::now();
        let (cmd, fresh) = self.command.latest();
        if fresh && cmd.seq != self.applied_seq {
            self.applied_seq = cmd.seq;
            controller.set_mode(cmd.mode, t);
            if controller.params().theta_d_deg != cmd.theta_d_deg {
                // Rejected values keep the current angle (validated in the UI too).
                let _ = controller.set_theta_d(cmd.theta_d_deg);
            }
        }
        let head = *self.head.latest().0;
        let depth = self.depth.latest().0;
        let mut refs: [&DepthImage; MAX_CAMERAS] = [&*EMPTY_FRAME; MAX_CAMERAS];
        let cams = depth.frames.len().min(MAX_CAMERAS);
        for (slot, frame) in refs.iter_mut().zip(&depth.frames) {
            *slot = frame;
        }
        let depth_input = depth
            .stamp
            .is_finite()
            .then_some(DepthInput { frames: &refs[..cams], stamp: depth.stamp });
        let out = state.and_then(|(q, qd)| {
            controller
                .step(&StepInput { t, q, qd, head: head.as_ref(), depth: depth_input })
                .ok()
                .copied()
        });
        if out.is_none() {
            self.stats.skipped.fetch_add(1, Ordering::Relaxed);
        }
        let ns = began.elapsed().as_nanos() as u64;
        let s = &self.stats;
        s.cycles.fetch_add(1, Ordering::Relaxed);
        s.total_step_ns.fetch_add(ns, Ordering::Relaxed);
        s.max_step_ns.fetch_max(ns, Ordering::Relaxed);
        out
    }
}

impl LoopEnds {
    /// Publishes the diagnostics of the cycle that stepped `controller`, with
    /// [`crate::StepStatus::GUARD_BRAKED`] when the port's guard braked instead.
    pub fn publish(&mut self, controller: &Controller, guard_braked: bool) {
        let mut d = *controller.diagnostics();
        if guard_braked {
            d.status |= crate::StepStatus::GUARD_BRAKED;
        }
        self.diagnostics.publish(d);
    }
}

/// The controller on the wall clock, with its live inputs — head samples, depth frames and
/// operator commands — arriving from other threads through the control loop's hand-overs
/// ([`hand_overs`]), paced by whatever calls [`PacedController::step`] instead of a timer: a
/// robot's own cycle, e.g. an FRI link stepping once per measurement packet (`tandem ros` with
/// `[fri]`, whose subscribers feed the inputs; `tandem fri`, where nobody does: no head, so stop
/// mode, the arm held). The same cycle as the timed [`Runtime`]'s.
pub struct PacedController {
    controller: Controller,
    ends: LoopEnds,
}

impl PacedController {
    /// `controller` with `cameras` depth frames of `size` each to come; the other threads'
    /// ends of the hand-overs. The clock starts now.
    pub fn new(
        controller: Controller,
        cameras: usize,
        size: (u32, u32),
    ) -> Result<(PacedController, RuntimeIo), RuntimeError> {
        let (ends, io) = hand_overs(&controller, cameras, size)?;
        Ok((PacedController { controller, ends }, io))
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Live figures of the loop (a deadline miss: a step longer than the period).
    pub fn stats(&self) -> Arc<RuntimeStats> {
        self.ends.stats.clone()
    }

    /// Seconds on the clock of the hand-overs' time stamps.
    pub fn now(&self) -> f64 {
        self.ends.now()
    }

    /// Adopts the robot's cycle time (s) as the control period; `false` when the controller
    /// refuses it.
    pub fn follow_cycle(&mut self, cycle: f64) -> bool {
        if (self.controller.params().period - cycle).abs() < 1e-6 {
            return true;
        }
        let params = ControllerParams { period: cycle, ..self.controller.params().clone() };
        self.controller.set_params(params).is_ok()
    }

    /// One cycle at the robot state `q`, `qd` (now on the hand-overs' clock): the command, or
    /// `None` when the step failed. The robot's guard acts after this returns and counts its
    /// own interventions.
    pub fn step(&mut self, q: &[f64], qd: &[f64]) -> Option<StepOutput> {
        let began = Instant::now();
        let t = self.ends.now();
        let out = self.ends.cycle(&mut self.controller, t, Some((q, qd)));
        if out.is_some() {
            self.ends.publish(&self.controller, false);
        }
        if began.elapsed().as_secs_f64() > self.controller.params().period {
            self.ends.stats.deadline_misses.fetch_add(1, Ordering::Relaxed);
        }
        out
    }
}

impl Runtime {
    /// Starts `controller` at its parameters' period (1–10 ms) against `robot`. `cameras` is the
    /// number of depth frames the perception thread will publish, with `width × height` each.
    /// The loop thread is time-shared, on any CPU.
    pub fn start<R: RobotPort + 'static>(
        controller: Controller,
        robot: R,
        cameras: usize,
        size: (u32, u32),
    ) -> Result<(Runtime, RuntimeIo), RuntimeError> {
        Self::start_scheduled(controller, robot, cameras, size, Scheduling::default())
    }

    /// [`Self::start`] with the loop thread scheduled as `scheduling` says (`SCHED_FIFO`, a
    /// CPU); an error when the system refuses it, before any cycle.
    pub fn start_scheduled<R: RobotPort + 'static>(
        mut controller: Controller,
        mut robot: R,
        cameras: usize,
        size: (u32, u32),
        scheduling: Scheduling,
    ) -> Result<(Runtime, RuntimeIo), RuntimeError> {
        let period = controller.params().period;
        let rate = 1.0 / period;
        if !(RATE_RANGE.0..=RATE_RANGE.1).contains(&rate) {
            return Err(RuntimeError::Rate { rate });
        }
        let (mut ends, io) = hand_overs(&controller, cameras, size)?;
        let stop = Arc::new(AtomicBool::new(false));
        let (stop_loop, stats, stats_loop) = (stop.clone(), ends.stats.clone(), ends.stats.clone());
        let start = ends.start;
        let n = controller.model().dof();
        let (scheduled_tx, scheduled) = std::sync::mpsc::sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("tandem-control".into())
            .spawn(move || {
                tandem_rt::precise_timers();
                let applied = scheduling.apply_to_current_thread();
                let refused = applied.is_err();
                let _ = scheduled_tx.send(applied);
                if refused {
                    return controller;
                }
                let mut q = [0.0; MAX_DOF];
                let mut qd = [0.0; MAX_DOF];
                let step = Duration::from_secs_f64(period);
                let mut deadline = Instant::now() + step;
                while !stop_loop.load(Ordering::Relaxed) {
                    let t = ends.now();
                    let read = robot.read_state(t, &mut q[..n], &mut qd[..n]);
                    let state = read.then_some((&q[..n], &qd[..n]));
                    let out = ends.cycle(&mut controller, t, state);
                    let braked = robot.send_command(t, out.as_ref());
                    if out.is_some() {
                        ends.publish(&controller, braked);
                    }
                    let done = Instant::now();
                    if done > deadline {
                        stats_loop.deadline_misses.fetch_add(1, Ordering::Relaxed);
                        // Re-phase after a miss rather than running late cycles back to back.
                        deadline = done + step;
                    } else {
                        std::thread::sleep(deadline - done);
                        deadline += step;
                    }
                }
                controller
            })
            .map_err(|e| RuntimeError::Thread(e.to_string()))?;
        match scheduled.recv() {
            Ok(Ok(())) => {}
            Ok(Err(error)) => {
                let _ = thread.join();
                return Err(RuntimeError::Scheduling { scheduling: scheduling.describe(), error });
            }
            Err(_) => {
                return Err(RuntimeError::Thread("it ended before its first cycle".into()));
            }
        }
        Ok((Runtime { stop, thread: Some(thread), stats, start }, io))
    }

    /// Seconds since the runtime started: the clock of every time stamp it is given.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Stops the loop and returns the controller.
    pub fn stop(mut self) -> Controller {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().expect("running").join().expect("the control thread never panics")
    }
}

/// A frame that stands in for cameras that have not published yet (never evaluated: a
/// missing stamp means no depth input).
static EMPTY_FRAME: std::sync::LazyLock<DepthImage> =
    std::sync::LazyLock::new(|| DepthImage::new(1, 1).expect("1×1 image"));

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_set_is_as_old_as_its_oldest_frame_and_incomplete_without_every_camera() {
        assert_eq!(set_stamp(&[2.0, 1.5, 3.0]), Some(1.5));
        assert_eq!(set_stamp(&[2.0, f64::NAN]), None);
        assert_eq!(set_stamp(&[f64::NAN, 2.0]), None);
    }

    /// A slot two publications old gets every frame that changed since, and only those; its
    /// stamp follows [`set_stamp`].
    /// A 4 × 3 frame with one reading, `d` metres at pixel `k` (row-major).
    fn frame(k: usize, d: f32) -> DepthImage {
        let mut metres = [0.0; 12];
        metres[k] = d;
        let mut image = DepthImage::new(4, 3).unwrap();
        image.load_metres(&metres, &tandem_depth::DepthRange::KINECT_V1).unwrap();
        image
    }

    #[test]
    fn a_slot_copies_the_frames_whose_version_it_lacks() {
        let blank = DepthImage::new(4, 3).unwrap();
        let mut slot =
            DepthFrames { frames: vec![blank.clone(); 2], versions: vec![0; 2], stamp: f64::NAN };
        let (a, b) = (frame(5, 1.5), frame(10, 2.5));
        // Camera 1 has not delivered yet: frame 0 copied, no stamp.
        slot.update_from([
            LatestFrame { image: Some(&a), version: 1, captured: 0.1 },
            LatestFrame { image: None, version: 0, captured: f64::NAN },
        ]);
        assert_eq!((slot.frames[0].get(1, 1), slot.versions.clone()), (Some(1.5), vec![1, 0]));
        assert!(slot.stamp.is_nan());
        // The same version is not copied again (the slot's frame is kept as it is).
        slot.frames[0] = frame(0, 3.0);
        slot.update_from([
            LatestFrame { image: Some(&a), version: 1, captured: 0.1 },
            LatestFrame { image: Some(&b), version: 1, captured: 0.2 },
        ]);
        assert_eq!(slot.frames[0].get(0, 0), Some(3.0));
        assert_eq!(slot.frames[1], b);
        assert_eq!(slot.stamp, 0.1);
        // A new version of frame 0 replaces it whole.
        slot.update_from([
            LatestFrame { image: Some(&b), version: 2, captured: 0.3 },
            LatestFrame { image: Some(&b), version: 1, captured: 0.2 },
        ]);
        assert_eq!((slot.frames[0].clone(), slot.stamp), (b, 0.2));
    }
}
