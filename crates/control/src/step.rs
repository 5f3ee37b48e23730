//! The controller step (`docs/equations.md` (1)–(28) assembled): a pure function of the
//! controller's state, this cycle's inputs and the parameters, run every `T`. It never allocates,
//! never panics and never commands a non-finite or out-of-bounds motion.
//!
//! Inputs (ports): the robot state `(q, q̇)`, the latest head sample, the latest processed
//! depth frames with their time stamp, and the operator's commands (set between steps with
//! [`Controller::set_mode`], [`Controller::set_theta_d`], [`Controller::set_params`]).
//! Outputs: the next joint position command (with its velocity and acceleration) and a
//! [`Diagnostics`] record.

use nalgebra::{Matrix3, SMatrix, Vector3};
use tandem_depth::{Ball, DepthImage, DistanceEngine, DistanceParams, PointDistance};
use tandem_model::{JointKind, KinematicsData, MAX_DOF, RobotModel, forward_kinematics};
use tandem_sns::{
    BoxStatus, FixedProblem, FixedWorkspace, InfeasibleCommand, JointBounds, JointBox, MAX_JOINTS,
    SolverOptions, Status, shape_acceleration_box, solve,
};

use crate::avoidance::RiskBounds;
use crate::diagnostics::{Diagnostics, MAX_CONTROL_POINTS, StepStatus};
use crate::head::{HeadFilter, HeadSample, HeadStatus};
use crate::params::{ControllerParams, Mode, ParamError};
use crate::sphere::{SphereDecision, clamp_into_sphere, task_limit_check};
use crate::ssm;
use crate::tasks::{
    Pointing, circle_target, follow_target, nominal_velocity, pointing_axis, repulsion,
    speed_profile, task_acceleration,
};

/// Why a controller cannot be built, or a step not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// The robot description lacks what control needs.
    #[error("robot model: {0}")]
    Model(String),
    /// A parameter is out of range.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The robot state has the wrong length.
    #[error("robot state has {got} joints, the model {expected}")]
    StateLength {
        /// The model's joints.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The robot state is not finite and no earlier valid state exists to brake from.
    #[error("robot state is not finite and there is no earlier valid state to brake from")]
    NoValidState,
}

/// The latest processed depth frames (one per camera of the engine) and their time stamp.
#[derive(Clone, Copy)]
pub struct DepthInput<'a> {
    /// `frames(k)` from camera `k` of the engine, robot and speckle already removed.
    pub frames: &'a [&'a DepthImage],
    /// When the frames were captured (s) (the controller's clock).
    pub stamp: f64,
}

/// How the controller senses obstacles.
#[derive(Debug, Clone)]
pub enum Perception {
    /// Depth cameras: distances every cycle; stale or missing data → monitored stop.
    Depth(DistanceEngine),
    /// No obstacle sensing at all (kinematic tests, dry runs away from people). Never use it
    /// near a person.
    Disabled,
}

/// One cycle's inputs.
#[derive(Clone, Copy)]
pub struct StepInput<'a> {
    /// Controller time (s).
    pub t: f64,
    /// Joint positions (measured, or the last command for a position-controlled robot).
    pub q: &'a [f64],
    /// Joint velocities.
    pub qd: &'a [f64],
    /// The latest head sample, however old.
    pub head: Option<&'a HeadSample>,
    /// The latest processed depth frames, however old.
    pub depth: Option<DepthInput<'a>>,
}

/// One cycle's command: the state to reach at the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutput {
    /// Joint positions to command, `q + q̇T + ½q̈T²`.
    pub q: [f64; MAX_DOF],
    /// Joint velocities at the next sample, `q̇ + q̈T`.
    pub qd: [f64; MAX_DOF],
    /// The commanded acceleration `q̈_com` (28).
    pub qdd: [f64; MAX_DOF],
    /// Number of joints.
    pub n: usize,
}

impl StepOutput {
    /// The joint position command.
    pub fn q(&self) -> &[f64] {
        &self.q[..self.n]
    }
    /// The velocity at the next sample.
    pub fn qd(&self) -> &[f64] {
        &self.qd[..self.n]
    }
    /// The commanded acceleration.
    pub fn qdd(&self) -> &[f64] {
        &self.qdd[..self.n]
    }
}

/// The head pose that last passed the task limit check: the point `p̄_s` the task is built
/// from, and the head rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct HeadReference {
    p: Vector3<f64>,
    r: Matrix3<f64>,
}

/// The controller: model, parameters, workspaces (allocated once) and state.
pub struct Controller {
    model: RobotModel,
    params: ControllerParams,
    theta_d: f64,
    perception: Perception,
    solver: SolverOptions,
    kin: KinematicsData,
    problem: FixedProblem,
    workspace: FixedWorkspace,
    limits: [JointBounds; MAX_DOF],
    boxes: [JointBox; MAX_DOF],
    velocity_bounds: [(f64, f64); MAX_DOF],
    depth_points: Vec<Ball>,
    distances: Vec<PointDistance>,
    ee_point: usize,
    /// `ControlPoint::moved_by` of each control point (C12).
    moved_by: Vec<usize>,
    risk: RiskBounds,
    // State.
    head: HeadFilter,
    requested_mode: Mode,
    reference: Option<HeadReference>,
    target: Option<Vector3<f64>>,
    held_z_d: Option<Vector3<f64>>,
    /// The arm's reach from the shoulder, [`tandem_model::reach`] \[m\].
    reach: f64,
    circle_start: f64,
    speed: f64,
    /// The previous command `(q, q̇)`: what a braking step integrates from.
    last_command: Option<([f64; MAX_DOF], [f64; MAX_DOF])>,
    /// C5: the first task was infeasible with a body near, and the arm brakes until it is at
    /// rest or nothing is near.
    braking_latch: bool,
    diagnostics: Diagnostics,
    output: StepOutput,
}

/// The index of the control point `params.ee_point` names (checked by
/// [`ControllerParams::validate_for`]).
fn ee_point_index(model: &RobotModel, params: &ControllerParams) -> usize {
    model.control_points.iter().position(|c| c.name == params.ee_point).unwrap_or(0)
}

/// A position limit the box shaping can take for a joint without one (continuous joints).
const UNLIMITED_POSITION: f64 = 1e6;

/// Joint speed below which C5's braking latch counts the arm at rest \[rad/s\] (or m/s).
const AT_REST: f64 = 1e-3;

/// How far inside the arm's reach a follow or circle target is kept \[m\] (docs/controller.md,
/// "Singularities"): off the stretched, singular pose.
pub const REACH_MARGIN: f64 = 0.05;

impl Controller {
    /// A controller for `model` with `params` and the obstacle sensing `perception`.
    pub fn new(
        model: RobotModel,
        params: ControllerParams,
        perception: Perception,
    ) -> Result<Self, ControlError> {
        params.validate_for(&model)?;
        model.check_limits_for_control().map_err(|e| ControlError::Model(e.to_string()))?;
        let n = model.dof();
        if n > MAX_JOINTS {
            return Err(ControlError::Model(format!(
                "{n} joints; the real-time solver takes at most {MAX_JOINTS}"
            )));
        }
        if model.control_points.len() > MAX_CONTROL_POINTS {
            return Err(ControlError::Model(format!(
                "{} control points; at most {MAX_CONTROL_POINTS}",
                model.control_points.len()
            )));
        }
        let problem = FixedProblem::new(n).map_err(|e| ControlError::Model(e.to_string()))?;
        let workspace = FixedWorkspace::new(&problem);
        let mut limits = [JointBounds { q_min: 0.0, q_max: 0.0, v_max: 1.0, a_max: 1.0 }; MAX_DOF];
        for (j, joint) in model.joints.iter().enumerate() {
            let l = &joint.limits;
            limits[j] = JointBounds {
                q_min: l.lower.max(-UNLIMITED_POSITION),
                q_max: l.upper.min(UNLIMITED_POSITION),
                v_max: l.velocity,
                a_max: l.acceleration,
            };
        }
        let ncp = model.control_points.len();
        let ee_point = ee_point_index(&model, &params);
        let kin = KinematicsData::new(&model);
        let reach = tandem_model::reach(&model);
        let theta_d = params.theta_d_deg.to_radians();
        let requested_mode = params.mode;
        Ok(Controller {
            kin,
            theta_d,
            perception,
            solver: SolverOptions { rank_tol: params.rank_tolerance, ..SolverOptions::default() },
            problem,
            workspace,
            limits,
            boxes: [JointBox { lower: 0.0, upper: 0.0, brake: 0.0, status: BoxStatus::Ok };
                MAX_DOF],
            velocity_bounds: [(0.0, 0.0); MAX_DOF],
            depth_points: vec![Ball { p_world: Vector3::zeros(), radius: 0.0 }; ncp],
            distances: vec![PointDistance::default(); ncp],
            ee_point,
            moved_by: model.control_points.iter().map(|c| c.moved_by()).collect(),
            risk: RiskBounds::default(),
            head: HeadFilter::default(),
            requested_mode,
            reference: None,
            target: None,
            held_z_d: None,
            reach,
            circle_start: 0.0,
            speed: 0.0,
            last_command: None,
            braking_latch: false,
            diagnostics: Diagnostics::default(),
            output: StepOutput { n, ..StepOutput::default() },
            model,
            params,
        })
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The parameters in force.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// The joint limits the controller keeps (position, velocity, acceleration; a continuous
    /// joint's position range is ±10⁶ rad): what every port's command guard checks.
    pub fn joint_limits(&self) -> &[JointBounds] {
        &self.limits[..self.model.dof()]
    }

    /// The last cycle's diagnostics record.
    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diagnostics
    }

    /// The last cycle's kinematics (at the state the step was given).
    pub fn kinematics(&self) -> &KinematicsData {
        &self.kin
    }

    /// The last cycle's distances, one per control point.
    pub fn distances(&self) -> &[PointDistance] {
        &self.distances
    }

    /// The mode the operator asked for (the effective mode can be stop while the head is
    /// lost).
    pub fn requested_mode(&self) -> Mode {
        self.requested_mode
    }

    /// Switches mode at time `t`, effective next cycle. Entering circle starts its path
    /// parameter at 0; entering stop freezes the target where it is.
    pub fn set_mode(&mut self, mode: Mode, t: f64) {
        if mode == Mode::Circle && self.requested_mode != Mode::Circle {
            self.circle_start = t;
        }
        self.requested_mode = mode;
    }

    /// Sets the relaxed pointing half-angle `θ_d` (deg); rejected outside [0, 180].
    pub fn set_theta_d(&mut self, theta_d_deg: f64) -> Result<(), ParamError> {
        let mut p = self.params.clone();
        p.theta_d_deg = theta_d_deg;
        self.set_params(p)
    }

    /// Replaces the parameters (validated first; on error nothing changes), effective at the
    /// next step. The commanded acceleration stays inside the box whatever changed.
    pub fn set_params(&mut self, params: ControllerParams) -> Result<(), ParamError> {
        params.validate_for(&self.model)?;
        self.theta_d = params.theta_d_deg.to_radians();
        self.solver.rank_tol = params.rank_tolerance;
        self.ee_point = ee_point_index(&self.model, &params);
        self.params = params;
        Ok(())
    }

    /// Runs one cycle. Errors only when nothing safe can be commanded (a wrong-length state,
    /// or a non-finite state before any command); a non-finite state later gives a braking
    /// step from the previous *command* (with [`StepStatus::BAD_ROBOT_STATE`]): for any number
    /// of bad cycles in a row the commands decelerate within the acceleration bound to rest
    /// and then hold.
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<&StepOutput, ControlError> {
        let n = self.model.dof();
        if input.q.len() != n || input.qd.len() != n {
            return Err(ControlError::StateLength {
                expected: n,
                got: input.q.len().min(input.qd.len()),
            });
        }
        let mut status = StepStatus::empty();
        let mut q = [0.0; MAX_DOF];
        let mut qd = [0.0; MAX_DOF];
        let finite = input.q.iter().chain(input.qd).all(|x| x.is_finite()) && input.t.is_finite();
        if finite {
            q[..n].copy_from_slice(input.q);
            qd[..n].copy_from_slice(input.qd);
        } else {
            let Some((cq, cqd)) = self.last_command else {
                return Err(ControlError::NoValidState);
            };
            (q, qd) = (cq, cqd);
            status |= StepStatus::BAD_ROBOT_STATE;
        }
        let t = if input.t.is_finite() { input.t } else { self.diagnostics.t + self.params.period };
        // Kinematics of the whole arm in one pass.
        if forward_kinematics(&self.model, &mut self.kin, &q[..n], &qd[..n]).is_err() {
            status |= StepStatus::BAD_ROBOT_STATE;
            if let Some(c) = self.last_command {
                (q, qd) = c;
            }
        }
        if status.contains(StepStatus::BAD_ROBOT_STATE) {
            self.brake(t, &q, &qd, status);
            return Ok(&self.output);
        }

        // Perception: distances of every control point, or the monitored stop.
        let depth_ok = self.update_distances(t, input.depth, &mut status);

        // Head → reference pose → target (docs/equations.md (2)–(8), Algorithm 1).
        let (head_status, rejection) = self.head.update(t, input.head, &self.params);
        let shoulder = self.kin.shoulder(&self.model);
        let mut decision = None;
        if head_status == HeadStatus::Tracking
            && let Some(s) = self.head.accepted()
        {
            let d = task_limit_check(
                &s.position,
                &s.rotation.column(2).into_owned(),
                &shoulder,
                self.params.sphere_radius,
            );
            decision = Some(d);
            match d {
                SphereDecision::UseCurrent => {
                    self.reference = Some(HeadReference { p: s.position, r: s.rotation })
                }
                SphereDecision::UseProjected(p) => {
                    self.reference = Some(HeadReference { p, r: s.rotation })
                }
                SphereDecision::KeepLast => {}
            }
        }
        let mut mode = self.requested_mode;
        if head_status == HeadStatus::Lost {
            mode = Mode::Stop;
            status |= StepStatus::HEAD_LOST;
        } else if head_status == HeadStatus::Holding {
            status |= StepStatus::HEAD_HOLDING;
        }
        let ee = *self.kin.ee();
        let p_ee = ee.point.p_world;
        let z_e = ee.rotation.column(2).into_owned();
        let target = match (mode, self.reference, self.target) {
            (Mode::Stop, _, Some(held)) => held,
            (Mode::Follow, Some(r), _) => follow_target(&r.p, &r.r, self.params.d),
            (Mode::Circle, Some(r), _) => circle_target(
                &r.p,
                &r.r,
                self.params.d,
                self.params.circle_radius,
                2.0 * std::f64::consts::PI * (t - self.circle_start) / self.params.circle_period,
                (&shoulder, self.params.sphere_radius),
            ),
            // No head reference yet (or stop before any target): hold where the tool is.
            (_, _, held) => held.unwrap_or(p_ee),
        };
        // A follow or circle target beyond the arm's reach: the closest point of the ball
        // `REACH_MARGIN` inside it (C11).
        let target = match mode {
            Mode::Follow | Mode::Circle if self.reach > REACH_MARGIN => {
                clamp_into_sphere(&target, &shoulder, self.reach - REACH_MARGIN)
            }
            _ => target,
        };
        self.target = Some(target);
        // Pointing: toward the head in use; frozen in stop; inactive with no head reference.
        let z_d = match (mode, self.reference) {
            (Mode::Stop, _) => self.held_z_d.or(self.reference.map(|r| pointing_axis(&r.r))),
            (_, Some(r)) => Some(pointing_axis(&r.r)),
            (_, None) => None,
        };
        self.held_z_d = z_d;

        // End-effector motion (17)–(20).
        let error = target - p_ee;
        let mut v_max = self.params.v_max;
        let min_clearance =
            self.distances.iter().filter_map(|d| d.d_min).fold(f64::INFINITY, f64::min);
        let ssm_limit = ssm::speed_limit(&self.params.ssm, min_clearance);
        if self.params.ssm.limit_speed {
            v_max = v_max.min(ssm_limit);
        }
        self.speed =
            speed_profile(error.norm(), self.speed, self.params.k_p, self.params.k_d, v_max);
        let (rep_magnitude, rep) = match &self.distances[self.ee_point] {
            d if depth_ok => (d.magnitude, repulsion(d.magnitude, d.u_mean.as_ref())),
            _ => (0.0, Vector3::zeros()),
        };
        let p_dot_r = nominal_velocity(&error, self.speed) + rep;
        let mut jp = SMatrix::<f64, 3, MAX_JOINTS>::zeros();
        for j in 0..n {
            jp.set_column(j, &ee.point.jacobian[j]);
        }
        let p_dot_ee = jp.columns(0, n) * nalgebra::DVectorView::from_slice(&qd[..n], n);
        let p_ddot_r = task_acceleration(&p_dot_r, &p_dot_ee, self.params.k_v);

        // Bounds (21)–(24) and the hard joint bounds (docs/equations.md C2).
        self.shape_boxes(&q, &qd, depth_ok, &mut status);

        // Secondary objective (26)–(28): z = −D q̇ − k_g ∇H.
        let pointing = z_d.map(|z_d| Pointing::new(z_d, &z_e, self.theta_d));
        let mut z = [0.0; MAX_DOF];
        let damping = self.params.damping();
        for j in 0..n {
            let grad = pointing.map_or(0.0, |p| {
                p.gradient_component(
                    &z_e,
                    &self.kin.joint_axis(j),
                    self.model.joints[j].kind == JointKind::Revolute,
                )
            });
            z[j] = -damping * qd[j] - self.params.k_g * grad;
        }

        // The two-level SNS solve (25)–(28).
        self.problem.clear_tasks();
        let built = self.problem.set_box_from(&self.boxes[..n]).is_ok()
            && self
                .problem
                .push_task(&jp.columns(0, n), p_ddot_r.as_slice(), ee.point.drift.as_slice())
                .is_ok()
            && self.problem.push_joint_task(&z[..n]).is_ok();
        // C5: with nothing perceived within ρ of the arm, an infeasible drift gets the command
        // nearest to meeting it; with a body near, or no fresh depth, the arm brakes, and goes
        // on braking until it is at rest or nothing is near.
        let clear = depth_ok && self.distances.iter().all(|d| d.h == 0);
        let infeasible =
            if clear { InfeasibleCommand::NearestToDrift } else { InfeasibleCommand::Brake };
        let solver = SolverOptions { infeasible, ..self.solver };
        let solution = solve(&solver, &self.problem, &mut self.workspace);
        let mut qdd = [0.0; MAX_DOF];
        if built && solution.command().iter().all(|x| x.is_finite()) {
            qdd[..n].copy_from_slice(solution.command());
        } else {
            for (a, b) in qdd[..n].iter_mut().zip(&self.boxes[..n]) {
                *a = b.brake;
            }
            status |= StepStatus::SOLVER_FALLBACK;
        }
        let sns_status = solution.status();
        if matches!(sns_status, Status::Infeasible | Status::BadInput | Status::Degenerate) {
            status |= StepStatus::SOLVER_FALLBACK;
        }
        let moving = qd[..n].iter().any(|v| v.abs() > AT_REST);
        let latched = self.braking_latch && !clear && moving;
        if latched {
            for (a, b) in qdd[..n].iter_mut().zip(&self.boxes[..n]) {
                *a = b.brake;
            }
            status |= StepStatus::SOLVER_FALLBACK;
        }
        self.braking_latch = latched || (sns_status == Status::Infeasible && !clear);
        let scales = solution.scales();
        let (s1, s2) =
            (scales.first().copied().unwrap_or(0.0), scales.get(1).copied().unwrap_or(0.0));
        let saturated = (0..n).filter(|&i| solution.saturation(i).0 > 0).count();

        self.integrate(&q, &qd, &qdd);

        // Diagnostics.
        let d = &mut self.diagnostics;
        d.t = t;
        d.status = status;
        d.mode = mode;
        d.requested_mode = self.requested_mode;
        d.head_status = head_status;
        d.head_rejection = rejection;
        d.sphere = decision;
        d.head_raw = self.head.accepted().map(|s| (s.position, s.rotation.column(2).into_owned()));
        d.head_used = self.reference.map(|r| r.p);
        d.target = target;
        d.ee_position = p_ee;
        d.position_error = error;
        d.theta = pointing.map(|p| p.theta());
        d.pointing_error = pointing.map(|p| p.error);
        d.theta_d = self.theta_d;
        d.ee_reaction = rep_magnitude;
        d.ee_repulsion = rep;
        d.speed = self.speed;
        d.n_points = self.distances.len();
        for (i, pd) in self.distances.iter().enumerate() {
            d.d_min[i] = if depth_ok { pd.d_min.unwrap_or(f64::INFINITY) } else { f64::NAN };
            d.risk[i] = pd.risk;
            d.nearest[i] = pd.nearest.filter(|_| depth_ok);
        }
        for (i, cp) in self.kin.control_points().iter().enumerate().take(MAX_CONTROL_POINTS) {
            d.control_point[i] = cp.p_world;
        }
        d.n = n;
        for j in 0..n {
            d.scale[j] = self.risk.scale(j);
            (d.v_lower[j], d.v_upper[j]) = self.velocity_bounds[j];
            d.box_lower[j] = self.boxes[j].lower;
            d.box_upper[j] = self.boxes[j].upper;
        }
        d.q = q;
        d.qd = qd;
        d.qdd = qdd;
        d.s1 = s1;
        d.s2 = s2;
        d.saturated = saturated;
        d.sns_status = Some(sns_status);
        d.min_clearance = min_clearance;
        let ee_speed = p_dot_ee.norm();
        d.ssm_protective_distance = ssm::protective_distance(&self.params.ssm, ee_speed);
        d.ssm_margin = min_clearance - d.ssm_protective_distance;
        d.ssm_speed_limit = ssm_limit;
        Ok(&self.output)
    }

    /// Distances of the control points (or the reason there are none). Returns whether fresh
    /// depth data was evaluated.
    fn update_distances(
        &mut self,
        t: f64,
        depth: Option<DepthInput<'_>>,
        status: &mut StepStatus,
    ) -> bool {
        for (i, cp) in self.model.control_points.iter().enumerate() {
            self.depth_points[i] =
                Ball { p_world: self.kin.control_points()[i].p_world, radius: cp.radius };
        }
        let engine = match &self.perception {
            Perception::Disabled => {
                self.distances.fill(PointDistance::default());
                return true;
            }
            Perception::Depth(engine) => engine,
        };
        let fresh = depth.filter(|d| {
            d.stamp.is_finite()
                && t - d.stamp <= self.params.depth_max_age
                && d.stamp <= t + self.params.period
        });
        let Some(depth) = fresh else {
            *status |= StepStatus::DEPTH_STALE;
            self.distances.fill(PointDistance::default());
            return false;
        };
        let params = DistanceParams {
            rho: self.params.rho,
            alpha: self.params.alpha,
            v_max_rep: self.params.v_max_rep,
            frustum_correction: false,
        };
        if engine.evaluate(depth.frames, &self.depth_points, &params, &mut self.distances).is_err()
        {
            *status |= StepStatus::DEPTH_STALE | StepStatus::DEPTH_REJECTED;
            self.distances.fill(PointDistance::default());
            return false;
        }
        true
    }

    /// The acceleration box of every joint: risk-shaped velocity bounds (21)–(23), C10, C12 — or
    /// zero velocity bounds in a monitored stop — through the viability box of
    /// `docs/equations.md` (24), C2.
    fn shape_boxes(
        &mut self,
        q: &[f64; MAX_DOF],
        qd: &[f64; MAX_DOF],
        depth_ok: bool,
        status: &mut StepStatus,
    ) {
        let n = self.model.dof();
        self.risk.reset();
        if depth_ok {
            for (i, pd) in self.distances.iter().enumerate() {
                if i == self.ee_point {
                    continue;
                }
                if let Some(u) = pd.u_min {
                    let jac = &self.kin.control_points()[i].jacobian[..n];
                    // C10: at the contact margin no motion toward the obstacle is left.
                    let touching = pd.d_min.is_some_and(|d| d <= self.params.contact_margin);
                    // C12: with something inside the point's ball, no motion of it but away.
                    if let (Some(d), Some(body)) = (pd.d_min, pd.nearest)
                        && d <= 0.0
                    {
                        let columns = self.columns_at(i, &body);
                        let eps = self.params.influence_epsilon;
                        let v_max = self.limits.map(|l| l.v_max);
                        self.risk.freeze_point(&columns[..n], &u, &qd[..n], &v_max[..n], eps);
                    }
                    let risk = if touching { 1.0 } else { pd.risk };
                    self.risk.add_point(jac, &u, risk, self.params.influence_epsilon);
                }
            }
        }
        let (mut lo, mut hi) = ([0.0; MAX_DOF], [0.0; MAX_DOF]);
        for j in 0..n {
            if depth_ok {
                (lo[j], hi[j]) = self.risk.velocity_bounds(j, self.limits[j].v_max);
            }
            self.velocity_bounds[j] = (lo[j], hi[j]);
        }
        let mut boxes = self.boxes;
        self.joint_boxes(q, qd, (&lo, &hi), &mut boxes);
        self.boxes = boxes;
        for j in 0..n {
            match self.boxes[j].status {
                BoxStatus::Ok => {}
                BoxStatus::Braking | BoxStatus::CollisionConflict => {
                    *status |= StepStatus::BOX_BRAKING
                }
                BoxStatus::Outside => *status |= StepStatus::OUTSIDE_LIMITS,
                BoxStatus::BadInput => *status |= StepStatus::BAD_ROBOT_STATE,
            }
        }
    }

    /// The arm's velocity at `body` (a perceived obstacle point inside control point `i`'s
    /// ball) per unit speed of each joint (C12): a joint before the point's link moves the
    /// link, and the ball with it, rigidly; a revolute joint after it whose origin lies inside
    /// the ball turns the links that start there; other joints move nothing there.
    fn columns_at(&self, i: usize, body: &Vector3<f64>) -> [Vector3<f64>; MAX_DOF] {
        let point = &self.kin.control_points()[i];
        let (radius, moved_by) = (self.model.control_points[i].radius, self.moved_by[i]);
        let mut out = [Vector3::zeros(); MAX_DOF];
        for (j, (column, joint)) in out.iter_mut().zip(&self.model.joints).enumerate() {
            let (e, o) = (self.kin.joint_axis(j), self.kin.joint_origin(j));
            let revolute = joint.kind == JointKind::Revolute;
            *column = if j < moved_by && revolute {
                point.jacobian[j] + e.cross(&(body - point.p_world))
            } else if j < moved_by {
                point.jacobian[j]
            } else if revolute && (o - point.p_world).norm() < radius {
                e.cross(&(body - o))
            } else {
                Vector3::zeros()
            };
        }
        out
    }

    /// Every joint's acceleration box (24) at `(q, q̇)` within the velocity bounds `v`.
    fn joint_boxes(
        &self,
        q: &[f64; MAX_DOF],
        qd: &[f64; MAX_DOF],
        (v_lo, v_hi): (&[f64; MAX_DOF], &[f64; MAX_DOF]),
        out: &mut [JointBox; MAX_DOF],
    ) {
        let n = self.model.dof();
        let (l, p) = (&self.limits[..n], self.params.period);
        let v = Some((&v_lo[..n], &v_hi[..n]));
        shape_acceleration_box(l, &q[..n], &qd[..n], p, v, &mut out[..n]);
    }

    /// A braking step from `(q, q̇)`: the hardest deceleration the box allows toward rest.
    fn brake(&mut self, t: f64, q: &[f64; MAX_DOF], qd: &[f64; MAX_DOF], status: StepStatus) {
        let n = self.model.dof();
        let zero = [0.0; MAX_DOF];
        let mut boxes =
            [JointBox { lower: 0.0, upper: 0.0, brake: 0.0, status: BoxStatus::Ok }; MAX_DOF];
        self.joint_boxes(q, qd, (&zero, &zero), &mut boxes);
        let mut qdd = [0.0; MAX_DOF];
        for (a, b) in qdd[..n].iter_mut().zip(&boxes[..n]) {
            *a = b.brake;
        }
        self.integrate(q, qd, &qdd);
        let d = &mut self.diagnostics;
        d.t = t;
        d.status = status;
        d.q = *q;
        d.qd = *qd;
        d.qdd = qdd;
        d.n = n;
    }

    /// `q_{k+1} = q_k + q̇_k T + ½ q̈ T²`, `q̇_{k+1} = q̇_k + q̈ T` (`docs/equations.md`,
    /// "Integration").
    fn integrate(&mut self, q: &[f64; MAX_DOF], qd: &[f64; MAX_DOF], qdd: &[f64; MAX_DOF]) {
        let t = self.params.period;
        let o = &mut self.output;
        for j in 0..self.model.dof() {
            o.q[j] = q[j] + qd[j] * t + 0.5 * qdd[j] * t * t;
            o.qd[j] = qd[j] + qdd[j] * t;
            o.qdd[j] = qdd[j];
        }
        self.last_command = Some((o.q, o.qd));
    }
}
