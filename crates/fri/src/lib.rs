//! The robot link: the KUKA Fast Research Interface (FRI 1.x) as used by the paper's LWR4.
//!
//! - [`packet`]: the measurement and command datagrams, encoded and validated field by field
//!   from docs/fri.md, "Packets";
//! - [`link`]: the remote side's state machine and safety rules, driving a
//!   [`JointCommandSource`] (the controller);
//! - [`runner`]: the link on a UDP socket;
//! - [`cycle`]: anything stepped once per cycle (the controller, a simulated world) as the
//!   link's command source, and the link on its own thread;
//! - [`krc`]: a simulated KRC with fault injection, to test a link against;
//! - [`sources`]: a simple real command source (a slow sinusoid) for demos and tests;
//! - [`stats`]: allocation-free latency statistics.
//!
//! See `docs/fri.md`.

pub mod cycle;
pub mod krc;
pub mod link;
pub mod packet;
pub mod runner;
pub mod sources;
pub mod stats;

pub use krc::{FaultWindow, KrcConfig, KrcError, KrcFault, KrcReport, KrcSim};
pub use link::{
    ConfigError, Dropped, JointCommandSource, Link, LinkConfig, LinkPhase, LinkStats, MeasuredState,
};
pub use packet::{CommandPacket, InterfaceState, JOINTS, MeasurementPacket, PacketError, Quality};
pub use runner::{DEFAULT_LISTEN, Runner, RunnerHandle};
