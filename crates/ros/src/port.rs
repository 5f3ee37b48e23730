//! The node's robot port over ROS topics (docs/ros2.md, "The robot port"): joint states in,
//! joint position commands out, for a position-controlled arm (ros2_control's forward position
//! or joint trajectory controller).
//!
//! The controller steps from its own previous command ([`CommandStream`]), never from a
//! measurement. The measured joint states (checked by [`crate::convert::JointStateFilter`])
//! only
//! * synchronise the stream at start-up (position and velocity of the newest fresh sample);
//! * monitor tracking: the newest sample against the command that was in force at its stamp;
//!   a deviation beyond `max_tracking_error` stops the arm (braking from the previous command
//!   to rest; counted as a tracking fault) and holds it until the arm is back within half that
//!   bound of the held command; the stream then re-synchronises *at the held command*, at rest,
//!   so that nothing on the wire jumps (an arm that never comes back stays stopped);
//! * feed the depth thread's self-removal (its own subscription).
//!
//! While synchronised, a cycle without a fresh joint state (none within `max_age`) brakes
//! too; the stream continues when fresh states return and the arm has followed. Every command
//! passes the guard; nothing leaves before the first synchronisation.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use tandem_control::handover::{Reader, Writer, handover};
use tandem_control::runtime::RobotPort;
use tandem_control::{CommandStream, PortCounters, StepOutput};
use tandem_model::MAX_DOF;
use tandem_sns::{GuardError, JointBounds, Verdict};

use crate::convert::JointSample;

/// Commands the publishing thread may fall behind by (at 200 Hz, 320 ms).
pub const COMMAND_QUEUE: usize = 64;

/// Commands remembered for the tracking check (at 1 kHz, 128 ms; at 200 Hz, 640 ms).
const SENT_HISTORY: usize = 128;

/// Where the port is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// No command stream yet: waiting for a fresh joint state.
    Unsynced,
    /// Commanding.
    Running,
    /// Braking to rest after a tracking fault, then holding until the arm is back within half
    /// the tracking bound of the held command; commanding resumes from that command.
    Stopping,
}

/// The bounds of the port's measured-state checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortLimits {
    /// Age (s) after which the newest joint state is stale.
    pub max_age: f64,
    /// Largest deviation (rad) of a measured joint from the command in force at the sample's
    /// stamp before the port stops and re-synchronises.
    pub max_tracking_error: f64,
}

/// The robot as ROS shows it, the [`RobotPort`] of the node's runtime (module doc). Neither
/// side allocates or blocks: joint states come through a hand-over, commands leave in order
/// through a bounded channel ([`COMMAND_QUEUE`]; a full one drops the cycle's command, counted).
pub struct RosRobot {
    state: Reader<JointSample>,
    limits: PortLimits,
    commands: SyncSender<StepOutput>,
    stream: CommandStream,
    phase: Phase,
    sent: [(f64, [f64; MAX_DOF]); SENT_HISTORY],
    sent_len: usize,
    sent_next: usize,
}

impl RosRobot {
    /// A port for joints with `joint_limits` (the controller's) at `period`, whose joint
    /// states come through the returned writer and whose commands leave through the returned
    /// receiver.
    pub fn new(
        joint_limits: &[JointBounds],
        period: f64,
        limits: PortLimits,
    ) -> Result<(RosRobot, Writer<JointSample>, Receiver<StepOutput>), GuardError> {
        let (state_w, state) = handover(JointSample::NONE);
        let (commands, rx) = sync_channel(COMMAND_QUEUE);
        let port = RosRobot {
            state,
            limits,
            commands,
            stream: CommandStream::new(joint_limits, period)?,
            phase: Phase::Unsynced,
            sent: [(f64::NAN, [0.0; MAX_DOF]); SENT_HISTORY],
            sent_len: 0,
            sent_next: 0,
        };
        Ok((port, state_w, rx))
    }

    /// The port's live counters (diagnostics).
    pub fn counters(&self) -> Arc<PortCounters> {
        self.stream.counters().clone()
    }

    /// The command in force at time `t`: the newest sent at or before it (the oldest kept
    /// when `t` is older still).
    fn sent_at(&self, t: f64) -> Option<&[f64; MAX_DOF]> {
        let mut best: Option<&(f64, [f64; MAX_DOF])> = None;
        for k in 0..self.sent_len {
            let e = &self.sent[(self.sent_next + SENT_HISTORY - 1 - k) % SENT_HISTORY];
            best = Some(e);
            if e.0 <= t {
                break;
            }
        }
        best.map(|e| &e.1)
    }
}

impl RobotPort for RosRobot {
    fn read_state(&mut self, t: f64, q: &mut [f64], qd: &mut [f64]) -> bool {
        let s = *self.state.latest().0;
        let n = q.len();
        let age = t - s.t;
        let fresh = age.abs() <= self.limits.max_age;
        let c = self.stream.counters();
        match self.phase {
            Phase::Unsynced => {
                if !fresh || self.stream.sync(&s.q[..n], &s.qd[..n]).is_err() {
                    return false;
                }
                self.sent_len = 0;
                self.phase = Phase::Running;
            }
            Phase::Running if !fresh => {
                c.stale_states.fetch_add(1, Ordering::Relaxed);
                return false;
            }
            Phase::Running => {
                let deviation = self
                    .sent_at(s.t)
                    .map_or(0.0, |cmd| (0..n).map(|j| (s.q[j] - cmd[j]).abs()).fold(0.0, f64::max));
                if deviation > self.limits.max_tracking_error {
                    c.tracking_faults.fetch_add(1, Ordering::Relaxed);
                    self.phase = Phase::Stopping;
                    return false;
                }
            }
            Phase::Stopping => {
                // Resume only from the held command, once the arm is back near it: re-starting
                // at the measured position would put the deviation on the wire as one step.
                if !fresh || !self.stream.at_rest() {
                    return false;
                }
                let mut held = [0.0; MAX_DOF];
                held[..n].copy_from_slice(&self.stream.state().0[..n]);
                let deviation = (0..n).map(|j| (s.q[j] - held[j]).abs()).fold(0.0, f64::max);
                if deviation > 0.5 * self.limits.max_tracking_error
                    || self.stream.sync(&held[..n], &[0.0; MAX_DOF][..n]).is_err()
                {
                    return false;
                }
                self.sent_len = 0;
                self.phase = Phase::Running;
            }
        }
        let (cq, cqd) = self.stream.state();
        q.copy_from_slice(&cq[..n]);
        qd.copy_from_slice(&cqd[..n]);
        true
    }

    fn send_command(&mut self, t: f64, command: Option<&StepOutput>) -> bool {
        if self.phase == Phase::Unsynced && !self.stream.is_synced() {
            return false;
        }
        if command.is_none() && self.stream.at_rest() {
            // Braked to rest: holding needs no new command (the driver keeps the last one).
            return false;
        }
        let Ok((sent, verdict)) = self.stream.send(command) else { return false };
        let sent = *sent;
        self.sent[self.sent_next] = (t, sent.q);
        self.sent_next = (self.sent_next + 1) % SENT_HISTORY;
        self.sent_len = (self.sent_len + 1).min(SENT_HISTORY);
        // A full channel means the publisher is far behind: this cycle's command is dropped
        // (counted); the publisher sends every command it holds, in order.
        if self.commands.try_send(sent).is_err() {
            self.stream.counters().commands_dropped.fetch_add(1, Ordering::Relaxed);
        }
        command.is_some() && matches!(verdict, Verdict::Braked(_))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: JointBounds = JointBounds { q_min: -2.0, q_max: 2.0, v_max: 1.0, a_max: 5.0 };
    const T: f64 = 0.005;

    fn port() -> (RosRobot, Writer<JointSample>, Receiver<StepOutput>) {
        let limits = PortLimits { max_age: 0.1, max_tracking_error: 0.05 };
        RosRobot::new(&[LIM; 2], T, limits).unwrap()
    }

    fn sample(t: f64, q: [f64; 2]) -> JointSample {
        let mut s = JointSample { t, ..JointSample::NONE };
        s.q[..2].copy_from_slice(&q);
        s
    }

    fn command(q: [f64; 2], qd: [f64; 2]) -> StepOutput {
        let mut o = StepOutput { n: 2, ..StepOutput::default() };
        o.q[..2].copy_from_slice(&q);
        o.qd[..2].copy_from_slice(&qd);
        o
    }

    #[test]
    fn nothing_leaves_before_a_fresh_joint_state_then_the_step_starts_from_the_command() {
        let (mut p, mut w, rx) = port();
        let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
        assert!(!p.read_state(0.0, &mut q, &mut qd));
        assert!(!p.send_command(0.0, None));
        assert!(rx.try_recv().is_err(), "no command before a joint state");
        w.publish(sample(0.0, [0.3, -0.2]));
        assert!(p.read_state(0.001, &mut q, &mut qd));
        assert_eq!(q, [0.3, -0.2]);
        p.send_command(0.001, Some(&command([0.3001, -0.2], [0.02, 0.0])));
        assert_eq!(rx.try_recv().unwrap().q(), &[0.3001, -0.2]);
        // The measurement lags; the step starts from the previous command all the same.
        assert!(p.read_state(0.006, &mut q, &mut qd));
        assert_eq!((q, qd), ([0.3001, -0.2], [0.02, 0.0]));
    }

    #[test]
    fn a_stale_joint_state_brakes_and_a_tracking_fault_stops_then_resyncs() {
        let (mut p, mut w, rx) = port();
        let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
        // Moving at 0.2 rad/s (the message's velocity): 1 mrad a cycle.
        let mut first = sample(0.0, [0.0, 0.0]);
        first.qd[0] = 0.2;
        w.publish(first);
        assert!(p.read_state(0.0, &mut q, &mut qd));
        let mut x = 0.0;
        for k in 0..10 {
            let t = k as f64 * T;
            x += 0.001;
            w.publish(sample(t, [x - 0.001, 0.0]));
            assert!(p.read_state(t, &mut q, &mut qd), "cycle {k}");
            assert!(!p.send_command(t, Some(&command([x, 0.0], [0.2, 0.0]))), "cycle {k}");
            rx.try_recv().unwrap();
        }
        // Joint states stop: past max_age the port brakes from its last command.
        let t = 0.3;
        assert!(!p.read_state(t, &mut q, &mut qd));
        p.send_command(t, None);
        let b = rx.try_recv().unwrap();
        assert!(b.q[0] > x && b.q[0] - x < 0.001, "decelerating: step {}", b.q[0] - x);
        assert_eq!(p.counters().stale_states.load(Ordering::Relaxed), 1);
        // The arm is found 0.2 rad away: stop and brake to rest, hold while it stays away.
        w.publish(sample(t + T, [b.q[0] + 0.2, 0.0]));
        assert!(!p.read_state(t + T, &mut q, &mut qd));
        assert_eq!(p.counters().tracking_faults.load(Ordering::Relaxed), 1);
        let mut held = b.q[0];
        let mut prev_step = b.q[0] - x;
        for k in 2..200 {
            let tk = t + T * k as f64;
            w.publish(sample(tk, [b.q[0] + 0.2, 0.0]));
            assert!(!p.read_state(tk, &mut q, &mut qd), "resumed while the arm is away");
            p.send_command(tk, None);
            if let Ok(c) = rx.try_recv() {
                let step = c.q[0] - held;
                assert!(step >= -1e-12 && step <= prev_step + 1e-12, "braking, never a jump");
                prev_step = step;
                held = c.q[0];
            }
        }
        assert!(rx.try_recv().is_err(), "at rest: nothing more leaves");
        // The arm comes back near the held command: commanding resumes from the held command
        // once within half the tracking bound (0.025 rad), probed 1 mrad outside on either
        // side, then 1 mrad inside.
        let mut tk = t + 200.0 * T;
        for off in [0.026, -0.026] {
            w.publish(sample(tk, [held + off, 0.0]));
            assert!(!p.read_state(tk, &mut q, &mut qd), "resumed {off} rad from the held command");
            assert!(!p.send_command(tk, None));
            assert!(rx.try_recv().is_err(), "at rest: nothing leaves");
            tk += T;
        }
        assert_eq!(p.counters().resyncs.load(Ordering::Relaxed), 1);
        w.publish(sample(tk, [held + 0.024, 0.0]));
        assert!(p.read_state(tk, &mut q, &mut qd), "not resumed 0.024 rad from the held command");
        assert_eq!((q[0], qd[0]), (held, 0.0), "re-synced at the held command, at rest");
        assert_eq!(p.counters().resyncs.load(Ordering::Relaxed), 2);
        assert_eq!(p.counters().tracking_faults.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn tracking_compares_the_command_in_force_at_the_stamp_and_max_age_bounds_freshness() {
        let (mut p, mut w, rx) = port();
        let (mut q, mut qd) = ([0.0; 2], [0.0; 2]);
        // At 0.9 rad/s: 4.5 mrad a cycle, so the tracking bound (0.05 rad) lies 11 cycles apart
        // and 40 cycles of commands span 0.18 rad.
        const V: f64 = 0.9;
        let at = |k: usize| k as f64 * T;
        let x = |k: usize| V * T * (k + 1) as f64; // the command sent at cycle k
        let mut first = sample(0.0, [0.0, 0.0]);
        first.qd[0] = V;
        w.publish(first);
        assert!(p.read_state(0.0, &mut q, &mut qd));
        let cycle = |p: &mut RosRobot, k: usize| {
            assert!(!p.send_command(at(k), Some(&command([x(k), 0.0], [V, 0.0]))), "cycle {k}");
            assert_eq!(rx.try_recv().unwrap().q[0], x(k), "cycle {k} passed unchanged");
        };
        for k in 0..40 {
            // The arm a cycle behind: at the previous cycle's command, stamped then.
            if k > 0 {
                w.publish(sample(at(k - 1), [x(k - 1), 0.0]));
            }
            assert!(p.read_state(at(k), &mut q, &mut qd), "cycle {k}");
            cycle(&mut p, k);
        }
        // A sample stamped 15 cycles back at that cycle's command is tracking: the newest
        // command (x(39), 0.063 rad away) and the oldest kept (x(0), 0.11 rad away) are not the
        // one in force. Between two sends, the earlier one is in force.
        for stamp in [at(25), at(25) + 0.5 * T] {
            w.publish(sample(stamp, [x(25), 0.0]));
            assert!(p.read_state(at(40), &mut q, &mut qd), "stamped {stamp}: a tracking fault");
        }
        cycle(&mut p, 40);
        // max_age (0.1 s): a sample 99 ms old is fresh, ...
        let now = at(41);
        w.publish(sample(now - 0.099, [x(21), 0.0]));
        assert!(p.read_state(now, &mut q, &mut qd), "99 ms old: stale");
        cycle(&mut p, 41);
        // ... one 101 ms old is stale: the port brakes.
        let now = at(42);
        w.publish(sample(now - 0.101, [x(21), 0.0]));
        assert!(!p.read_state(now, &mut q, &mut qd), "101 ms old: fresh");
        assert_eq!(p.counters().stale_states.load(Ordering::Relaxed), 1);
        assert_eq!(p.counters().tracking_faults.load(Ordering::Relaxed), 0);
        p.send_command(now, None);
        let b = rx.try_recv().unwrap().q[0];
        assert!(b > x(41) && b - x(41) < V * T, "braking from x(41): step {}", b - x(41));
        // The same stamp as before at a much older command's value (x(0)'s, 0.11 rad from the
        // one in force): a tracking fault.
        w.publish(sample(at(25), [x(0), 0.0]));
        assert!(!p.read_state(at(43), &mut q, &mut qd), "0.11 rad off: no tracking fault");
        assert_eq!(p.counters().tracking_faults.load(Ordering::Relaxed), 1);
    }
}
