//! The coordinated-motion controller of Tandem: `docs/equations.md` (1)–(28) assembled into one
//! real-time step ([`Controller::step`]), and a runtime that runs it on its own thread
//! ([`runtime`]).
//!
//! Modules follow the equations: [`head`] (the head input's rules, I5), [`sphere`]
//! (Algorithm 1), [`tasks`] ((2)–(8), (16)–(20), (26)), [`avoidance`] ((21)–(23)), [`ssm`]
//! (ISO/TS 15066), [`step`] ((24)–(28), the integration and the assembly), [`diagnostics`]
//! (the per-cycle record).

pub mod avoidance;
pub mod columns;
pub mod diagnostics;
pub mod handover;
pub mod head;
pub mod params;
pub mod perception;
pub mod port;
pub mod runtime;
pub mod sphere;
pub mod ssm;
pub mod step;
pub mod tasks;

pub use diagnostics::{Diagnostics, MAX_CONTROL_POINTS, StepStatus};
pub use head::{HeadFilter, HeadRejection, HeadSample, HeadStatus};
pub use params::{ControllerParams, Mode, ParamError, SsmParams};
pub use port::{CommandStream, PortCounters};
pub use sphere::SphereDecision;
pub use step::{ControlError, Controller, DepthInput, Perception, StepInput, StepOutput};
