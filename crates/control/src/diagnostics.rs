//! The per-cycle diagnostics record: every per-cycle column of docs/scenarios.md, "Outputs",
//! that the controller knows (the simulator adds its ground truth). Fixed size,
//! written in place every step.

use nalgebra::Vector3;
use tandem_model::MAX_DOF;
use tandem_sns::Status;

use crate::head::{HeadRejection, HeadStatus};
use crate::params::Mode;
use crate::sphere::SphereDecision;

/// The most control points a controller takes.
pub const MAX_CONTROL_POINTS: usize = 32;

/// Conditions of a step, as bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepStatus(u16);

impl StepStatus {
    /// The head is lost beyond the grace period: stopped.
    pub const HEAD_LOST: StepStatus = StepStatus(1);
    /// No usable head sample; the last valid target is kept.
    pub const HEAD_HOLDING: StepStatus = StepStatus(1 << 1);
    /// Depth data missing or older than `depth_max_age`: monitored stop.
    pub const DEPTH_STALE: StepStatus = StepStatus(1 << 2);
    /// The depth frames were rejected (wrong count or size for the engine).
    pub const DEPTH_REJECTED: StepStatus = StepStatus(1 << 3);
    /// The robot state was not finite: braking from the last valid state.
    pub const BAD_ROBOT_STATE: StepStatus = StepStatus(1 << 4);
    /// A joint's box had to brake (a bound tightened faster than the joint can follow).
    pub const BOX_BRAKING: StepStatus = StepStatus(1 << 5);
    /// A joint is outside its position limits and is brought back.
    pub const OUTSIDE_LIMITS: StepStatus = StepStatus(1 << 6);
    /// The solver could not serve the first task (C5: the braking command was sent, or with
    /// nothing perceived within ρ the command nearest to the task's drift), or failed (the
    /// braking command), or C5's braking latch holds (braking to rest with a body near).
    pub const SOLVER_FALLBACK: StepStatus = StepStatus(1 << 7);

    /// The port's command guard replaced the command by braking (docs/controller.md, "The
    /// guard at the port"); set by the port that sent the command.
    pub const GUARD_BRAKED: StepStatus = StepStatus(1 << 8);

    const NAMES: [(StepStatus, &'static str); 9] = [
        (Self::HEAD_LOST, "head_lost"),
        (Self::HEAD_HOLDING, "head_holding"),
        (Self::DEPTH_STALE, "depth_stale"),
        (Self::DEPTH_REJECTED, "depth_rejected"),
        (Self::BAD_ROBOT_STATE, "bad_robot_state"),
        (Self::BOX_BRAKING, "box_braking"),
        (Self::OUTSIDE_LIMITS, "outside_limits"),
        (Self::SOLVER_FALLBACK, "solver_fallback"),
        (Self::GUARD_BRAKED, "guard_braked"),
    ];

    /// No condition.
    pub const fn empty() -> StepStatus {
        StepStatus(0)
    }
    /// Whether every bit of `other` is set.
    pub fn contains(self, other: StepStatus) -> bool {
        self.0 & other.0 == other.0
    }
    /// Whether no bit is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// The raw bits.
    pub fn bits(self) -> u16 {
        self.0
    }
    /// The names of the set conditions.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES.into_iter().filter(move |(b, _)| self.contains(*b)).map(|(_, n)| n)
    }
}

impl std::ops::BitOr for StepStatus {
    type Output = StepStatus;
    fn bitor(self, rhs: StepStatus) -> StepStatus {
        StepStatus(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for StepStatus {
    fn bitor_assign(&mut self, rhs: StepStatus) {
        self.0 |= rhs.0;
    }
}

/// One cycle's record (SI units, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// Controller time (s).
    pub t: f64,
    /// Conditions of the step.
    pub status: StepStatus,
    /// The mode in effect (stop while the head is lost).
    pub mode: Mode,
    /// The mode the operator chose.
    pub requested_mode: Mode,
    /// The head input's state.
    pub head_status: HeadStatus,
    /// Why the latest head sample was not used, if it was not.
    pub head_rejection: Option<HeadRejection>,
    /// Algorithm 1's decision for the sample accepted this cycle.
    pub sphere: Option<SphereDecision>,
    /// The last accepted head position and line of sight (raw).
    pub head_raw: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The head point the task is built from, after the task limit check (`p̄_s`).
    pub head_used: Option<Vector3<f64>>,
    /// The target `p_eed`.
    pub target: Vector3<f64>,
    /// The end-effector position.
    pub ee_position: Vector3<f64>,
    /// `p_eed − p_ee`.
    pub position_error: Vector3<f64>,
    /// The pointing angle θ (rad) (None without a head reference).
    pub theta: Option<f64>,
    /// The pointing error `e_rp = cos θ_d − cos θ` (8).
    pub pointing_error: Option<f64>,
    /// `θ_d` (rad).
    pub theta_d: f64,
    /// The end-effector reaction magnitude `v(p_ee)` (13) (m/s).
    pub ee_reaction: f64,
    /// The task speed `v_k` (19) (m/s).
    pub speed: f64,
    /// Number of control points.
    pub n_points: usize,
    /// Clearance of each control point (m): ∞ when nothing is within ρ, NaN when no fresh depth.
    pub d_min: [f64; MAX_CONTROL_POINTS],
    /// Risk `f` (21) of each control point.
    pub risk: [f64; MAX_CONTROL_POINTS],
    /// World position of each control point.
    pub control_point: [Vector3<f64>; MAX_CONTROL_POINTS],
    /// The nearest obstacle point of each control point (None when nothing is within ρ or no
    /// fresh depth).
    pub nearest: [Option<Vector3<f64>>; MAX_CONTROL_POINTS],
    /// The end-effector's repulsion velocity `v(p_ee) ū_mean` of (10)/(13) (m/s).
    pub ee_repulsion: Vector3<f64>,
    /// Number of joints.
    pub n: usize,
    /// Per joint, the bound scaling `1 − f` (the smaller of both directions).
    pub scale: [f64; MAX_DOF],
    /// The risk-shaped velocity bounds (23) of each joint (0 in a monitored stop).
    pub v_lower: [f64; MAX_DOF],
    /// The risk-shaped velocity bounds (23) of each joint.
    pub v_upper: [f64; MAX_DOF],
    /// The acceleration box handed to the solver.
    pub box_lower: [f64; MAX_DOF],
    /// The acceleration box handed to the solver.
    pub box_upper: [f64; MAX_DOF],
    /// Joint positions the step was given.
    pub q: [f64; MAX_DOF],
    /// Joint velocities the step was given.
    pub qd: [f64; MAX_DOF],
    /// The commanded acceleration.
    pub qdd: [f64; MAX_DOF],
    /// Scale of the position task `s₁`.
    pub s1: f64,
    /// Scale of the pointing objective `s₂`.
    pub s2: f64,
    /// Number of saturated joints.
    pub saturated: usize,
    /// The solver's status.
    pub sns_status: Option<Status>,
    /// The smallest clearance of any control point (m) (∞ when nothing within ρ).
    pub min_clearance: f64,
    /// ISO/TS 15066 protective separation distance at the current tool speed (m).
    pub ssm_protective_distance: f64,
    /// `min_clearance − S_p` (m): negative when SSM would stop the robot.
    pub ssm_margin: f64,
    /// The SSM speed limit at the current clearance (m/s).
    pub ssm_speed_limit: f64,
}

impl Diagnostics {
    /// How far the pointing is outside the relaxed cone, `max(0, θ − θ_d)` (rad); None without
    /// a head reference.
    pub fn pointing_excess(&self) -> Option<f64> {
        self.theta.map(|theta| (theta - self.theta_d).max(0.0))
    }
}

impl Default for Diagnostics {
    fn default() -> Self {
        Diagnostics {
            t: 0.0,
            status: StepStatus::empty(),
            mode: Mode::Stop,
            requested_mode: Mode::Stop,
            head_status: HeadStatus::Lost,
            head_rejection: None,
            sphere: None,
            head_raw: None,
            head_used: None,
            target: Vector3::zeros(),
            ee_position: Vector3::zeros(),
            position_error: Vector3::zeros(),
            theta: None,
            pointing_error: None,
            theta_d: 0.0,
            ee_reaction: 0.0,
            speed: 0.0,
            n_points: 0,
            d_min: [f64::INFINITY; MAX_CONTROL_POINTS],
            risk: [0.0; MAX_CONTROL_POINTS],
            control_point: [Vector3::zeros(); MAX_CONTROL_POINTS],
            nearest: [None; MAX_CONTROL_POINTS],
            ee_repulsion: Vector3::zeros(),
            n: 0,
            scale: [1.0; MAX_DOF],
            v_lower: [0.0; MAX_DOF],
            v_upper: [0.0; MAX_DOF],
            box_lower: [0.0; MAX_DOF],
            box_upper: [0.0; MAX_DOF],
            q: [0.0; MAX_DOF],
            qd: [0.0; MAX_DOF],
            qdd: [0.0; MAX_DOF],
            s1: 0.0,
            s2: 0.0,
            saturated: 0,
            sns_status: None,
            min_clearance: f64::INFINITY,
            ssm_protective_distance: 0.0,
            ssm_margin: f64::INFINITY,
            ssm_speed_limit: 0.0,
        }
    }
}
