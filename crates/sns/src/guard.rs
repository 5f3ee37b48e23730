//! The command guard: the last line before a joint position command leaves a robot port
//! (docs/controller.md, "The guard at the port"; docs/controller.md "The guard at the port", (G1)–(G4)).
//!
//! The guard sees only the stream of commands it let out, never a measurement: with `p_k` the
//! last command sent, `w_k = p_k − p_{k−1}` its step, `T` the period and per joint the limits
//! `[q_min, q_max]`, `V`, `A` ([`JointBounds`]), a proposal `x` passes when, for every joint,
//!
//! * (G1) `x` is finite and `q_min ≤ x ≤ q_max` (a command already outside — a robot started
//!   outside its limits — may stay where it is or move inward, never outward);
//! * (G2) `|x − p_k| ≤ V·T` (velocity bound of the previous command);
//! * (G3) `|x − 2p_k + p_{k−1}| ≤ A·T²` (acceleration bound: the second difference);
//! * (G4) from `x` the stream can still stop inside the limits by braking at `A`:
//!   `x + D(x − p_k) ≤ q_max` (and the mirror), `D(w) = m|w| − c·m(m+1)/2`, `c = A·T²`,
//!   `m = ⌊|w|/c⌋`: the distance the braking steps `|w| − c, |w| − 2c, …, 0` still cover.
//!
//! Otherwise **every joint brakes**: `p_{k+1} = p_k + sign(w_k)·max(|w_k| − c, 0)`, the
//! hardest deceleration (G3) allows, from the previous *command*. Braking from a stream that
//! satisfied (G1)–(G4) satisfies them again, so by induction no command that leaves the guard
//! breaks a bound, whatever it was proposed; a braking stream reaches rest within
//! `⌈V/(A·T)⌉` cycles and then holds. The checks allow a rounding slack of `1e-9` relative
//! (plus `1e-12` absolute), far below any physical effect.
//!
//! The guard starts (and re-starts, after a port re-synchronises to the robot) from a state
//! given by [`CommandGuard::reset`]. It never allocates.

use crate::bounds::JointBounds;
use crate::problem::MAX_JOINTS;

/// Relative rounding slack of the checks.
const SLACK_REL: f64 = 1e-9;
/// Absolute rounding slack of the checks (rad).
const SLACK_ABS: f64 = 1e-12;

/// Which bound a proposal broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Breach {
    /// Wrong number of joints, NaN or infinite.
    Malformed,
    /// Outside the position limits (G1).
    Position,
    /// Farther than `V·T` from the previous command (G2).
    Velocity,
    /// Second difference beyond `A·T²` (G3).
    Acceleration,
    /// Too fast to stop inside the limits (G4).
    Viability,
    /// No proposal this cycle (the command source missed it).
    Missing,
}

impl Breach {
    /// A short name (diagnostics, logs).
    pub fn name(self) -> &'static str {
        match self {
            Breach::Malformed => "malformed",
            Breach::Position => "position",
            Breach::Velocity => "velocity",
            Breach::Acceleration => "acceleration",
            Breach::Viability => "viability",
            Breach::Missing => "missing",
        }
    }
}

/// Why the guard braked: the first joint found breaking a bound, and which.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GuardBreach {
    /// Joint index (0 for a malformed or missing proposal).
    pub joint: usize,
    /// The bound.
    pub kind: Breach,
}

/// What the guard did with a proposal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Sent as proposed.
    Passed,
    /// Replaced by the braking command.
    Braked(GuardBreach),
}

impl Verdict {
    /// Whether the guard replaced a proposal (a bound breach or a malformed one): what
    /// [`GuardStats::interventions`] counts. A cycle without a proposal ([`Breach::Missing`])
    /// brakes too, but is the step's own fallback, not the guard correcting a command.
    pub fn is_intervention(&self) -> bool {
        matches!(self, Verdict::Braked(b) if b.kind != Breach::Missing)
    }
}

/// Counters of a guard.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GuardStats {
    /// Commands that left the guard.
    pub commands: u64,
    /// Proposals the guard replaced by braking (a cycle without a proposal brakes too, but
    /// is not counted here).
    pub interventions: u64,
    /// Re-starts from a state ([`CommandGuard::reset`]).
    pub resets: u64,
    /// The latest breach.
    pub last_breach: Option<GuardBreach>,
}

/// Why a guard cannot be made or re-started.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GuardError {
    /// More joints than the guard holds, or slices of different lengths.
    #[error("{got} joints (the guard holds 1..={MAX_JOINTS}, all slices of one length)")]
    Joints {
        /// The length given.
        got: usize,
    },
    /// A joint's limits are not finite, ordered and positive.
    #[error("joint {joint}: limits must be finite, q_min ≤ q_max, V > 0, A > 0")]
    Limits {
        /// Joint index.
        joint: usize,
    },
    /// The period is not finite and positive.
    #[error("period {0} s must be finite and positive")]
    Period(f64),
    /// A state to re-start from is not finite.
    #[error("joint {joint}: the state to start from is not finite")]
    State {
        /// Joint index.
        joint: usize,
    },
    /// A command was asked for before any state was given.
    #[error("the guard has no state yet (reset it from the robot first)")]
    NotStarted,
}

/// The command guard of one robot port (module doc).
#[derive(Debug, Clone)]
pub struct CommandGuard {
    n: usize,
    limits: [JointBounds; MAX_JOINTS],
    period: f64,
    last: [f64; MAX_JOINTS],
    step: [f64; MAX_JOINTS],
    started: bool,
    stats: GuardStats,
}

fn slack(x: f64) -> f64 {
    x * SLACK_REL + SLACK_ABS
}

/// `D(w)` of (G4): the distance still covered by braking steps from a step of length `w ≥ 0`
/// with the per-step decrement `c > 0`.
pub fn braking_distance(w: f64, c: f64) -> f64 {
    let w = w.abs();
    let m = (w / c).floor();
    m * w - c * m * (m + 1.0) / 2.0
}

impl CommandGuard {
    /// A guard for joints with `limits` at `period` (s); it needs a [`Self::reset`] before the
    /// first command.
    pub fn new(limits: &[JointBounds], period: f64) -> Result<Self, GuardError> {
        let n = limits.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(GuardError::Joints { got: n });
        }
        for (joint, l) in limits.iter().enumerate() {
            let ok = l.q_min.is_finite()
                && l.q_max.is_finite()
                && l.q_min <= l.q_max
                && l.v_max.is_finite()
                && l.v_max > 0.0
                && l.a_max.is_finite()
                && l.a_max > 0.0;
            if !ok {
                return Err(GuardError::Limits { joint });
            }
        }
        if !(period.is_finite() && period > 0.0) {
            return Err(GuardError::Period(period));
        }
        let mut all = [limits[0]; MAX_JOINTS];
        all[..n].copy_from_slice(limits);
        Ok(CommandGuard {
            n,
            limits: all,
            period,
            last: [0.0; MAX_JOINTS],
            step: [0.0; MAX_JOINTS],
            started: false,
            stats: GuardStats::default(),
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// The period (s).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The limits of joint `j`.
    pub fn limits(&self, j: usize) -> &JointBounds {
        &self.limits[j]
    }

    /// Whether a state was given.
    pub fn is_started(&self) -> bool {
        self.started
    }

    /// The counters.
    pub fn stats(&self) -> &GuardStats {
        &self.stats
    }

    /// The last command that left (`p_k`).
    pub fn command(&self) -> &[f64] {
        &self.last[..self.n]
    }

    /// The velocity of the last command, `w_k / T`, into `out`.
    pub fn velocity(&self, out: &mut [f64]) {
        for (j, v) in out.iter_mut().enumerate().take(self.n) {
            *v = self.step[j] / self.period;
        }
    }

    /// Whether the last command stood still (`w_k = 0` for every joint).
    pub fn at_rest(&self) -> bool {
        self.step[..self.n].iter().all(|w| *w == 0.0)
    }

    /// Re-starts the stream at position `q` moving at `qd` (a port's (re-)synchronisation to
    /// the robot). The velocity is limited to `±V` and then, toward a near limit, to what can
    /// still stop inside it (G4); a position outside the limits is kept (commands then only
    /// move inward).
    pub fn reset(&mut self, q: &[f64], qd: &[f64]) -> Result<(), GuardError> {
        if q.len() != self.n || qd.len() != self.n {
            return Err(GuardError::Joints { got: q.len().min(qd.len()) });
        }
        if let Some(joint) = (0..self.n).find(|&j| !(q[j].is_finite() && qd[j].is_finite())) {
            return Err(GuardError::State { joint });
        }
        for j in 0..self.n {
            let l = self.limits[j];
            let vt = l.v_max * self.period;
            let c = l.a_max * self.period * self.period;
            let w = (qd[j] * self.period).clamp(-vt, vt);
            let room = if w >= 0.0 { l.q_max - q[j] } else { q[j] - l.q_min };
            self.step[j] = w.signum() * viable_step(w.abs(), c, room.max(0.0));
            self.last[j] = q[j];
        }
        self.started = true;
        self.stats.resets += 1;
        Ok(())
    }

    /// Changes the period (a port following its robot's cycle), keeping the velocity of the
    /// last command.
    pub fn set_period(&mut self, period: f64) -> Result<(), GuardError> {
        if !(period.is_finite() && period > 0.0) {
            return Err(GuardError::Period(period));
        }
        if period != self.period {
            let mut qd = [0.0; MAX_JOINTS];
            self.velocity(&mut qd);
            let q = self.last;
            self.period = period;
            if self.started {
                let resets = self.stats.resets;
                self.reset(&q[..self.n], &qd[..self.n])?;
                self.stats.resets = resets;
            }
        }
        Ok(())
    }

    /// Admits the proposal `x` (or, with `None`, none: the source missed the cycle) and returns
    /// what leaves — the proposal or the braking command — with the verdict.
    pub fn admit(&mut self, x: Option<&[f64]>) -> Result<(&[f64], Verdict), GuardError> {
        if !self.started {
            return Err(GuardError::NotStarted);
        }
        let verdict = match x {
            None => Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Missing }),
            Some(x) => match self.check(x) {
                None => Verdict::Passed,
                Some(b) => Verdict::Braked(b),
            },
        };
        for j in 0..self.n {
            let next = match (verdict, x) {
                (Verdict::Passed, Some(x)) => x[j],
                _ => {
                    let c = self.limits[j].a_max * self.period * self.period;
                    let w = self.step[j];
                    self.last[j] + w.signum() * (w.abs() - c).max(0.0)
                }
            };
            self.step[j] = next - self.last[j];
            self.last[j] = next;
        }
        self.stats.commands += 1;
        if let Verdict::Braked(b) = verdict
            && b.kind != Breach::Missing
        {
            self.stats.interventions += 1;
            self.stats.last_breach = Some(b);
        }
        Ok((&self.last[..self.n], verdict))
    }

    /// The first bound `x` breaks, if any.
    fn check(&self, x: &[f64]) -> Option<GuardBreach> {
        if x.len() != self.n {
            return Some(GuardBreach { joint: 0, kind: Breach::Malformed });
        }
        for j in 0..self.n {
            let l = &self.limits[j];
            let (p, w) = (self.last[j], self.step[j]);
            let vt = l.v_max * self.period;
            let c = l.a_max * self.period * self.period;
            let breach = |kind| Some(GuardBreach { joint: j, kind });
            if !x[j].is_finite() {
                return breach(Breach::Malformed);
            }
            let w_next = x[j] - p;
            if w_next.abs() > vt + slack(vt) {
                return breach(Breach::Velocity);
            }
            if (w_next - w).abs() > c + slack(c) {
                return breach(Breach::Acceleration);
            }
            let (lo, hi) = (l.q_min.min(p), l.q_max.max(p));
            let pos_slack = slack(hi.abs().max(lo.abs()));
            if x[j] < lo - pos_slack || x[j] > hi + pos_slack {
                return breach(Breach::Position);
            }
            let stop = braking_distance(w_next, c);
            let reach = if w_next >= 0.0 { x[j] + stop - hi } else { lo - (x[j] - stop) };
            if reach > pos_slack + slack(stop) {
                return breach(Breach::Viability);
            }
        }
        None
    }
}

/// The largest step `≤ w` whose braking distance `D` (G4) fits in `room`.
fn viable_step(w: f64, c: f64, room: f64) -> f64 {
    if braking_distance(w, c) <= room {
        return w;
    }
    // `D` is continuous and non-decreasing in the step: bisect.
    let (mut lo, mut hi) = (0.0, w);
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if braking_distance(mid, c) <= room { lo = mid } else { hi = mid }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: JointBounds = JointBounds { q_min: -1.0, q_max: 1.0, v_max: 2.0, a_max: 10.0 };
    const T: f64 = 0.01;

    fn guard(q: f64, qd: f64) -> CommandGuard {
        let mut g = CommandGuard::new(&[LIM], T).unwrap();
        g.reset(&[q], &[qd]).unwrap();
        g
    }

    #[test]
    fn braking_distance_is_the_sum_of_the_braking_steps() {
        for &(w, c) in &[(0.0, 0.1), (0.05, 0.1), (0.25, 0.1), (2.5e-3, 1e-3), (0.3, 0.1)] {
            let (mut left, mut sum): (f64, f64) = (w, 0.0);
            while left > 0.0 {
                left = (left - c).max(0.0);
                sum += left;
            }
            assert!((braking_distance(w, c) - sum).abs() < 1e-12, "w {w} c {c}");
        }
    }

    #[test]
    fn a_smooth_proposal_passes_unchanged() {
        let mut g = guard(0.0, 0.0);
        let c = LIM.a_max * T * T;
        let (out, v) = g.admit(Some(&[0.5 * c])).unwrap();
        assert_eq!((out[0], v), (0.5 * c, Verdict::Passed));
    }

    #[test]
    fn each_bound_is_named_and_the_answer_brakes_from_the_previous_command() {
        let c = LIM.a_max * T * T;
        // Velocity: a jump of 2 V T.
        let mut g = guard(0.0, 1.0);
        let (out, v) = g.admit(Some(&[2.0 * LIM.v_max * T])).unwrap();
        assert_eq!(v, Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Velocity }));
        // Moving at 1 rad/s = 0.01 per step: braking takes c off the step.
        assert!((out[0] - (0.01 - c)).abs() < 1e-15, "{}", out[0]);
        // Acceleration: from rest to a step of 2c.
        let mut g = guard(0.0, 0.0);
        let v = g.admit(Some(&[2.0 * c])).unwrap().1;
        assert_eq!(v, Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Acceleration }));
        // Position: outside the limit.
        let mut g = guard(1.0, 0.0);
        let v = g.admit(Some(&[1.0 + 0.5 * c])).unwrap().1;
        assert_eq!(v, Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Position }));
        // Viability: at full speed 0.05 rad from the limit (stopping needs ≈ 0.19 rad).
        let mut g = guard(0.95, LIM.v_max);
        let room = 1.0 - 0.95;
        assert!(g.step[0] < LIM.v_max * T, "reset limits the step to what can stop");
        assert!(braking_distance(g.step[0], c) <= room + 1e-12);
        let w = g.step[0];
        let v = g.admit(Some(&[0.95 + w])).unwrap().1;
        assert_eq!(v, Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Viability }));
        // NaN, wrong length, missing.
        let mut g = guard(0.0, 0.0);
        let kind = |v| match v {
            Verdict::Braked(b) => b.kind,
            Verdict::Passed => panic!("passed"),
        };
        assert_eq!(kind(g.admit(Some(&[f64::NAN])).unwrap().1), Breach::Malformed);
        assert_eq!(kind(g.admit(Some(&[0.0, 0.0])).unwrap().1), Breach::Malformed);
        assert_eq!(kind(g.admit(None).unwrap().1), Breach::Missing);
        assert_eq!(g.stats().interventions, 2, "a missing proposal is not an intervention");
        assert_eq!(g.command(), &[0.0]);
    }

    #[test]
    fn braking_reaches_rest_inside_the_limits_and_holds() {
        // Full speed toward the upper limit, from as close as is still viable.
        let c = LIM.a_max * T * T;
        let w = LIM.v_max * T;
        let q = 1.0 - braking_distance(w, c);
        let mut g = guard(q, LIM.v_max);
        assert_eq!(g.step[0], w);
        let bound = (LIM.v_max / (LIM.a_max * T)).ceil() as usize;
        for k in 0..bound + 5 {
            let out = g.admit(None).unwrap().0[0];
            assert!(out <= 1.0 + 1e-12, "cycle {k}: {out}");
        }
        assert!(g.at_rest());
        assert!((g.command()[0] - 1.0).abs() < 1e-9, "stops at the limit: {}", g.command()[0]);
    }

    #[test]
    fn a_command_outside_the_limits_may_only_move_inward() {
        let mut g = guard(1.2, 0.0);
        let c = LIM.a_max * T * T;
        assert_eq!(g.admit(Some(&[1.2 + 0.1 * c])).unwrap().1.clone(), {
            Verdict::Braked(GuardBreach { joint: 0, kind: Breach::Position })
        });
        assert_eq!(g.admit(Some(&[1.2 - 0.5 * c])).unwrap().1, Verdict::Passed);
    }

    #[test]
    fn a_period_change_keeps_the_velocity() {
        let mut g = guard(0.0, 1.0);
        g.set_period(0.001).unwrap();
        let mut v = [0.0];
        g.velocity(&mut v);
        assert!((v[0] - 1.0).abs() < 1e-12);
        assert_eq!(g.admit(Some(&[0.001])).unwrap().1, Verdict::Passed);
    }

    #[test]
    fn bad_construction_and_state_are_typed_errors() {
        assert_eq!(CommandGuard::new(&[], T).err(), Some(GuardError::Joints { got: 0 }));
        let bad = JointBounds { v_max: 0.0, ..LIM };
        assert_eq!(CommandGuard::new(&[LIM, bad], T).err(), Some(GuardError::Limits { joint: 1 }));
        assert!(matches!(CommandGuard::new(&[LIM], f64::NAN), Err(GuardError::Period(_))));
        let mut g = CommandGuard::new(&[LIM], T).unwrap();
        assert_eq!(g.admit(Some(&[0.0])).err(), Some(GuardError::NotStarted));
        assert_eq!(g.reset(&[f64::NAN], &[0.0]), Err(GuardError::State { joint: 0 }));
    }
}
