//! Robot model and kinematics for Tandem.
//!
//! - [`RobotModel`]: the immutable description of a serial arm, loaded from a URDF and its
//!   companion TOML ([`RobotModel::load`]) or built in ([`RobotModel::builtin`]: `lwr4`,
//!   `iiwa14`, `panda`), with collision geometry and control points.
//! - [`KinematicsData`] + [`forward_kinematics`]: poses, Jacobians and drift terms of the
//!   end-effector and of every control point in one allocation-free pass.
//!
//! The file formats are documented in `docs/robot-description.md`.

mod builtin;
pub mod config;
pub mod description;
mod error;
pub mod kinematics;
mod load;
pub mod urdf;

pub use builtin::NAMES as BUILTIN_ROBOTS;
pub use config::RobotConfig;
pub use description::{
    BodyId, CollisionShape, ControlPoint, Frame, Joint, JointKind, JointLimits, PointLocation,
    RobotModel, Shape,
};
pub use error::{KinematicsError, ModelError};
pub use kinematics::{
    FrameKinematics, KinematicsData, PointKinematics, chain_length, forward_kinematics, reach,
};
pub use urdf::ChainSpec;

/// The linear-algebra crate of the public API, re-exported so callers use the same version.
pub use nalgebra;

/// The largest number of moving joints a chain may have (fixed-capacity buffers).
pub const MAX_DOF: usize = 8;
