//! The immutable robot description: the chain of moving joints, every link's frame, limits,
//! collision geometry and control points. Built once from files (see [`crate::urdf`] and
//! [`crate::config`]); the kinematics reads it and writes a [`crate::KinematicsData`].

use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// Index of a body of the chain: 0 is the base, `k` (1..=n) the body moved by joint `k`.
pub type BodyId = usize;

/// The motion of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis (URDF `revolute` or `continuous`).
    Revolute,
    /// Translation along the axis (URDF `prismatic`).
    Prismatic,
}

/// Joint limits. Position limits are `±∞` for a continuous joint; a limit the sources do not
/// give is `+∞` (use [`RobotModel::check_limits_for_control`] before controlling).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m).
    pub lower: f64,
    /// Upper position limit (rad or m).
    pub upper: f64,
    /// Symmetric velocity limit (rad/s or m/s).
    pub velocity: f64,
    /// Symmetric acceleration limit (rad/s² or m/s²) (companion config; URDF has none).
    pub acceleration: f64,
    /// Symmetric jerk limit (rad/s³ or m/s³), `+∞` when not given.
    pub jerk: f64,
}

/// One moving joint of the chain, between body `k − 1` (its parent) and body `k`.
#[derive(Debug, Clone)]
pub struct Joint {
    /// The URDF joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Whether the URDF declared it `continuous` (no position limits).
    pub continuous: bool,
    /// Pose of the joint frame in the parent body's frame (fixed joints in between folded in).
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits.
    pub limits: JointLimits,
}

/// A named frame rigidly attached to a body: every URDF link that is not moved by a joint
/// outside the chain (the chain's own links, and tool, sensor or flange links hung off them by
/// fixed joints).
#[derive(Debug, Clone)]
pub struct Frame {
    /// The URDF link name.
    pub name: String,
    /// The body it is attached to.
    pub body: BodyId,
    /// Its pose in the body's frame.
    pub placement: Isometry3<f64>,
}

/// A collision primitive, in the frame it is expressed in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Centre.
        center: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
    /// A capsule: every point within `radius` of the segment `a`–`b`.
    Capsule {
        /// One end of the axis segment.
        a: Point3<f64>,
        /// The other end.
        b: Point3<f64>,
        /// Radius (m).
        radius: f64,
    },
}

impl Shape {
    /// The shape moved by `pose`.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Shape {
        match *self {
            Shape::Sphere { center, radius } => Shape::Sphere { center: pose * center, radius },
            Shape::Capsule { a, b, radius } => Shape::Capsule { a: pose * a, b: pose * b, radius },
        }
    }

    /// The shape inflated by `padding` metres.
    pub fn inflated(&self, padding: f64) -> Shape {
        match *self {
            Shape::Sphere { center, radius } => Shape::Sphere { center, radius: radius + padding },
            Shape::Capsule { a, b, radius } => Shape::Capsule { a, b, radius: radius + padding },
        }
    }

    /// The axis segment (a sphere is a segment of zero length) and the radius.
    pub fn segment(&self) -> (Point3<f64>, Point3<f64>, f64) {
        match *self {
            Shape::Sphere { center, radius } => (center, center, radius),
            Shape::Capsule { a, b, radius } => (a, b, radius),
        }
    }
}

/// A collision primitive attached to a body.
#[derive(Debug, Clone)]
pub struct CollisionShape {
    /// The URDF link it was declared on.
    pub link: String,
    /// The body carrying it.
    pub body: BodyId,
    /// The shape in the body's frame.
    pub shape: Shape,
}

/// Where a control point sits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PointLocation {
    /// A point fixed to a body, at `offset` in the body's frame.
    OnBody {
        /// The body.
        body: BodyId,
        /// Offset in the body's frame (m).
        offset: Vector3<f64>,
    },
    /// The point `(1 − fraction) o_a + fraction o_b` between the origins of two moving joints
    /// (0-based joint indices), as the paper places its arm points (`docs/equations.md` I19).
    BetweenJoints {
        /// The first joint (0-based).
        from: usize,
        /// The second joint (0-based).
        to: usize,
        /// 0 at `from`'s origin, 1 at `to`'s.
        fraction: f64,
    },
}

/// A point of the robot whose clearance to obstacles the controller watches (`docs/equations.md`
/// (9)–(14), (21)–(23)).
#[derive(Debug, Clone)]
pub struct ControlPoint {
    /// A name for reports.
    pub name: String,
    /// Where it is.
    pub location: PointLocation,
    /// The radius of the link around it, subtracted from distances to give clearance (m).
    pub radius: f64,
}

impl ControlPoint {
    /// How many leading joints move the point: joints `0..k` have a position Jacobian column,
    /// the others none (a point fixed to body `k`; between two joint origins, the later one's
    /// body, or the single origin's at `fraction` 0 or 1).
    pub fn moved_by(&self) -> usize {
        match self.location {
            PointLocation::OnBody { body, .. } => body,
            PointLocation::BetweenJoints { from, fraction: 0.0, .. } => from,
            PointLocation::BetweenJoints { to, fraction: 1.0, .. } => to,
            PointLocation::BetweenJoints { from, to, .. } => from.max(to),
        }
    }
}

/// The immutable description of a serial arm. Build it with [`RobotModel::builtin`],
/// [`RobotModel::load`] or [`RobotModel::from_urdf_str`]; evaluate it with
/// [`crate::forward_kinematics`].
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// A short name (e.g. `lwr4`).
    pub name: String,
    /// The base link: the world frame of everything the model computes.
    pub base_link: String,
    /// The moving joints, base to tip.
    pub joints: Vec<Joint>,
    /// Every frame rigidly attached to a body (URDF links).
    pub frames: Vec<Frame>,
    /// Collision geometry.
    pub collision: Vec<CollisionShape>,
    /// Control points for collision avoidance.
    pub control_points: Vec<ControlPoint>,
    /// The end-effector frame (index into `frames`): the task point.
    pub ee_frame: usize,
    /// The joint whose origin is the centre of the task limit sphere (`docs/equations.md`,
    /// Algorithm 1), 0-based.
    pub shoulder_joint: usize,
    /// What loading passed over (e.g. mesh collision elements), for the user to see.
    pub warnings: Vec<String>,
}

impl RobotModel {
    /// Number of moving joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The index of the frame of a link, if the link is attached to the chain.
    pub fn frame_id(&self, link: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == link)
    }

    /// The 0-based index of a moving joint by name.
    pub fn joint_id(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Joint names in chain order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Checks that every limit a controller needs is known and finite (velocity and
    /// acceleration), naming the first joint that lacks one.
    pub fn check_limits_for_control(&self) -> Result<(), crate::ModelError> {
        for j in &self.joints {
            let l = &j.limits;
            for (field, v) in
                [("velocity limit", l.velocity), ("acceleration limit", l.acceleration)]
            {
                if !(v.is_finite() && v > 0.0) {
                    return Err(crate::ModelError::Invalid {
                        element: format!("joint `{}`", j.name),
                        message: format!(
                            "{field} is {v}; a controller needs a finite positive value (set it in the companion TOML)"
                        ),
                    });
                }
            }
        }
        Ok(())
    }
}
