//! Tandem as a ROS 2 node over DDS (pure Rust: `ros2-client` on RustDDS, no ROS installation):
//! the controller's inputs from ROS topics (head pose, depth images and camera info, joint
//! states, mode commands), its joint commands in the forms ros2_control's position controllers
//! take, and its state as diagnostics, target, clearances and RViz markers. docs/ros2.md
//! describes topics, types, frames, QoS and the configuration file.
//!
//! - [`config`]: the TOML configuration ([`RosConfig`]); loopback-only DDS by default.
//! - [`msg`]: the ROS 2 Jazzy message types, as serde structs in wire order.
//! - [`convert`]: checked conversion of every incoming message (rejections are typed).
//! - [`publish`]: the outgoing messages, and [`StatusSource`] for caller-added diagnostics.
//! - [`node`]: the running node ([`RosNode`]).

pub mod config;
pub mod convert;
pub mod fri_step;
pub mod msg;
pub mod node;
pub mod port;
pub mod publish;
pub mod status;

pub use config::{Network, RosConfig};
pub use fri_step::PacedStep;
pub use node::{NodeError, RosNode, Summary};
pub use port::{PortLimits, RosRobot};
pub use publish::{ExtraStatus, FriLinkStatus, Level, RobotPortStatus, StatusSource};
pub use status::StatusPublisher;
