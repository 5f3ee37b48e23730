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
use crate::{Controller, DepthInput, Diagnostics, HeadSample, Mode, StepInput, StepOutput};

/// The robot as the runtime sees it: measured state in, joint command out.
pub trait RobotPort: Send {
    /// Writes the latest joint state; `false` when there is none (the step is then skipped and
    /// counted).
    fn read_state(&mut self, t: f64, q: &mut [f64], qd: &mut [f64]) -> bool;
    /// Sends the command of this cycle.
    fn send_command(&mut self, t: f64, command: &StepOutput);
}

/// The depth frames of all cameras with their capture time.
#[derive(Clone)]
pub struct DepthFrames {
    /// One processed frame per camera (robot removed).
    pub frames: Vec<DepthImage>,
    /// Capture time (s) on the runtime's clock; NaN until a first frame arrives.
    pub stamp: f64,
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

/// Rates the runtime accepts (Hz).
pub const RATE_RANGE: (f64, f64) = (100.0, 1000.0);

impl Runtime {
    /// Starts `controller` at its parameters' period (1–10 ms) against `robot`. `cameras` is the
    /// number of depth frames the perception thread will publish, with `width × height` each.
    /// The loop thread is time-shared, on any CPU.
    pub fn start<R: RobotPort + 'static>(
        controller: Controller,
        robot: R,
        cameras: usize,
        size: (u32, u32),
    ) -> Result<(Runtime, RuntimeIo), String> {
        Self::start_scheduled(controller, robot, cameras, size, Scheduling::default())
    }

    /// [`Self::start`] with the loop thread scheduled as `scheduling` says (`SCHED_FIFO`, a
    /// CPU); an error when the system refuses it, before any cycle.
    pub fn start_scheduled<R: RobotPort + 'static>(
        mut controller: Controller,
        mut robot: R,
        cameras: usize,
        (width, height): (u32, u32),
        scheduling: Scheduling,
    ) -> Result<(Runtime, RuntimeIo), String> {
        let period = controller.params().period;
        let rate = 1.0 / period;
        if !(RATE_RANGE.0..=RATE_RANGE.1).contains(&rate) {
            return Err(format!("control rate {rate} Hz outside {RATE_RANGE:?}"));
        }
        if cameras > MAX_CAMERAS {
            return Err(format!("{cameras} cameras; at most {MAX_CAMERAS}"));
        }
        let blank = DepthImage::new(width, height).map_err(|e| e.to_string())?;
        let (head_w, mut head_r) = handover(None);
        let (depth_w, mut depth_r) =
            handover(DepthFrames { frames: vec![blank; cameras], stamp: f64::NAN });
        let initial = OperatorCommand {
            seq: 0,
            mode: controller.requested_mode(),
            theta_d_deg: controller.params().theta_d_deg,
        };
        let (command_w, mut command_r) = handover(initial);
        let (mut diag_w, diag_r) = handover(*controller.diagnostics());
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(RuntimeStats::default());
        let start = Instant::now();
        let (stop_loop, stats_loop) = (stop.clone(), stats.clone());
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
                let mut applied_seq = 0;
                let step = Duration::from_secs_f64(period);
                let mut deadline = Instant::now() + step;
                while !stop_loop.load(Ordering::Relaxed) {
                    let began = Instant::now();
                    let t = (began - start).as_secs_f64();
                    let (cmd, fresh) = command_r.latest();
                    if fresh && cmd.seq != applied_seq {
                        applied_seq = cmd.seq;
                        controller.set_mode(cmd.mode, t);
                        if controller.params().theta_d_deg != cmd.theta_d_deg {
                            // Rejected values keep the current angle (validated in the UI too).
                            let _ = controller.set_theta_d(cmd.theta_d_deg);
                        }
                    }
                    let head = *head_r.latest().0;
                    let depth = depth_r.latest().0;
                    let mut refs: [&DepthImage; MAX_CAMERAS] = [&*EMPTY_FRAME; MAX_CAMERAS];
                    let cams = depth.frames.len().min(MAX_CAMERAS);
                    for (slot, frame) in refs.iter_mut().zip(&depth.frames) {
                        *slot = frame;
                    }
                    let depth_input = depth
                        .stamp
                        .is_finite()
                        .then_some(DepthInput { frames: &refs[..cams], stamp: depth.stamp });
                    if robot.read_state(t, &mut q[..n], &mut qd[..n]) {
                        match controller.step(&StepInput {
                            t,
                            q: &q[..n],
                            qd: &qd[..n],
                            head: head.as_ref(),
                            depth: depth_input,
                        }) {
                            Ok(out) => {
                                robot.send_command(t, out);
                                diag_w.publish(*controller.diagnostics());
                            }
                            Err(_) => {
                                stats_loop.skipped.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    } else {
                        stats_loop.skipped.fetch_add(1, Ordering::Relaxed);
                    }
                    let done = Instant::now();
                    let ns = (done - began).as_nanos() as u64;
                    stats_loop.cycles.fetch_add(1, Ordering::Relaxed);
                    stats_loop.total_step_ns.fetch_add(ns, Ordering::Relaxed);
                    stats_loop.max_step_ns.fetch_max(ns, Ordering::Relaxed);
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
            .map_err(|e| e.to_string())?;
        match scheduled.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = thread.join();
                return Err(format!("control thread ({}): {e}", scheduling.describe()));
            }
            Err(_) => return Err("the control thread ended before its first cycle".into()),
        }
        Ok((
            Runtime { stop, thread: Some(thread), stats, start },
            RuntimeIo { head: head_w, depth: depth_w, command: command_w, diagnostics: diag_r },
        ))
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
