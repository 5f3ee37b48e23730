//! The solver's input record: a box on the joint command and a stack of tasks in strict
//! priority (`docs/equations.md` (25)–(28), `docs/sns.md`).
//!
//! Storage has a capacity fixed at construction (`N` joint slots, `M` task rows) and active
//! dimensions `n ≤ N − 1` (one slot is the task-scale variable of the solver's first phase), so
//! the same type serves the fixed-size real-time path ([`FixedProblem`], stack matrices) and a
//! generic-size path ([`DynProblem`], heap matrices allocated once).

use nalgebra::{Const, DefaultAllocator, Dim, Dyn, Matrix, OMatrix, OVector, RawStorage, U6, U8};

use crate::linalg::SnsAllocator;

/// Largest joint count of the fixed-size path.
pub const MAX_JOINTS: usize = 7;
/// Largest task dimension of the fixed-size path.
pub const MAX_TASK_DIM: usize = 6;
/// Largest magnitude accepted in a problem (products of a few such numbers stay finite).
pub const MAX_MAGNITUDE: f64 = 1e100;

/// Number of task slots a [`FixedProblem`] is created with.
pub const MAX_TASKS: usize = 4;

/// Joint capacity of the fixed-size path (`MAX_JOINTS + 1`).
pub type FixedJoints = U8;
/// Task-row capacity of the fixed-size path (`MAX_TASK_DIM`).
pub type FixedRows = U6;
/// Fixed-capacity problem: `n ≤ 7`, task dimensions `≤ 6`, up to [`MAX_TASKS`] tasks.
pub type FixedProblem = Problem<FixedJoints, FixedRows>;
/// Generic-size problem (heap storage, allocated once by [`Problem::new_dynamic`]).
pub type DynProblem = Problem<Dyn, Dyn>;

/// What a task asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskKind {
    /// Operational task `J u + c = s ẋ` (`u` the joint command, `c` the drift `J̇q̇` at
    /// acceleration level, zero at velocity level, `ẋ` the desired task velocity/acceleration).
    Operational,
    /// Configuration-space objective `u ← u_prev + s P̄ z` (IROS 2012 Algorithm 4, the paper's
    /// (27)–(28)): `z` an n-vector, e.g. `−D q̇ − k_g ∇H`, projected so that it changes neither
    /// the higher tasks nor any joint saturated above it.
    Joint,
}

/// One level of the stack.
#[derive(Clone, Debug)]
pub struct Task<N: Dim, M: Dim>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    pub(crate) kind: TaskKind,
    pub(crate) m: usize,
    pub(crate) jacobian: OMatrix<f64, M, N>,
    pub(crate) desired: OVector<f64, M>,
    pub(crate) drift: OVector<f64, M>,
    pub(crate) z: OVector<f64, N>,
    /// Largest row norm of the Jacobian: the reference of the rank tolerance.
    pub(crate) norm: f64,
}

/// A malformed problem (the solver reports it as [`crate::Status::BadInput`]).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum InputError {
    /// A dimension is zero or beyond the capacity.
    #[error("dimension {what} = {value} outside 1..={max}")]
    Size {
        /// Which dimension.
        what: &'static str,
        /// The value given.
        value: usize,
        /// The largest value allowed.
        max: usize,
    },
    /// A slice has the wrong length.
    #[error("{what}: expected {expected} numbers, got {got}")]
    Length {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A NaN or infinity where a finite number is required.
    #[error("non-finite value in {what} (task {task})")]
    NonFinite {
        /// Which field.
        what: &'static str,
        /// Task index (0 for the box).
        task: usize,
    },
    /// A magnitude beyond [`MAX_MAGNITUDE`] (it could overflow inside the solver).
    #[error("value beyond 1e100 in magnitude in {what} (task {task})")]
    OutOfRange {
        /// Which field.
        what: &'static str,
        /// Task index (0 for the box).
        task: usize,
    },
    /// `lower > upper` on a joint.
    #[error("empty box on joint {joint}: lower {lower} > upper {upper}")]
    EmptyBox {
        /// Joint index.
        joint: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A configuration-space task anywhere but last.
    #[error("a configuration-space (joint) task must be the last of the stack")]
    JointTaskNotLast,
}

/// The problem: `n` joints, a box `lower ≤ u ≤ upper` on the command, a fallback (braking)
/// command, and `k` tasks, first = highest priority.
#[derive(Clone, Debug)]
pub struct Problem<N: Dim, M: Dim>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    pub(crate) n: usize,
    pub(crate) lower: OVector<f64, N>,
    pub(crate) upper: OVector<f64, N>,
    pub(crate) brake: OVector<f64, N>,
    pub(crate) tasks: Vec<Task<N, M>>,
    pub(crate) k: usize,
    pub(crate) n_cap: N,
    pub(crate) m_cap: M,
}

impl FixedProblem {
    /// A fixed-capacity problem with `n ≤ 7` joints and [`MAX_TASKS`] task slots; no task yet,
    /// box `[−∞, ∞]` replaced by zeros (set it before solving).
    pub fn new(n: usize) -> Result<Self, InputError> {
        Self::with_capacity(Const::<8>, Const::<6>, n, MAX_TASKS)
    }
}

impl DynProblem {
    /// A generic-size problem: `n` joints, task dimensions up to `max_task_dim`, up to
    /// `max_tasks` tasks. All storage is allocated here, none by the solver.
    pub fn new_dynamic(
        n: usize,
        max_task_dim: usize,
        max_tasks: usize,
    ) -> Result<Self, InputError> {
        if max_task_dim == 0 {
            return Err(InputError::Size { what: "max_task_dim", value: 0, max: usize::MAX });
        }
        Self::with_capacity(Dyn(n + 1), Dyn(max_task_dim), n, max_tasks)
    }
}

impl<N: Dim, M: Dim> Problem<N, M>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    fn with_capacity(n_cap: N, m_cap: M, n: usize, max_tasks: usize) -> Result<Self, InputError> {
        let max_n = n_cap.value() - 1;
        if n == 0 || n > max_n {
            return Err(InputError::Size { what: "n", value: n, max: max_n });
        }
        let one = Const::<1>;
        let task = Task {
            kind: TaskKind::Operational,
            m: 0,
            jacobian: OMatrix::zeros_generic(m_cap, n_cap),
            desired: OVector::zeros_generic(m_cap, one),
            drift: OVector::zeros_generic(m_cap, one),
            z: OVector::zeros_generic(n_cap, one),
            norm: 0.0,
        };
        Ok(Self {
            n,
            lower: OVector::zeros_generic(n_cap, one),
            upper: OVector::zeros_generic(n_cap, one),
            brake: OVector::zeros_generic(n_cap, one),
            tasks: vec![task; max_tasks],
            k: 0,
            n_cap,
            m_cap,
        })
    }

    /// Number of joints.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Largest task dimension this problem can hold.
    pub fn max_task_dim(&self) -> usize {
        self.m_cap.value()
    }

    /// Largest number of tasks this problem can hold.
    pub fn max_tasks(&self) -> usize {
        self.tasks.len()
    }

    /// Lower bounds of the box (length `n`).
    pub fn lower(&self) -> &[f64] {
        &self.lower.as_slice()[..self.n]
    }

    /// Upper bounds of the box (length `n`).
    pub fn upper(&self) -> &[f64] {
        &self.upper.as_slice()[..self.n]
    }

    /// Sets the box and the fallback command (the braking command of
    /// [`crate::shape_acceleration_box`]; `None` = the point of the box nearest to zero).
    pub fn set_box(
        &mut self,
        lower: &[f64],
        upper: &[f64],
        brake: Option<&[f64]>,
    ) -> Result<(), InputError> {
        let n = self.n;
        check_len("lower", lower, n)?;
        check_len("upper", upper, n)?;
        if let Some(b) = brake {
            check_len("brake", b, n)?;
        }
        for i in 0..n {
            self.lower[i] = lower[i];
            self.upper[i] = upper[i];
            self.brake[i] = brake.map_or_else(|| crate::clamp(0.0, lower[i], upper[i]), |b| b[i]);
        }
        Ok(())
    }

    /// Sets the box and the braking command from shaped joint boxes
    /// ([`crate::shape_acceleration_box`]).
    pub fn set_box_from(&mut self, boxes: &[crate::JointBox]) -> Result<(), InputError> {
        if boxes.len() != self.n {
            return Err(InputError::Length { what: "boxes", expected: self.n, got: boxes.len() });
        }
        for (i, b) in boxes.iter().enumerate() {
            self.lower[i] = b.lower;
            self.upper[i] = b.upper;
            self.brake[i] = b.brake;
        }
        Ok(())
    }

    /// Empties the stack (task storage is kept).
    pub fn clear_tasks(&mut self) {
        self.k = 0;
    }

    fn next_slot(&mut self) -> Result<&mut Task<N, M>, InputError> {
        if self.k >= self.tasks.len() {
            return Err(InputError::Size {
                what: "task count",
                value: self.k + 1,
                max: self.tasks.len(),
            });
        }
        if self.k > 0 && self.tasks[self.k - 1].kind == TaskKind::Joint {
            return Err(InputError::JointTaskNotLast);
        }
        self.k += 1;
        Ok(&mut self.tasks[self.k - 1])
    }

    /// Appends an operational task `J u + drift = s desired` (`J` is `m × n`, any nalgebra
    /// storage; `drift` = `J̇q̇` at acceleration level, zeros at velocity level).
    pub fn push_task<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
        &mut self,
        jacobian: &Matrix<f64, R, C, S>,
        desired: &[f64],
        drift: &[f64],
    ) -> Result<(), InputError> {
        let (m, n, m_max) = (jacobian.nrows(), self.n, self.m_cap.value());
        if m == 0 || m > m_max {
            return Err(InputError::Size { what: "task dimension", value: m, max: m_max });
        }
        if jacobian.ncols() != n {
            return Err(InputError::Length {
                what: "jacobian columns",
                expected: n,
                got: jacobian.ncols(),
            });
        }
        check_len("desired", desired, m)?;
        check_len("drift", drift, m)?;
        let t = self.next_slot()?;
        t.kind = TaskKind::Operational;
        t.m = m;
        t.norm = 0.0;
        for r in 0..m {
            let mut row = 0.0;
            for c in 0..n {
                t.jacobian[(r, c)] = jacobian[(r, c)];
                row += jacobian[(r, c)] * jacobian[(r, c)];
            }
            t.norm = t.norm.max(row.sqrt());
            t.desired[r] = desired[r];
            t.drift[r] = drift[r];
        }
        Ok(())
    }

    /// Appends the configuration-space objective `z` (length `n`); it must be the last task.
    pub fn push_joint_task(&mut self, z: &[f64]) -> Result<(), InputError> {
        let n = self.n;
        check_len("z", z, n)?;
        let t = self.next_slot()?;
        t.kind = TaskKind::Joint;
        t.m = n;
        for i in 0..n {
            t.z[i] = z[i];
        }
        Ok(())
    }

    /// Checks the problem: finite numbers within [`MAX_MAGNITUDE`] everywhere, `lower ≤ upper`.
    pub fn validate(&self) -> Result<(), InputError> {
        let n = self.n;
        for i in 0..n {
            let (lo, hi) = (self.lower[i], self.upper[i]);
            check_value(lo, "box", 0)?;
            check_value(hi, "box", 0)?;
            if lo > hi {
                return Err(InputError::EmptyBox { joint: i, lower: lo, upper: hi });
            }
        }
        for (ti, t) in self.tasks[..self.k].iter().enumerate() {
            match t.kind {
                TaskKind::Operational => {
                    for r in 0..t.m {
                        for c in 0..n {
                            check_value(t.jacobian[(r, c)], "J", ti)?;
                        }
                        check_value(t.desired[r], "desired", ti)?;
                        check_value(t.drift[r], "drift", ti)?;
                    }
                }
                TaskKind::Joint => {
                    for i in 0..n {
                        check_value(t.z[i], "z", ti)?;
                    }
                }
            }
        }
        Ok(())
    }
}

fn check_value(v: f64, what: &'static str, task: usize) -> Result<(), InputError> {
    if !v.is_finite() {
        Err(InputError::NonFinite { what, task })
    } else if v.abs() > MAX_MAGNITUDE {
        Err(InputError::OutOfRange { what, task })
    } else {
        Ok(())
    }
}

fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), InputError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(InputError::Length { what, expected, got: v.len() })
    }
}
