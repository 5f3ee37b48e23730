//! Saturation in the Null Space (SNS): prioritized task control under hard joint bounds, at
//! the velocity or the acceleration level (`docs/equations.md` (25)–(28); algorithm and
//! tolerances in `docs/sns.md`). Robot-agnostic: matrices in, joint commands out.
//!
//! Shape, after Pinocchio's model/data split:
//! * [`SolverOptions`] — immutable tolerances;
//! * [`Problem`] — the input record (box, fallback command, task stack), fixed capacity
//!   ([`FixedProblem`]: `n ≤ 7`, task dimension `≤ 6`, stack storage) or generic
//!   ([`DynProblem`]);
//! * [`Workspace`] — every buffer of the solver, allocated once; [`solve`] writes the
//!   [`Solution`] into it without allocating.
//!
//! [`shape_acceleration_box`] turns joint limits, the state and the collision-avoidance
//! velocity bounds into the box of the step; [`problem_file`] reads and writes the plain-text
//! exchange format of `docs/sns.md`, "Problem and solution files".

// Dense kernels over active dimensions of fixed-capacity storage index explicitly.
#![allow(clippy::needless_range_loop)]

mod bounds;
pub mod guard;
mod linalg;
mod problem;
pub mod problem_file;
mod solver;

pub use bounds::{BoxStatus, JointBounds, JointBox, acceleration_box, shape_acceleration_box};
pub use guard::{
    Breach, CommandGuard, GuardBreach, GuardError, GuardStats, Verdict, braking_distance,
};
pub use linalg::SnsAllocator;
pub use problem::{
    DynProblem, FixedJoints, FixedProblem, FixedRows, InputError, MAX_JOINTS, MAX_MAGNITUDE,
    MAX_TASK_DIM, MAX_TASKS, Problem, TaskKind,
};
pub use solver::{
    InfeasibleCommand, LevelStatus, Solution, SolverOptions, Status, Workspace, solve,
};

/// Workspace for a [`FixedProblem`].
pub type FixedWorkspace = Workspace<FixedJoints, FixedRows>;
/// Workspace for a [`DynProblem`].
pub type DynWorkspace = Workspace<nalgebra::Dyn, nalgebra::Dyn>;

/// `x` limited to `[lo, hi]`, without the panics of `f64::clamp`: a NaN `x` gives `lo`, and
/// `lo > hi` gives `hi`.
pub(crate) fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    let y = if x >= lo { x } else { lo };
    if y > hi { hi } else { y }
}
