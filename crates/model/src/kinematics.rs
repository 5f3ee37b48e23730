//! Forward kinematics, Jacobians and drift terms in one allocation-free pass.
//!
//! Pinocchio's split: the [`RobotModel`] is immutable, a [`KinematicsData`] holds every buffer
//! and is allocated once from it; [`forward_kinematics`] reads one and writes the other.
//!
//! Conventions. Everything is in the base frame `W` (world-aligned). For a point `p` fixed to
//! body `b` the position Jacobian column of a revolute joint `j` moving it is `e_j × (p − o_j)`
//! (`e_j` the joint's world axis, `o_j` its origin), of a prismatic joint `e_j`; the angular
//! column is `e_j` (revolute) or 0. The drift `J̇q̇` is the point's classical acceleration at
//! `q̈ = 0`: `a_p = a_b + α_b × r + ω_b × (ω_b × r)`, `r = p − O_b`, with the body's angular
//! velocity `ω_b`, angular acceleration `α_b` and origin acceleration `a_b` propagated from the
//! base (`ω_k = ω_{k−1} + e_k q̇_k`, `α_k = α_{k−1} + ω_{k−1} × e_k q̇_k` for a revolute joint;
//! a prismatic joint adds the Coriolis term `2 ω_{k−1} × e_k q̇_k` to the origin's acceleration).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::description::{BodyId, JointKind, PointLocation, RobotModel, Shape};
use crate::{KinematicsError, MAX_DOF};

/// Position, position Jacobian and drift of one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointKinematics {
    /// Position in `W` (m).
    pub p_world: Vector3<f64>,
    /// Position Jacobian columns (3×n, only the first n used) (m/rad or m/m).
    pub jacobian: [Vector3<f64>; MAX_DOF],
    /// `J̇ q̇`: the classical acceleration at `q̈ = 0` (m/s²).
    pub drift: Vector3<f64>,
}

impl Default for PointKinematics {
    fn default() -> Self {
        PointKinematics {
            p_world: Vector3::zeros(),
            jacobian: [Vector3::zeros(); MAX_DOF],
            drift: Vector3::zeros(),
        }
    }
}

/// Pose, geometric Jacobian (world-aligned, at the frame's origin) and drift of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameKinematics {
    /// Rotation frame → `W`.
    pub rotation: Matrix3<f64>,
    /// Position, linear Jacobian and linear drift of the frame's origin.
    pub point: PointKinematics,
    /// Angular Jacobian columns (3×n).
    pub jacobian_angular: [Vector3<f64>; MAX_DOF],
    /// Angular part of `J̇ q̇` (the angular acceleration at `q̈ = 0`) (rad/s²).
    pub drift_angular: Vector3<f64>,
}

impl Default for FrameKinematics {
    fn default() -> Self {
        FrameKinematics {
            rotation: Matrix3::identity(),
            point: PointKinematics::default(),
            jacobian_angular: [Vector3::zeros(); MAX_DOF],
            drift_angular: Vector3::zeros(),
        }
    }
}

impl FrameKinematics {
    /// The frame's pose in `W`.
    pub fn pose(&self) -> Isometry3<f64> {
        iso(&self.rotation, &self.point.p_world)
    }
}

/// The chain's state after a pass: every body's pose and motion, every joint's axis and origin.
#[derive(Debug, Clone)]
struct Chain {
    n: usize,
    body_rotation: [Matrix3<f64>; MAX_DOF + 1],
    body_position: [Vector3<f64>; MAX_DOF + 1],
    body_angular_velocity: [Vector3<f64>; MAX_DOF + 1],
    body_angular_drift: [Vector3<f64>; MAX_DOF + 1],
    body_origin_drift: [Vector3<f64>; MAX_DOF + 1],
    joint_origin: [Vector3<f64>; MAX_DOF],
    joint_axis: [Vector3<f64>; MAX_DOF],
    joint_origin_drift: [Vector3<f64>; MAX_DOF],
    /// `[k][j]`: position Jacobian column `j` of joint `k`'s origin (zero for `j ≥ k`).
    joint_origin_jacobian: [[Vector3<f64>; MAX_DOF]; MAX_DOF],
}

/// Everything one pass computes, preallocated from a model.
#[derive(Debug, Clone)]
pub struct KinematicsData {
    chain: Chain,
    ee: FrameKinematics,
    control_points: Vec<PointKinematics>,
    /// The model's joint origins and end-effector placement as matrices, converted once.
    origin_rotation: [Matrix3<f64>; MAX_DOF],
    ee_placement: (Matrix3<f64>, Vector3<f64>),
}

fn iso(r: &Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(*p),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r)),
    )
}

impl KinematicsData {
    /// Buffers for `model` (the only allocation: one entry per control point).
    pub fn new(model: &RobotModel) -> Self {
        KinematicsData {
            chain: Chain {
                n: model.dof(),
                body_rotation: [Matrix3::identity(); MAX_DOF + 1],
                body_position: [Vector3::zeros(); MAX_DOF + 1],
                body_angular_velocity: [Vector3::zeros(); MAX_DOF + 1],
                body_angular_drift: [Vector3::zeros(); MAX_DOF + 1],
                body_origin_drift: [Vector3::zeros(); MAX_DOF + 1],
                joint_origin: [Vector3::zeros(); MAX_DOF],
                joint_axis: [Vector3::zeros(); MAX_DOF],
                joint_origin_drift: [Vector3::zeros(); MAX_DOF],
                joint_origin_jacobian: [[Vector3::zeros(); MAX_DOF]; MAX_DOF],
            },
            ee: FrameKinematics::default(),
            control_points: vec![PointKinematics::default(); model.control_points.len()],
            origin_rotation: std::array::from_fn(|j| {
                model.joints.get(j).map_or(Matrix3::identity(), |joint| {
                    *joint.origin.rotation.to_rotation_matrix().matrix()
                })
            }),
            ee_placement: {
                let p = &model.frames[model.ee_frame].placement;
                (*p.rotation.to_rotation_matrix().matrix(), p.translation.vector)
            },
        }
    }

    /// Number of moving joints.
    pub fn dof(&self) -> usize {
        self.chain.n
    }

    /// The end-effector frame (the model's `ee_frame`).
    pub fn ee(&self) -> &FrameKinematics {
        &self.ee
    }

    /// The control points, in the model's order.
    pub fn control_points(&self) -> &[PointKinematics] {
        &self.control_points
    }

    /// World pose of body `b` (0 = base; `k` = the body moved by joint `k`, 1-based).
    pub fn body_pose(&self, b: BodyId) -> Isometry3<f64> {
        iso(&self.chain.body_rotation[b], &self.chain.body_position[b])
    }

    /// World axis of joint `j` (0-based): the angular Jacobian column of a revolute joint.
    pub fn joint_axis(&self, j: usize) -> Vector3<f64> {
        self.chain.joint_axis[j]
    }

    /// World position of joint `j`'s origin (0-based).
    pub fn joint_origin(&self, j: usize) -> Vector3<f64> {
        self.chain.joint_origin[j]
    }

    /// The task limit sphere's centre: the origin of the model's shoulder joint
    /// (`docs/equations.md`, Algorithm 1).
    pub fn shoulder(&self, model: &RobotModel) -> Vector3<f64> {
        self.chain.joint_origin[model.shoulder_joint]
    }

    /// Collision shape `i` of the model, in `W`.
    pub fn collision_world(&self, model: &RobotModel, i: usize) -> Shape {
        let c = &model.collision[i];
        c.shape.transformed(&self.body_pose(c.body))
    }

    /// Kinematics of frame `frame` (index into `model.frames`) with its origin moved by `offset`
    /// (frame coordinates), written to `out`.
    pub fn frame(
        &self,
        model: &RobotModel,
        frame: usize,
        offset: &Vector3<f64>,
        out: &mut FrameKinematics,
    ) {
        let f = &model.frames[frame];
        let placement =
            (*f.placement.rotation.to_rotation_matrix().matrix(), f.placement.translation.vector);
        self.chain.placed_frame(model, f.body, &placement, offset, out);
    }
}

impl Chain {
    fn placed_frame(
        &self,
        model: &RobotModel,
        body: BodyId,
        (r_f, t_f): &(Matrix3<f64>, Vector3<f64>),
        offset: &Vector3<f64>,
        out: &mut FrameKinematics,
    ) {
        let (r_b, p_b) = (&self.body_rotation[body], &self.body_position[body]);
        let rot = r_b * r_f;
        let p = p_b + r_b * t_f + rot * offset;
        out.rotation = rot;
        self.rigid_point(body, p, model, &mut out.point);
        for j in 0..self.n {
            out.jacobian_angular[j] = if j < body && model.joints[j].kind == JointKind::Revolute {
                self.joint_axis[j]
            } else {
                Vector3::zeros()
            };
        }
        out.drift_angular = self.body_angular_drift[body];
    }

    fn rigid_point(
        &self,
        body: BodyId,
        p: Vector3<f64>,
        model: &RobotModel,
        out: &mut PointKinematics,
    ) {
        out.p_world = p;
        for j in 0..self.n {
            out.jacobian[j] = if j >= body {
                Vector3::zeros()
            } else {
                match model.joints[j].kind {
                    JointKind::Revolute => self.joint_axis[j].cross(&(p - self.joint_origin[j])),
                    JointKind::Prismatic => self.joint_axis[j],
                }
            };
        }
        let r = p - self.body_position[body];
        let w = &self.body_angular_velocity[body];
        out.drift = self.body_origin_drift[body]
            + self.body_angular_drift[body].cross(&r)
            + w.cross(&w.cross(&r));
    }

    fn between_joints(&self, from: usize, to: usize, t: f64, out: &mut PointKinematics) {
        let (oa, ob) = (self.joint_origin[from], self.joint_origin[to]);
        out.p_world = oa * (1.0 - t) + ob * t;
        let (ja, jb) = (&self.joint_origin_jacobian[from], &self.joint_origin_jacobian[to]);
        for j in 0..self.n {
            out.jacobian[j] = ja[j] * (1.0 - t) + jb[j] * t;
        }
        out.drift = self.joint_origin_drift[from] * (1.0 - t) + self.joint_origin_drift[to] * t;
    }
}

/// `r · Rot(axis, angle)`: the joint frame turned by the joint angle (fast path for the z axis).
fn turn(r: &Matrix3<f64>, axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    if axis.x == 0.0 && axis.y == 0.0 && axis.z == 1.0 {
        let (c0, c1) = (r.column(0), r.column(1));
        let mut out = *r;
        out.set_column(0, &(c0 * c + c1 * s));
        out.set_column(1, &(c1 * c - c0 * s));
        out
    } else {
        // Rodrigues: R = I + s K + (1 − c) K².
        let k = axis.cross_matrix();
        r * (Matrix3::identity() + k * s + k * k * (1.0 - c))
    }
}

/// One pass: body poses, joint axes and origins, the end-effector frame (pose, 6×n Jacobian,
/// drift) and every control point (position, 3×n Jacobian, drift), for `q` and `qd`.
/// Never allocates. Errors (not panics) on a wrong length or a non-finite value; `data` is then
/// left as it was.
pub fn forward_kinematics(
    model: &RobotModel,
    data: &mut KinematicsData,
    q: &[f64],
    qd: &[f64],
) -> Result<(), KinematicsError> {
    let n = model.dof();
    for (len, _) in [(q.len(), 0), (qd.len(), 1)] {
        if len != n {
            return Err(KinematicsError::WrongLength { expected: n, got: len });
        }
    }
    for i in 0..n {
        if !q[i].is_finite() {
            return Err(KinematicsError::NotFinite { index: i, what: "position" });
        }
        if !qd[i].is_finite() {
            return Err(KinematicsError::NotFinite { index: i, what: "velocity" });
        }
    }
    for (k, joint) in model.joints.iter().enumerate() {
        let (r_p, p_p) = (data.chain.body_rotation[k], data.chain.body_position[k]);
        let (w_p, alpha_p, a_p) = (
            data.chain.body_angular_velocity[k],
            data.chain.body_angular_drift[k],
            data.chain.body_origin_drift[k],
        );
        let r_j = r_p * data.origin_rotation[k];
        let o = p_p + r_p * joint.origin.translation.vector;
        let axis = joint.axis.into_inner();
        let e = r_j * axis;
        let r = o - p_p;
        let a_o = a_p + alpha_p.cross(&r) + w_p.cross(&w_p.cross(&r));
        data.chain.joint_origin[k] = o;
        data.chain.joint_axis[k] = e;
        data.chain.joint_origin_drift[k] = a_o;
        let b = k + 1;
        match joint.kind {
            JointKind::Revolute => {
                data.chain.body_rotation[b] = turn(&r_j, &axis, q[k]);
                data.chain.body_position[b] = o;
                data.chain.body_angular_velocity[b] = w_p + e * qd[k];
                data.chain.body_angular_drift[b] = alpha_p + w_p.cross(&e) * qd[k];
                data.chain.body_origin_drift[b] = a_o;
            }
            JointKind::Prismatic => {
                let pos = o + e * q[k];
                let r2 = pos - p_p;
                data.chain.body_rotation[b] = r_j;
                data.chain.body_position[b] = pos;
                data.chain.body_angular_velocity[b] = w_p;
                data.chain.body_angular_drift[b] = alpha_p;
                data.chain.body_origin_drift[b] = a_p
                    + alpha_p.cross(&r2)
                    + w_p.cross(&w_p.cross(&r2))
                    + w_p.cross(&e) * (2.0 * qd[k]);
            }
        }
    }
    for k in 1..n {
        let o = data.chain.joint_origin[k];
        for j in 0..k {
            data.chain.joint_origin_jacobian[k][j] = match model.joints[j].kind {
                JointKind::Revolute => {
                    data.chain.joint_axis[j].cross(&(o - data.chain.joint_origin[j]))
                }
                JointKind::Prismatic => data.chain.joint_axis[j],
            };
        }
    }
    let ee_body = model.frames[model.ee_frame].body;
    data.chain.placed_frame(model, ee_body, &data.ee_placement, &Vector3::zeros(), &mut data.ee);
    for (cp, out) in model.control_points.iter().zip(data.control_points.iter_mut()) {
        match cp.location {
            PointLocation::OnBody { body, offset } => {
                let p = data.chain.body_position[body] + data.chain.body_rotation[body] * offset;
                data.chain.rigid_point(body, p, model, out)
            }
            PointLocation::BetweenJoints { from, to, fraction } => {
                data.chain.between_joints(from, to, fraction, out)
            }
        }
    }
    Ok(())
}

/// The arm's reach (docs/equations.md, C11): the farthest the end-effector point gets from the
/// shoulder joint's origin with every joint inside its position limits, `max_q ‖p_ee(q) −
/// o_s(q)‖` \[m\]. `+∞` when a prismatic joint has no finite limits.
///
/// Found by coordinate ascent (each joint in turn moved by `±s` while that helps, `s` halved
/// from a quarter of the joint's range to 10⁻⁷) from the zero pose, the limits' centre and 16
/// quasi-random poses (an additive recurrence over the limits). A revolute joint is searched
/// within one turn, `[max(lower, −π), min(upper, π)]`. For revolute joints never more than the
/// chain's length ([`chain_length`]); the search stops as soon as it meets it (an arm that lines
/// up, as the LWR4 and the iiwa at their zero pose). Thousands of forward-kinematics passes: for
/// construction time, not the control cycle.
pub fn reach(model: &RobotModel) -> f64 {
    let n = model.dof();
    let mut range = [(0.0, 0.0); MAX_DOF];
    for (j, joint) in model.joints.iter().enumerate() {
        let (lo, hi) = (joint.limits.lower, joint.limits.upper);
        range[j] = match joint.kind {
            JointKind::Revolute => {
                let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
                if lo <= hi { (lo, hi) } else { (joint.limits.lower, joint.limits.lower) }
            }
            JointKind::Prismatic if lo.is_finite() && hi.is_finite() => (lo, hi),
            JointKind::Prismatic => return f64::INFINITY,
        };
    }
    let range = &range[..n];
    let mut kin = KinematicsData::new(model);
    let zero = [0.0; MAX_DOF];
    let mut distance = |q: &[f64]| match forward_kinematics(model, &mut kin, q, &zero[..n]) {
        Ok(()) => (kin.ee.point.p_world - kin.shoulder(model)).norm(),
        Err(_) => 0.0,
    };
    // The chain's length bounds an arm of revolute joints only.
    let revolute = model.joints.iter().all(|j| j.kind == JointKind::Revolute);
    let bound = if revolute { chain_length(model).unwrap_or(f64::INFINITY) } else { f64::INFINITY };
    let mut best = 0.0f64;
    for start in 0..18 {
        let mut q = [0.0; MAX_DOF];
        for (j, &(lo, hi)) in range.iter().enumerate() {
            q[j] = match start {
                // `max`/`min`, not `clamp`: no panic whatever the limits.
                0 => 0.0f64.max(lo).min(hi),
                1 => 0.5 * (lo + hi),
                // Fractional parts of k·√p_j (p_j the j-th prime): spread over the box.
                k => {
                    let primes = [2.0f64, 3.0, 5.0, 7.0, 11.0, 13.0, 17.0, 19.0];
                    let u = (k as f64 * primes[j % primes.len()].sqrt()).fract();
                    lo + u * (hi - lo)
                }
            };
        }
        let q = &mut q[..n];
        let mut d = distance(q);
        let mut scale = 0.25;
        while scale * std::f64::consts::PI > 1e-7 {
            loop {
                let before = d;
                for (j, &(lo, hi)) in range.iter().enumerate() {
                    let s = scale * (hi - lo);
                    for step in [s, -s] {
                        let old = q[j];
                        q[j] = (old + step).max(lo).min(hi);
                        let trial = distance(q);
                        if trial > d {
                            d = trial;
                        } else {
                            q[j] = old;
                        }
                    }
                }
                if d <= before {
                    break;
                }
            }
            scale *= 0.5;
        }
        best = best.max(d);
        if best >= bound - 1e-9 {
            break;
        }
    }
    best.min(bound)
}

/// The length of the chain of joint origins from the shoulder joint to the end-effector point,
/// `Σ ‖o_{k+1} − o_k‖ + ‖p_ee − o_last‖` at the zero pose \[m\]: each term is fixed by one
/// revolute link whatever the configuration, so no pose puts the tool farther from the
/// shoulder when every joint is revolute.
/// `None` when the zero pose has no kinematics (a joint without 0 inside a non-finite range).
pub fn chain_length(model: &RobotModel) -> Option<f64> {
    let n = model.dof();
    let mut kin = KinematicsData::new(model);
    let zero = [0.0; MAX_DOF];
    forward_kinematics(model, &mut kin, &zero[..n], &zero[..n]).ok()?;
    let chain = (model.shoulder_joint..n.saturating_sub(1))
        .map(|k| (kin.joint_origin(k + 1) - kin.joint_origin(k)).norm())
        .sum::<f64>();
    let last = n.saturating_sub(1).max(model.shoulder_joint);
    Some(chain + (kin.ee().point.p_world - kin.joint_origin(last)).norm())
}
