//! Whatever steps once per cycle as the link's command source: every measurement accepted in
//! command mode runs one step, and its joint position command goes back to the KRC.
//!
//! What is stepped is a [`CycleStep`], on plain joint arrays: Tandem's controller with its live
//! inputs (`tandem_control::runtime::PacedController`, adapted by `tandem ros` and the binary),
//! or a whole simulated world around it (`tandem run --fri-listen`). The source keeps the
//! *commanded* state (position and velocity of the last command), as for any
//! position-controlled robot; the measured position re-syncs it when the link (re-)enters
//! command mode, after a measurement timeout, and whenever the robot has not followed the
//! command (more than `max_tracking_error`). Nothing here knows the controller or the robot
//! model: the link's bounds are a [`LinkConfig`].

use std::net::SocketAddr;
use std::thread::JoinHandle;
use std::time::Duration;

use tandem_rt::Scheduling;

use crate::link::{JointCommandSource, Link, LinkConfig, LinkPhase, MeasuredState};
use crate::packet::JOINTS;
use crate::runner::{Runner, RunnerHandle};

/// One cycle's command: joint positions and the velocities they were reached with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTarget {
    /// Positions (rad).
    pub q: [f64; JOINTS],
    /// Velocities (rad/s).
    pub qd: [f64; JOINTS],
}

/// One control cycle of whatever drives the robot through the link.
pub trait CycleStep {
    /// Adopts the link's cycle time (s); `false` when it cannot (the cycle then fails).
    fn follow_cycle(&mut self, cycle: f64) -> bool;
    /// One step from the commanded state `q`, `qd`; `None` when there is no command this
    /// cycle (the link holds the last one).
    fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget>;
    /// After the command has been sent: work that need not delay it.
    fn after_answer(&mut self) {}
}

/// Counters of the cycle source.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleSourceStats {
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
pub struct CycleSource<C: CycleStep> {
    stepper: C,
    q: [f64; JOINTS],
    qd: [f64; JOINTS],
    synced: bool,
    /// Re-sync when the measured position is farther than this from the command (rad).
    pub max_tracking_error: f64,
    /// Counters.
    pub stats: CycleSourceStats,
}

impl<C: CycleStep> CycleSource<C> {
    /// Wraps `stepper`.
    pub fn new(stepper: C) -> Self {
        CycleSource {
            stepper,
            q: [0.0; JOINTS],
            qd: [0.0; JOINTS],
            synced: false,
            max_tracking_error: 0.05,
            stats: CycleSourceStats::default(),
        }
    }

    /// What is stepped.
    pub fn stepper(&self) -> &C {
        &self.stepper
    }

    /// What is stepped, by value.
    pub fn into_stepper(self) -> C {
        self.stepper
    }

    fn sync(&mut self, q: &[f64; JOINTS]) {
        self.q = *q;
        self.qd = [0.0; JOINTS];
        self.synced = true;
        self.stats.resyncs += 1;
    }
}

impl<C: CycleStep> JointCommandSource for CycleSource<C> {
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
                (self.q, self.qd) = (o.q, o.qd);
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

/// Why a link thread could not start, or how it ended.
#[derive(Debug, thiserror::Error)]
pub enum LinkThreadError {
    /// The link's bounds are refused.
    #[error(transparent)]
    Config(#[from] crate::link::ConfigError),
    /// The address cannot be bound, or the socket failed while the link ran.
    #[error("{what}: {error}")]
    Socket {
        /// What was being done (`binding ADDR`, `the link`).
        what: String,
        /// The system's error.
        error: std::io::Error,
    },
    /// The system refused the thread's scheduling (`SCHED_FIFO`, the CPU).
    #[error("link thread ({scheduling}): {error}")]
    Scheduling {
        /// What was asked for.
        scheduling: String,
        /// The refusal.
        error: tandem_rt::RtError,
    },
    /// The thread could not be started, ended before it started, panicked or was joined.
    #[error("the link thread {0}")]
    Thread(&'static str),
}

/// A link on its own thread, stepping a [`CycleStep`] once per measurement packet: the FRI
/// counterpart of the control loop's timed runtime (a ROS 2 node's or an operator interface's
/// controller on a KRC).
pub struct LinkThread<C: CycleStep> {
    handle: RunnerHandle,
    local: SocketAddr,
    thread: Option<JoinHandle<Result<CycleSource<C>, LinkThreadError>>>,
}

impl<C: CycleStep + Send + 'static> LinkThread<C> {
    /// Binds `listen` for a link with `config`'s bounds and timeout, makes the stepper (it may
    /// keep the handle, to end the link itself) and starts the thread, scheduled as
    /// `scheduling` says. An error, before any packet, when the address, the bounds or the
    /// scheduling is refused.
    pub fn start(
        config: LinkConfig,
        listen: SocketAddr,
        scheduling: Scheduling,
        make: impl FnOnce(RunnerHandle) -> C,
    ) -> Result<Self, LinkThreadError> {
        let link = Link::new(config)?;
        let socket = |what: String| move |error| LinkThreadError::Socket { what, error };
        let mut runner = Runner::bind(listen, link).map_err(socket(format!("binding {listen}")))?;
        let local = runner.local_addr().map_err(socket(format!("binding {listen}")))?;
        let handle = runner.handle();
        let mut source = CycleSource::new(make(handle.clone()));
        let (scheduled_tx, scheduled) = std::sync::mpsc::sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("tandem-fri-link".into())
            .spawn(move || {
                if let Err(e) = scheduling.apply_to_current_thread() {
                    let _ = scheduled_tx.send(Err(e));
                    return Err(LinkThreadError::Thread("was refused its scheduling"));
                }
                let _ = scheduled_tx.send(Ok(()));
                runner.run(&mut source).map_err(socket("the link".into()))?;
                Ok(source)
            })
            .map_err(|_| LinkThreadError::Thread("could not be started"))?;
        match scheduled.recv() {
            Ok(Ok(())) => Ok(LinkThread { handle, local, thread: Some(thread) }),
            Ok(Err(error)) => {
                let _ = thread.join();
                Err(LinkThreadError::Scheduling { scheduling: scheduling.describe(), error })
            }
            Err(_) => Err(LinkThreadError::Thread("ended before it started")),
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
    pub fn stop(mut self) -> Result<CycleSource<C>, LinkThreadError> {
        self.handle.stop();
        let thread = self.thread.take().ok_or(LinkThreadError::Thread("was already joined"))?;
        thread.join().map_err(|_| LinkThreadError::Thread("panicked"))?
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

    /// Moves joint 0 at 0.01 rad/s from wherever it is asked to step from, at the cycle time it
    /// follows (1–10 ms, as the controller's period).
    struct Drift {
        period: f64,
    }

    impl CycleStep for Drift {
        fn follow_cycle(&mut self, cycle: f64) -> bool {
            let ok = (0.001..=0.01).contains(&cycle);
            if ok {
                self.period = cycle;
            }
            ok
        }

        fn step(&mut self, q: &[f64; JOINTS], qd: &[f64; JOINTS]) -> Option<JointTarget> {
            let (mut q, mut qd) = (*q, *qd);
            qd[0] = 0.01;
            q[0] += 0.01 * self.period;
            Some(JointTarget { q, qd })
        }
    }

    fn source() -> CycleSource<Drift> {
        CycleSource::new(Drift { period: 0.005 })
    }

    #[test]
    fn monitor_mirrors_the_krc_and_command_starts_from_the_measured_state() {
        let mut s = source();
        let q = [0.1, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0];
        assert_eq!(s.on_measurement(&measurement(LinkPhase::Monitor, q)), Some([0.3; JOINTS]));
        // The first command steps from the measured position.
        let c = s.on_measurement(&measurement(LinkPhase::Command, q)).unwrap();
        assert!((c[0] - (q[0] + 0.01 * 0.005)).abs() < 1e-15, "{c:?}");
        assert_eq!(c[1..], q[1..]);
        assert_eq!(s.stats.resyncs, 1);
        // Then from its own command, while the robot follows it.
        let c2 = s.on_measurement(&measurement(LinkPhase::Command, c)).unwrap();
        assert!((c2[0] - (c[0] + 0.01 * 0.005)).abs() < 1e-15);
        assert_eq!(s.stats.resyncs, 1);
        // The robot lags by more than the tracking bound: re-sync to where it is.
        let far = [0.2, 0.5, 0.0, -1.0, 0.0, 0.6, 0.0];
        let c = s.on_measurement(&measurement(LinkPhase::Command, far)).unwrap();
        assert_eq!(s.stats.resyncs, 2);
        assert!((c[0] - (far[0] + 0.01 * 0.005)).abs() < 1e-15, "{c:?}");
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
        assert_eq!(s.stepper().period, 0.001);
        m.cycle = 0.5;
        assert_eq!(s.on_measurement(&m), None);
        assert_eq!(s.stats.failed_steps, 1);
    }
}
