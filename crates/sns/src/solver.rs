//! The SNS solver (`docs/equations.md` (25)–(28)). See `docs/sns.md` for the
//! algorithm, the optimality argument and the tolerances.
//!
//! * Primary task: SNS in feasible-path form. The command moves from a point inside the box
//!   along the minimum-norm direction of the free joints, first until the drift is met
//!   (`J u + c = 0·ẋ`, the task scale being a variable of its own), then while the task scale
//!   grows to 1. A free joint that reaches its bound is saturated (the most critical joint of
//!   the SNS scaling factor); when the free joints lose rank, the T-RO paper's Lagrange
//!   multiplier test releases a saturated joint whose multiplier has the wrong sign. When no
//!   joint qualifies the multipliers are an LP certificate: the scale is the LP optimum.
//!   Then, at that scale, a primal active-set QP on the bounds moves to the minimum-norm
//!   command (the path's start adds self-motion when it is not 0).
//! * Lower operational tasks: IROS 2012 Algorithm 3 with projectors (minimum-norm least squares
//!   in the null space of the higher tasks), best scale kept, never applied when even scale 0
//!   leaves the box.
//! * A last configuration-space task: IROS 2012 Algorithm 4 with the auxiliary projector (27)
//!   that also freezes every joint saturated above it, scaled as in (28).

use nalgebra::{Const, DefaultAllocator, Dim, OMatrix, OVector};

use crate::linalg::{LeastSquares, SnsAllocator};
use crate::problem::{InputError, Problem, Task, TaskKind};

/// Solver options: immutable, shared by any number of workspaces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverOptions {
    /// Relative rank tolerance of the pseudoinverse: a pivot `|R_kk| ≤ rank_tol · |R_00|` of
    /// the pivoted QR counts as zero. Also decides the rank test of the SNS loop.
    pub rank_tol: f64,
    /// Iteration cap of each level (saturations + releases); reaching it gives
    /// [`Status::Degenerate`] with the feasible command found so far.
    pub max_iterations: usize,
    /// The command when the primary task's drift cannot be met inside the box (C5).
    pub infeasible: InfeasibleCommand,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self { rank_tol: 1e-10, max_iterations: 64, infeasible: InfeasibleCommand::Brake }
    }
}

/// What [`solve`] commands when not even the primary task's drift can be met inside the box
/// ([`Status::Infeasible`], docs/equations.md C5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InfeasibleCommand {
    /// The braking command of [`Problem::set_box`](crate::Problem::set_box).
    #[default]
    Brake,
    /// The command of the box nearest to meeting the drift (least squares): continuous with
    /// the feasible solutions at the boundary of feasibility, where braking is not (the
    /// braking cycle's state is feasible again, and the arm chatters between the two). The
    /// braking command if the search hits twice the iteration cap.
    NearestToDrift,
}

/// Overall outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Every task met in full (all scales 1).
    Ok,
    /// The primary task is met exactly at its largest feasible scale; some task is scaled or
    /// not applied.
    Scaled,
    /// Even the drift of the primary task (scale 0) cannot be met inside the box: the command
    /// is the braking command or the box's command nearest to meeting the drift, as
    /// [`SolverOptions::infeasible`] says; all scales 0, lower levels not applied.
    Infeasible,
    /// The primary level hit the iteration cap. While raising the scale: the command is inside
    /// the box and meets the primary task at the (possibly sub-optimal) scale reported; before
    /// the drift was met: the braking command, scales 0.
    Degenerate,
    /// Malformed input (NaN, infinity, empty box): the command is the braking command clamped
    /// into the box (joints with a non-finite box get 0); see [`Solution::input_error`].
    BadInput,
}

impl Status {
    /// The name used in solution files.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Scaled => "scaled",
            Status::Infeasible => "infeasible",
            Status::Degenerate => "degenerate",
            Status::BadInput => "bad_input",
        }
    }
}

/// Outcome of one level of the stack.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LevelStatus {
    /// Met in full, scale 1.
    Full,
    /// Met at a scale in `[0, 1)`.
    Scaled,
    /// Not applied (scale 0, command unchanged): it cannot be met inside the box even at
    /// scale 0, or it has no effect in the null space of the higher tasks.
    NotApplied,
    /// Not reached (a higher level failed or the input is bad).
    Skipped,
}

/// Variable states of the primary level.
const FREE: i8 = 0;
const AT_LOWER: i8 = -1;
const AT_UPPER: i8 = 1;
const FIXED: i8 = 2;
/// A saturated joint every command reaching the primary LP-optimal scale has on that bound
/// (its certificate multiplier is not zero): never released by [`min_norm`].
const PIN_LOWER: i8 = -3;
const PIN_UPPER: i8 = 3;

/// The solver's output record.
#[derive(Clone, Debug)]
pub struct Solution<N: Dim>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    command: OVector<f64, N>,
    scales: Vec<f64>,
    levels: Vec<LevelStatus>,
    sat_level: OVector<u8, N>,
    sat_side: OVector<i8, N>,
    status: Status,
    input_error: Option<InputError>,
    iterations: usize,
    n: usize,
    k: usize,
}

impl<N: Dim> Solution<N>
where
    DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    /// The joint command `u` (velocity or acceleration), length `n`, always inside the box.
    pub fn command(&self) -> &[f64] {
        &self.command.as_slice()[..self.n]
    }
    /// Task scales in priority order (length `k`).
    pub fn scales(&self) -> &[f64] {
        &self.scales[..self.k]
    }
    /// Per-level outcome (length `k`).
    pub fn level_status(&self) -> &[LevelStatus] {
        &self.levels[..self.k]
    }
    /// Overall status.
    pub fn status(&self) -> Status {
        self.status
    }
    /// Why the input was rejected, for [`Status::BadInput`].
    pub fn input_error(&self) -> Option<InputError> {
        self.input_error
    }
    /// Iterations (saturations, releases, re-solves) of all levels.
    pub fn iterations(&self) -> usize {
        self.iterations
    }
    /// The level (1-based) at which joint `i` was saturated, 0 if it is free, and the bound it
    /// sits on (−1 lower, +1 upper, 0 a zero-width box).
    pub fn saturation(&self, i: usize) -> (usize, i8) {
        (self.sat_level[i] as usize, self.sat_side[i])
    }
    /// Joints saturated at `level` (1-based).
    pub fn saturated_at(&self, level: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.n).filter(move |&i| self.sat_level[i] as usize == level)
    }
}

/// Everything the solver writes, allocated once ([`Workspace::new`]) for a problem's capacity.
#[derive(Clone, Debug)]
pub struct Workspace<N: Dim, M: Dim>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    ls: LeastSquares<N, M>,
    x: OVector<f64, N>,
    state: OVector<i8, N>,
    idx: OVector<usize, N>,
    dx: OVector<f64, N>,
    a: OVector<f64, N>,
    b: OVector<f64, N>,
    u: OVector<f64, N>,
    best_a: OVector<f64, N>,
    best_b: OVector<f64, N>,
    dn: OVector<f64, N>,
    col: OVector<f64, N>,
    sat_order: OVector<usize, N>,
    sat_order_side: OVector<i8, N>,
    dir: OVector<f64, M>,
    rhs: OVector<f64, M>,
    res: OVector<f64, M>,
    /// Orthonormal basis (`n × d`) of the null space of the higher tasks.
    z: OMatrix<f64, N, N>,
    d: usize,
    /// The current level's basis (`n × d̄`): `z` less this level's saturated joints.
    zbar: OMatrix<f64, N, N>,
    dbar: usize,
    ztmp: OMatrix<f64, N, N>,
    s: f64,
    s_state: i8,
    /// Phase 1's scale column in the factorisation is `−ẋ · s_column` (see [`pack_free`]); the
    /// least-squares step of the scale is multiplied back by it.
    s_column: f64,
    /// The primary path saturated or released a joint (its command may hold self-motion).
    moved: bool,
    /// `ls` holds the factorization of the primary task's free columns (`ws.idx` maps them).
    factored_free: bool,
    iterations: usize,
    solution: Solution<N>,
}

enum Advance {
    Reached,
    Stuck,
    Limit,
}

fn norm2<D: Dim, S: nalgebra::RawStorage<f64, D>>(
    v: &nalgebra::Matrix<f64, D, Const<1>, S>,
    len: usize,
) -> f64 {
    let mut s = 0.0;
    for i in 0..len {
        s += v[i] * v[i];
    }
    s
}

impl<N: Dim, M: Dim> Workspace<N, M>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    /// A workspace for problems of `problem`'s capacity (same `N`, `M`, at most as many tasks).
    pub fn new(problem: &Problem<N, M>) -> Self {
        let (nc, mc, one) = (problem.n_cap, problem.m_cap, Const::<1>);
        let k = problem.tasks.len();
        Self {
            ls: LeastSquares::new(nc, mc),
            x: OVector::zeros_generic(nc, one),
            state: OVector::from_element_generic(nc, one, 0),
            idx: OVector::from_element_generic(nc, one, 0),
            dx: OVector::zeros_generic(nc, one),
            a: OVector::zeros_generic(nc, one),
            b: OVector::zeros_generic(nc, one),
            u: OVector::zeros_generic(nc, one),
            best_a: OVector::zeros_generic(nc, one),
            best_b: OVector::zeros_generic(nc, one),
            dn: OVector::zeros_generic(nc, one),
            col: OVector::zeros_generic(nc, one),
            sat_order: OVector::from_element_generic(nc, one, 0),
            sat_order_side: OVector::from_element_generic(nc, one, 0),
            dir: OVector::zeros_generic(mc, one),
            rhs: OVector::zeros_generic(mc, one),
            res: OVector::zeros_generic(mc, one),
            z: OMatrix::zeros_generic(nc, nc),
            d: 0,
            zbar: OMatrix::zeros_generic(nc, nc),
            dbar: 0,
            ztmp: OMatrix::zeros_generic(nc, nc),
            s: 0.0,
            s_state: AT_LOWER,
            s_column: 1.0,
            moved: false,
            factored_free: false,
            iterations: 0,
            solution: Solution {
                command: OVector::zeros_generic(nc, one),
                scales: vec![0.0; k],
                levels: vec![LevelStatus::Skipped; k],
                sat_level: OVector::from_element_generic(nc, one, 0),
                sat_side: OVector::from_element_generic(nc, one, 0),
                status: Status::BadInput,
                input_error: None,
                iterations: 0,
                n: 0,
                k: 0,
            },
        }
    }

    /// The last solution.
    pub fn solution(&self) -> &Solution<N> {
        &self.solution
    }
}

/// Solves `problem` into `ws` and returns the solution; never panics, never allocates, never
/// returns a non-finite command.
pub fn solve<'w, N: Dim, M: Dim>(
    opts: &SolverOptions,
    problem: &Problem<N, M>,
    ws: &'w mut Workspace<N, M>,
) -> &'w Solution<N>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let n = problem.n;
    let k = problem.k.min(ws.solution.scales.len());
    ws.iterations = 0;
    {
        let sol = &mut ws.solution;
        sol.n = n;
        sol.k = k;
        sol.input_error = None;
        for l in 0..k {
            sol.scales[l] = 0.0;
            sol.levels[l] = LevelStatus::Skipped;
        }
        for i in 0..n {
            sol.sat_level[i] = 0;
            sol.sat_side[i] = 0;
        }
    }
    let valid = if problem.k > ws.solution.scales.len() || problem.n_cap.value() != ws.x.len() {
        Err(InputError::Size {
            what: "workspace capacity",
            value: problem.k,
            max: ws.solution.scales.len(),
        })
    } else {
        problem.validate()
    };
    if let Err(e) = valid {
        brake(problem, ws, Status::BadInput);
        ws.solution.input_error = Some(e);
        return &ws.solution;
    }
    let mut status = Status::Ok;
    // Without an operational primary task the command starts from the braking command.
    for i in 0..n {
        let b = problem.brake[i];
        ws.x[i] =
            crate::clamp(if b.is_finite() { b } else { 0.0 }, problem.lower[i], problem.upper[i]);
    }
    if k > 0 {
        let t = &problem.tasks[0];
        let first = match t.kind {
            TaskKind::Operational => primary(opts, problem, t, ws),
            TaskKind::Joint => {
                // A stack made of one configuration-space objective: project with P = I.
                identity_basis(n, ws);
                joint_level(problem, t, 0, ws);
                Ok(Status::Ok)
            }
        };
        match first {
            Err(Status::Infeasible)
                if opts.infeasible == InfeasibleCommand::NearestToDrift
                    && nearest_to_drift(opts, problem, t, ws) =>
            {
                // C5: the box's command nearest to meeting the drift, all scales 0.
                for i in 0..n {
                    ws.solution.command[i] =
                        crate::clamp(ws.x[i], problem.lower[i], problem.upper[i]);
                }
                ws.solution.status = Status::Infeasible;
                ws.solution.iterations = ws.iterations;
                ws.solution.levels[0] = LevelStatus::NotApplied;
                return &ws.solution;
            }
            Err(st) => {
                brake(problem, ws, st);
                ws.solution.levels[0] = LevelStatus::NotApplied;
                return &ws.solution;
            }
            Ok(s) => status = s,
        }
        if k > 1 {
            // Z₁: basis of null(J₁).
            identity_basis(n, ws);
            null_update(opts, problem, t, ws);
            for l in 1..k {
                let t = &problem.tasks[l];
                match t.kind {
                    TaskKind::Operational => lower_level(opts, problem, t, l, ws, l + 1 < k),
                    TaskKind::Joint => joint_level(problem, t, l, ws),
                }
            }
        }
    }
    if (0..n).any(|i| !ws.x[i].is_finite())
        || ws.solution.scales[..k].iter().any(|s| !s.is_finite())
    {
        // Defensive (not seen in tests): a numerical breakdown gives the braking command.
        for l in 0..k {
            ws.solution.scales[l] = 0.0;
            ws.solution.levels[l] = LevelStatus::Skipped;
        }
        brake(problem, ws, Status::Degenerate);
        return &ws.solution;
    }
    for i in 0..n {
        // Defensive: the command is inside the box by construction; clamp the rounding.
        ws.solution.command[i] = crate::clamp(ws.x[i], problem.lower[i], problem.upper[i]);
    }
    if status == Status::Ok && ws.solution.levels[..k].iter().any(|&l| l != LevelStatus::Full) {
        status = Status::Scaled;
    }
    ws.solution.status = status;
    ws.solution.iterations = ws.iterations;
    &ws.solution
}

/// `Z₀ = I`.
fn identity_basis<N: Dim, M: Dim>(n: usize, ws: &mut Workspace<N, M>)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    ws.z.fill(0.0);
    for i in 0..n {
        ws.z[(i, i)] = 1.0;
    }
    ws.d = n;
}

/// The braking command, clamped into the box; non-finite entries become 0.
fn brake<N: Dim, M: Dim>(problem: &Problem<N, M>, ws: &mut Workspace<N, M>, status: Status)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    for i in 0..problem.n {
        let (lo, hi, b) = (problem.lower[i], problem.upper[i], problem.brake[i]);
        let b = if b.is_finite() { b } else { 0.0 };
        ws.solution.command[i] = if lo.is_finite() && hi.is_finite() && lo <= hi {
            crate::clamp(b, lo, hi)
        } else {
            0.0
        };
    }
    ws.solution.status = status;
    ws.solution.iterations = ws.iterations;
}

/// Primary level: `Ok(Ok | Scaled | Degenerate)` with the command in `ws.x` (meeting the task
/// at the scale reached), or `Err(Infeasible | Degenerate)` when the caller must brake.
fn primary<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
) -> Result<Status, Status>
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    // Start strictly inside the box, at the point nearest to 0 of the box shrunk by 1/8 of its
    // width per side (a joint with a zero-width box is fixed).
    for i in 0..n {
        let (lo, hi) = (p.lower[i], p.upper[i]);
        let w = hi - lo;
        if w > 0.0 {
            ws.x[i] = crate::clamp(0.0, lo + w / 8.0, hi - w / 8.0);
            ws.state[i] = FREE;
        } else {
            ws.x[i] = lo;
            ws.state[i] = FIXED;
        }
    }
    // Phase 1: reach J u + c = s ẋ with the scale s ∈ [0, 1] a variable (column −ẋ) that
    // starts at 1 (on its upper bound): in the common case the full task is reached at once;
    // otherwise the multiplier test releases s, which then moves down as far as needed.
    ws.s = 1.0;
    ws.s_state = AT_UPPER;
    // A path from 0 that never saturates stays in the row space of J: minimum-norm already.
    ws.moved = (0..n).any(|i| ws.state[i] == FREE && ws.x[i] != 0.0);
    ws.factored_free = false;
    for r in 0..m {
        let mut v = t.desired[r] - t.drift[r];
        for c in 0..n {
            v -= t.jacobian[(r, c)] * ws.x[c];
        }
        ws.dir[r] = v;
    }
    let mut end = Advance::Reached;
    if norm2(&ws.dir, m) > 0.0 {
        end = advance(opts, p, t, ws, true, 1.0).0;
    }
    match end {
        Advance::Stuck => return Err(Status::Infeasible),
        // The command meets neither the drift nor the task yet: brake.
        Advance::Limit => return Err(Status::Degenerate),
        Advance::Reached => {}
    }
    // Phase 2: the scale grows; J du = ẋ ds. Stuck below 1: `ws.res` is the LP certificate.
    let budget = 1.0 - ws.s;
    let mut certified = false;
    if budget > 0.0 {
        for r in 0..m {
            ws.dir[r] = t.desired[r];
        }
        if norm2(&ws.dir, m) > 0.0 {
            let (end, theta) = advance(opts, p, t, ws, false, budget);
            ws.s += theta;
            match end {
                Advance::Limit => {
                    return Ok(finish_primary(opts, p, t, ws, Status::Degenerate, false));
                }
                Advance::Stuck => certified = true,
                Advance::Reached => {}
            }
        } else {
            ws.s = 1.0;
        }
    }
    if ws.s >= 1.0 {
        ws.s = 1.0;
    }
    let st = if ws.s < 1.0 { Status::Scaled } else { Status::Ok };
    Ok(finish_primary(opts, p, t, ws, st, certified))
}

/// C5: when no command of the box meets the primary task's drift (`J u + c = 0`), the command
/// of the box nearest to meeting it, `u ∈ argmin ‖J u + c‖` over the box, into `ws.x`. Bounded
/// least squares by active sets: from the box point nearest 0, the free joints take the
/// minimum-norm least-squares step toward the target, shortened at the first bound they reach
/// (that joint is held there); after a full step, the held joint whose column has the largest
/// component along the residual on its improving side is released. The residual never grows
/// and a released joint moves inward (its column has a component outside the free joints'
/// range), so the loop ends at the optimality conditions: every held joint's column pushes
/// the residual toward its bound. `false` when it does not end within twice the iteration cap.
fn nearest_to_drift<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
) -> bool
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    for i in 0..n {
        let (lo, hi) = (p.lower[i], p.upper[i]);
        ws.x[i] = crate::clamp(0.0, lo, hi);
        ws.state[i] = if lo == hi {
            FIXED
        } else if ws.x[i] == lo {
            AT_LOWER
        } else if ws.x[i] == hi {
            AT_UPPER
        } else {
            FREE
        };
    }
    let mut released = usize::MAX;
    for _ in 0..2 * opts.max_iterations {
        ws.iterations += 1;
        drift_residual(n, t, ws);
        let nf = pack_free(p, t, ws, false);
        let mut alpha = 1.0;
        let mut block = usize::MAX;
        if nf > 0 {
            ws.ls.factor(m, nf, opts.rank_tol, t.norm);
            ws.ls.solve(&ws.dir, &mut ws.dx, &mut ws.res);
            for q in 0..nf {
                let (v, d) = (ws.idx[q], ws.dx[q]);
                let Some(step) = room(ws.x[v], d, p.lower[v], p.upper[v]) else {
                    continue;
                };
                if step.max(0.0) < alpha {
                    alpha = step.max(0.0);
                    block = q;
                }
            }
            for q in 0..nf {
                let v = ws.idx[q];
                ws.x[v] += alpha * ws.dx[q];
            }
        }
        ws.factored_free = false;
        if block != usize::MAX {
            let v = ws.idx[block];
            if v == released && alpha == 0.0 {
                // The joint just released would leave its bound outward at once: only
                // rounding can do that, the conditions hold to rounding.
                ws.state[v] = if ws.dx[block] > 0.0 { AT_UPPER } else { AT_LOWER };
                return true;
            }
            let up = ws.dx[block] > 0.0;
            ws.x[v] = if up { p.upper[v] } else { p.lower[v] };
            ws.state[v] = if up { AT_UPPER } else { AT_LOWER };
            released = usize::MAX;
            continue;
        }
        // Full step: the residual is orthogonal to the free columns. Release the held joint
        // that helps most, if any.
        drift_residual(n, t, ws);
        let best = release_candidate(n, t, &ws.state, FIXED, &ws.dir, norm2(&ws.dir, m).sqrt());
        if best == usize::MAX {
            return true;
        }
        ws.state[best] = FREE;
        released = best;
    }
    false
}

/// The multiplier test: of the variables held at a bound — the joints, and index `n` the
/// scale (column `−ẋ`) when `s_state` holds it — the one whose column `a` has the largest
/// `−side · νᵀa / ‖a‖` above `1e-9 ‖ν‖` (`nu_norm`), i.e. that helps most to reduce the
/// residual `ν` when it moves inward; `usize::MAX` when none does.
fn release_candidate<N: Dim, M: Dim>(
    n: usize,
    t: &Task<N, M>,
    state: &OVector<i8, N>,
    s_state: i8,
    nu: &OVector<f64, M>,
    nu_norm: f64,
) -> usize
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let mut best = usize::MAX;
    let mut best_score = 1e-9 * nu_norm;
    for i in 0..=n {
        let st = if i < n { state[i] } else { s_state };
        if st != AT_LOWER && st != AT_UPPER {
            continue;
        }
        let (mut g, mut cn) = (0.0, 0.0);
        for r in 0..t.m {
            let c = if i < n { t.jacobian[(r, i)] } else { -t.desired[r] };
            g += nu[r] * c;
            cn += c * c;
        }
        if cn == 0.0 {
            continue;
        }
        let score = -(st as f64) * g / cn.sqrt();
        if score > best_score {
            best_score = score;
            best = i;
        }
    }
    best
}

/// How far `x` may move along `d` before it leaves `[lo, hi]`, in units of `d`; `None` for
/// `d = 0`.
fn room(x: f64, d: f64, lo: f64, hi: f64) -> Option<f64> {
    if d > 0.0 {
        Some((hi - x) / d)
    } else if d < 0.0 {
        Some((lo - x) / d)
    } else {
        None
    }
}

/// `ws.dir = −c − J ws.x`: what the command leaves of the primary task's drift.
fn drift_residual<N: Dim, M: Dim>(n: usize, t: &Task<N, M>, ws: &mut Workspace<N, M>)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    for r in 0..t.m {
        let mut v = -t.drift[r];
        for c in 0..n {
            v -= t.jacobian[(r, c)] * ws.x[c];
        }
        ws.dir[r] = v;
    }
}

/// Polishes the task residual with the free joints, moves to the minimum-norm command at the
/// scale reached ([`min_norm`]), records scale and saturations. `certified`: `ws.res` holds the
/// LP certificate `ν` of a scale below 1.
fn finish_primary<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
    status: Status,
    certified: bool,
) -> Status
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let n = p.n;
    ws.s = crate::clamp(ws.s, 0.0, 1.0);
    if ws.moved {
        if certified {
            pin_certified(p, t, ws);
        }
        min_norm(opts, p, t, ws, certified);
    } else {
        polish(opts, p, t, ws);
    }
    let sol = &mut ws.solution;
    sol.scales[0] = ws.s;
    sol.levels[0] = if ws.s >= 1.0 { LevelStatus::Full } else { LevelStatus::Scaled };
    for i in 0..n {
        let st = ws.state[i];
        if st != FREE {
            sol.sat_level[i] = 1;
            sol.sat_side[i] = match st {
                FIXED => 0,
                PIN_LOWER => AT_LOWER,
                PIN_UPPER => AT_UPPER,
                _ => st,
            };
        }
    }
    status
}

/// One minimum-norm correction of the task residual on the free joints (skipped when the path
/// kept the task to rounding already, the common case).
fn polish<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    for r in 0..m {
        let mut v = ws.s * t.desired[r] - t.drift[r];
        for c in 0..n {
            v -= t.jacobian[(r, c)] * ws.x[c];
        }
        ws.rhs[r] = v;
    }
    let mut worst: f64 = 0.0;
    let mut size: f64 = 1.0;
    for r in 0..m {
        worst = worst.max(ws.rhs[r].abs());
        size = size.max(t.desired[r].abs()).max(t.drift[r].abs());
    }
    if worst > 1e-14 * size {
        let nf = pack_free(p, t, ws, false);
        ws.ls.factor(m, nf, opts.rank_tol, t.norm);
        ws.ls.solve(&ws.rhs, &mut ws.dx, &mut ws.res);
        for q in 0..nf {
            let i = ws.idx[q];
            ws.x[i] = crate::clamp(ws.x[i] + ws.dx[q], p.lower[i], p.upper[i]);
        }
    }
}

/// Pins the saturated joints whose certificate multiplier `νᵀJ_i` is not zero (every command
/// at the optimal scale has them on that bound: `νᵀJ u ≤ νᵀJ u_now` over the box, with equality
/// only there) and frees the others, so that [`min_norm`] starts from a free set that keeps the
/// rank of the joints it may move.
fn pin_certified<N: Dim, M: Dim>(p: &Problem<N, M>, t: &Task<N, M>, ws: &mut Workspace<N, M>)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    let nu = norm2(&ws.res, m).sqrt();
    for i in 0..n {
        let st = ws.state[i];
        if st != AT_LOWER && st != AT_UPPER {
            continue;
        }
        let (mut g, mut cn) = (0.0, 0.0);
        for r in 0..m {
            g += ws.res[r] * t.jacobian[(r, i)];
            cn += t.jacobian[(r, i)] * t.jacobian[(r, i)];
        }
        if g.abs() > 1e-9 * nu * cn.sqrt() {
            ws.state[i] = 3 * st;
        } else {
            ws.state[i] = FREE;
            ws.factored_free = false;
        }
    }
}

/// The minimum-norm command among those meeting the primary task at the scale reached:
/// `min ‖u‖² s.t. J u + c = s ẋ, lower ≤ u ≤ upper` by a primal active-set method on the
/// bounds, started from the feasible command of the path. Each iteration goes from `u` toward
/// the minimum-norm solution on the free joints (the others held); a joint that reaches a bound
/// on the way is held there; at that solution, a held joint whose multiplier
/// `μ_i = (Jᵀλ)_i − u_i` (`u_F = J_Fᵀλ`) has the wrong sign for its bound is released. Free
/// columns keep the rank of the movable ones throughout (the start frees every held joint when
/// they do not), so `Jᵀλ` is unique. The scale, the pinned joints ([`pin_certified`]) and the
/// zero-width joints do not move. At the iteration cap the feasible command reached is kept.
fn min_norm<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
    certified: bool,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    let mut checked_rank = certified;
    for _ in 0..opts.max_iterations {
        ws.iterations += 1;
        let nf = if ws.factored_free {
            // The path's last factorization is of this free set.
            ws.factored_free = false;
            (0..n).filter(|&i| ws.state[i] == FREE).count()
        } else {
            let nf = pack_free(p, t, ws, false);
            ws.ls.factor(m, nf, opts.rank_tol, t.norm);
            nf
        };
        if !checked_rank {
            checked_rank = true;
            if ws.ls.rank() < m && (0..n).any(|i| matches!(ws.state[i], AT_LOWER | AT_UPPER)) {
                // The held joints carry rank the free ones lack: start with all of them free.
                for i in 0..n {
                    if matches!(ws.state[i], AT_LOWER | AT_UPPER) {
                        ws.state[i] = FREE;
                    }
                }
                continue;
            }
        }
        for r in 0..m {
            let mut v = ws.s * t.desired[r] - t.drift[r];
            for c in 0..n {
                if ws.state[c] != FREE {
                    v -= t.jacobian[(r, c)] * ws.x[c];
                }
            }
            ws.rhs[r] = v;
        }
        ws.ls.solve(&ws.rhs, &mut ws.dx, &mut ws.res);
        // Ratio test from u toward the solution on the free joints.
        let mut alpha = 1.0;
        let mut block = usize::MAX;
        let mut block_up = false;
        for q in 0..nf {
            let v = ws.idx[q];
            let d = ws.dx[q] - ws.x[v];
            let Some(step) = room(ws.x[v], d, p.lower[v], p.upper[v]) else {
                continue;
            };
            if step < alpha {
                alpha = step.max(0.0);
                block = q;
                block_up = d > 0.0;
            }
        }
        if block != usize::MAX {
            for q in 0..nf {
                let v = ws.idx[q];
                ws.x[v] += alpha * (ws.dx[q] - ws.x[v]);
            }
            let v = ws.idx[block];
            ws.x[v] = if block_up { p.upper[v] } else { p.lower[v] };
            ws.state[v] = if block_up { AT_UPPER } else { AT_LOWER };
            continue;
        }
        for q in 0..nf {
            let v = ws.idx[q];
            ws.x[v] = crate::clamp(ws.dx[q], p.lower[v], p.upper[v]);
        }
        let size = (0..n).fold(1.0f64, |a, i| a.max(ws.x[i].abs()));
        // The minimum-norm solution for this held set: release the held joint whose
        // multiplier is most wrong; none: optimal (KKT).
        ws.ls.multipliers(&mut ws.rhs);
        let mut best = usize::MAX;
        let mut best_v = 1e-9 * size;
        for i in 0..n {
            let st = ws.state[i];
            if st != AT_LOWER && st != AT_UPPER {
                continue;
            }
            let mut g = 0.0;
            for r in 0..m {
                g += t.jacobian[(r, i)] * ws.rhs[r];
            }
            let wrong = if st == AT_UPPER { ws.x[i] - g } else { g - ws.x[i] };
            if wrong > best_v {
                best_v = wrong;
                best = i;
            }
        }
        if best == usize::MAX {
            return;
        }
        ws.state[best] = FREE;
    }
}

/// Writes the transposed free columns of the primary task into the least-squares buffer;
/// returns their count (`ws.idx` maps them back; index `n` is the scale variable).
fn pack_free<N: Dim, M: Dim>(
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
    with_s: bool,
) -> usize
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    let mut nf = 0;
    for i in 0..n {
        if ws.state[i] == FREE {
            ws.idx[nf] = i;
            for r in 0..m {
                ws.ls.at[(nf, r)] = t.jacobian[(r, i)];
            }
            nf += 1;
        }
    }
    if with_s && ws.s_state == FREE {
        ws.idx[nf] = n;
        ws.s_column = scale_column(t);
        for r in 0..m {
            ws.ls.at[(nf, r)] = -t.desired[r] * ws.s_column;
        }
        nf += 1;
    }
    nf
}

/// The factor that brings phase 1's scale column `−ẋ` to the Jacobian's norm (`docs/sns.md`,
/// "Tolerances"): the rank test is relative to the largest pivot, and a task acceleration two
/// orders of magnitude above the Jacobian's entries would otherwise push the Jacobian's weaker
/// directions under it. Scaling a column leaves the set of solutions of `A x = y` the same up
/// to the change of variable, which [`advance`] undoes.
fn scale_column<N: Dim, M: Dim>(t: &Task<N, M>) -> f64
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let desired = norm2(&t.desired, t.m).sqrt();
    if desired > 0.0 && t.norm > 0.0 && (t.norm / desired).is_finite() {
        t.norm / desired
    } else {
        1.0
    }
}

/// Moves the primary command so that the task value advances by `θ · ws.dir`, `θ ≤ budget`,
/// keeping every variable inside its bounds. Phase 1 (`with_s`) also lets the scale variable
/// move. Returns how it ended and the `θ` reached.
fn advance<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
    with_s: bool,
    budget: f64,
) -> (Advance, f64)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    let dir2 = norm2(&ws.dir, m);
    let mut theta = 0.0;
    let mut iter = 0;
    loop {
        iter += 1;
        ws.iterations += 1;
        if iter > opts.max_iterations {
            return (Advance::Limit, theta);
        }
        let nf = pack_free(p, t, ws, with_s);
        ws.ls.factor(m, nf, opts.rank_tol, t.norm);
        ws.factored_free = !(with_s && ws.s_state == FREE);
        let res2 = ws.ls.solve(&ws.dir, &mut ws.dx, &mut ws.res);
        if with_s && ws.s_state == FREE {
            ws.dx[nf - 1] *= ws.s_column;
        }
        if res2 > 1e-18 * dir2 {
            // The free joints cannot produce the direction: multiplier test. ν = residual is a
            // dual vector with νᵀJ_free = 0; a saturated variable with νᵀJ_i of the wrong sign
            // (pushing its bound) can move inward and help. None: LP certificate, stop.
            let s_state = if with_s { ws.s_state } else { FIXED };
            let best = release_candidate(n, t, &ws.state, s_state, &ws.res, res2.sqrt());
            if best == usize::MAX {
                // Within rounding of the end (the target on the boundary of the feasible set,
                // e.g. a bound at 0): the final polish absorbs the remainder.
                if theta >= budget * (1.0 - END_TOL) {
                    return (Advance::Reached, budget);
                }
                return (Advance::Stuck, theta);
            }
            ws.moved = true;
            ws.factored_free = false;
            if best < n {
                ws.state[best] = FREE;
            } else {
                ws.s_state = FREE;
            }
            continue;
        }
        // Ratio test: the first free variable to reach a bound (the most critical joint).
        let mut alpha = budget - theta;
        let mut block = usize::MAX;
        let mut block_up = false;
        for q in 0..nf {
            let v = ws.idx[q];
            let d = ws.dx[q];
            let (val, lo, hi) =
                if v < n { (ws.x[v], p.lower[v], p.upper[v]) } else { (ws.s, 0.0, 1.0) };
            let Some(step) = room(val, d, lo, hi) else {
                continue;
            };
            let step = step.max(0.0);
            if step < alpha {
                alpha = step;
                block = q;
                block_up = d > 0.0;
            }
        }
        for q in 0..nf {
            let v = ws.idx[q];
            if v < n {
                ws.x[v] += alpha * ws.dx[q];
            } else {
                ws.s += alpha * ws.dx[q];
            }
        }
        theta += alpha;
        if block == usize::MAX {
            return (Advance::Reached, budget);
        }
        ws.moved = true;
        ws.factored_free = false;
        let v = ws.idx[block];
        let side = if block_up { AT_UPPER } else { AT_LOWER };
        if v < n {
            ws.x[v] = if block_up { p.upper[v] } else { p.lower[v] };
            ws.state[v] = side;
        } else {
            ws.s = if block_up { 1.0 } else { 0.0 };
            ws.s_state = side;
        }
    }
}

/// `Z ← Z · null(J Z)`: the orthonormal null-space basis of the stacked higher tasks
/// (`P_k = Z_k Z_kᵀ`, i.e. `P_{k−1} − (J P_{k−1})⁺(J P_{k−1})`), from the QR of `(J Z)ᵀ`
/// (the columns of `Q` beyond the rank). Orthogonal transformations only: no rounding leaks
/// a higher task's row space into the null space.
fn null_update<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    ws: &mut Workspace<N, M>,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m, d) = (p.n, t.m, ws.d);
    reduced_jacobian(n, m, t, &ws.z, d, &mut ws.ls);
    ws.ls.factor(m, d, opts.rank_tol, t.norm);
    let r = ws.ls.rank();
    for c in r..d {
        ws.ls.q_column(c, &mut ws.a);
        for i in 0..n {
            let mut v = 0.0;
            for l in 0..d {
                v += ws.z[(i, l)] * ws.a[l];
            }
            ws.ztmp[(i, c - r)] = v;
        }
    }
    for c in 0..d - r {
        for i in 0..n {
            ws.z[(i, c)] = ws.ztmp[(i, c)];
        }
    }
    ws.d = d - r;
}

/// Writes `(J Z)ᵀ` (`d × m`, `Z` an `n × d` basis) into the least-squares buffer.
fn reduced_jacobian<N: Dim, M: Dim>(
    n: usize,
    m: usize,
    t: &Task<N, M>,
    z: &OMatrix<f64, N, N>,
    d: usize,
    ls: &mut LeastSquares<N, M>,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    for c in 0..d {
        for r in 0..m {
            let mut v = 0.0;
            for l in 0..n {
                v += t.jacobian[(r, l)] * z[(l, c)];
            }
            ls.at[(c, r)] = v;
        }
    }
}

/// `out = Z y` for the level's basis `Z̄` (`n × d̄`).
fn lift<N: Dim, M: Dim>(n: usize, ws: &mut Workspace<N, M>, from_dx: bool)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    for i in 0..n {
        let mut v = 0.0;
        for l in 0..ws.dbar {
            v += ws.zbar[(i, l)] * ws.dx[l];
        }
        if from_dx {
            ws.a[i] = v;
        } else {
            ws.b[i] = v;
        }
    }
}

/// `P̄_jj = ‖row j of Z̄‖²`: how much joint `j` still moves in this level's null space.
fn movable<N: Dim, M: Dim>(ws: &Workspace<N, M>, j: usize) -> f64
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let mut s = 0.0;
    for l in 0..ws.dbar {
        s += ws.zbar[(j, l)] * ws.zbar[(j, l)];
    }
    s
}

/// Saturates joint `j` in the current level: `P̄ ← (I − ((I − W)P)⁺) P` restricted to one more
/// joint, done on the basis: a Householder reflection from the right maps row `j` of `Z̄` onto
/// its first column, which is dropped. When `target` is given, `δ_N` (minimum-norm in
/// `range P̄`) moves so that joint `j` of `u_prev + δ_N` equals it: `δ_N += P̄e_j (v − δ_N,j)/P̄_jj`.
fn saturate<N: Dim, M: Dim>(n: usize, ws: &mut Workspace<N, M>, j: usize, target: Option<f64>)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let d = ws.dbar;
    if let Some(v) = target {
        let pjj = movable(ws, j);
        let coef = (v - ws.dn[j]) / pjj;
        for i in 0..n {
            let mut pe = 0.0;
            for l in 0..d {
                pe += ws.zbar[(i, l)] * ws.zbar[(j, l)];
            }
            ws.dn[i] += pe * coef;
        }
        ws.dn[j] = v;
    }
    // Householder v with (row_j) H = β e_0.
    let mut norm = 0.0;
    for l in 0..d {
        norm += ws.zbar[(j, l)] * ws.zbar[(j, l)];
    }
    let norm = norm.sqrt();
    let x0 = ws.zbar[(j, 0)];
    let beta = if x0 >= 0.0 { -norm } else { norm };
    for l in 0..d {
        ws.col[l] = ws.zbar[(j, l)];
    }
    ws.col[0] = x0 - beta;
    let mut vv = 0.0;
    for l in 0..d {
        vv += ws.col[l] * ws.col[l];
    }
    if vv > 0.0 {
        let tau = 2.0 / vv;
        for i in 0..n {
            let mut s = 0.0;
            for l in 0..d {
                s += ws.zbar[(i, l)] * ws.col[l];
            }
            s *= tau;
            for l in 0..d {
                ws.zbar[(i, l)] -= s * ws.col[l];
            }
        }
    }
    for l in 1..d {
        for i in 0..n {
            ws.zbar[(i, l - 1)] = ws.zbar[(i, l)];
        }
        ws.zbar[(j, l - 1)] = 0.0;
    }
    ws.dbar = d - 1;
}

/// A joint can be saturated at this level if it still moves in the current null space
/// (`P̄_jj` above this).
const MOVABLE: f64 = 1e-12;

/// Relative distance to the end of a path treated as the end (see `advance`).
const END_TOL: f64 = 1e-9;

/// Box tolerance used when a value computed from bounds must be compared with the bound.
fn box_tol(lo: f64, hi: f64) -> f64 {
    1e-12 * (1.0 + lo.abs().max(hi.abs()))
}

/// Copies the null-space basis of the higher tasks into the level's basis.
fn start_level<N: Dim, M: Dim>(n: usize, ws: &mut Workspace<N, M>)
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    ws.dbar = ws.d;
    for c in 0..ws.d {
        for i in 0..n {
            ws.zbar[(i, c)] = ws.z[(i, c)];
        }
    }
}

/// Lower operational task `l` (IROS 2012 Algorithm 3): command `ws.x` is updated.
fn lower_level<N: Dim, M: Dim>(
    opts: &SolverOptions,
    p: &Problem<N, M>,
    t: &Task<N, M>,
    l: usize,
    ws: &mut Workspace<N, M>,
    need_null_space: bool,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (n, m) = (p.n, t.m);
    start_level(n, ws);
    for i in 0..n {
        ws.dn[i] = 0.0;
    }
    let mut best_s = -1.0;
    let mut n_sat = 0;
    let mut best_sat = 0;
    let mut r0 = 0;
    #[allow(clippy::explicit_counter_loop)] // n_sat counts saturations, not iterations
    for iter in 0..=n {
        ws.iterations += 1;
        reduced_jacobian(n, m, t, &ws.zbar, ws.dbar, &mut ws.ls);
        ws.ls.factor(m, ws.dbar, opts.rank_tol, t.norm);
        if iter == 0 {
            r0 = ws.ls.rank();
            if r0 == 0 {
                break;
            }
        } else if ws.ls.rank() < r0 {
            break;
        }
        for i in 0..n {
            ws.u[i] = ws.x[i] + ws.dn[i];
        }
        // a = Z̄ (J Z̄)⁺ ẋ ;  b = u + Z̄ (J Z̄)⁺ (−c − J u).
        for r in 0..m {
            ws.rhs[r] = t.desired[r];
        }
        ws.ls.solve(&ws.rhs, &mut ws.dx, &mut ws.res);
        lift(n, ws, true);
        for r in 0..m {
            let mut v = -t.drift[r];
            for c in 0..n {
                v -= t.jacobian[(r, c)] * ws.u[c];
            }
            ws.rhs[r] = v;
        }
        ws.ls.solve(&ws.rhs, &mut ws.dx, &mut ws.res);
        lift(n, ws, false);
        for i in 0..n {
            ws.b[i] += ws.u[i];
        }
        if !keep_best_then_saturate(p, ws, n, &mut best_s, &mut best_sat, &mut n_sat) {
            break;
        }
    }
    if best_s < 0.0 {
        ws.solution.levels[l] = LevelStatus::NotApplied;
    } else {
        apply_best(p, ws, n, l, best_s, best_sat);
    }
    if need_null_space {
        null_update(opts, p, t, ws);
    }
}

/// Result of the SNS task scaling factor (`docs/sns.md`, "Primary task").
struct Scaling {
    feasible: bool,
    s: f64,
    /// The most critical movable joint and whether it hits its upper bound.
    critical: Option<(usize, bool)>,
}

/// Applies a lower level's best feasible scale: the command, the scale, the level's status and
/// the joints it saturated.
fn apply_best<N: Dim, M: Dim>(
    p: &Problem<N, M>,
    ws: &mut Workspace<N, M>,
    n: usize,
    l: usize,
    best_s: f64,
    best_sat: usize,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    for i in 0..n {
        ws.x[i] = crate::clamp(ws.best_b[i] + best_s * ws.best_a[i], p.lower[i], p.upper[i]);
    }
    ws.solution.scales[l] = best_s;
    ws.solution.levels[l] = if best_s >= 1.0 { LevelStatus::Full } else { LevelStatus::Scaled };
    for q in 0..best_sat {
        let j = ws.sat_order[q];
        ws.solution.sat_level[j] = (l + 1) as u8;
        ws.solution.sat_side[j] = ws.sat_order_side[q];
    }
}

/// One saturation step of a lower level (Algorithm 3/4): keeps the current scale when it is the
/// best feasible one so far, then saturates the most critical joint at its bound. Returns
/// `false` when the level is done (full scale reached, or no joint limits the scale).
fn keep_best_then_saturate<N: Dim, M: Dim>(
    p: &Problem<N, M>,
    ws: &mut Workspace<N, M>,
    n: usize,
    best_s: &mut f64,
    best_sat: &mut usize,
    n_sat: &mut usize,
) -> bool
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let sc = scaling(p, ws, n);
    if sc.feasible && sc.s > *best_s {
        *best_s = sc.s;
        *best_sat = *n_sat;
        ws.best_a.copy_from(&ws.a);
        ws.best_b.copy_from(&ws.b);
        if sc.s >= 1.0 {
            return false;
        }
    }
    let Some((j, up)) = sc.critical else { return false };
    let bound = if up { p.upper[j] } else { p.lower[j] };
    saturate(n, ws, j, Some(bound - ws.x[j]));
    ws.sat_order[*n_sat] = j;
    ws.sat_order_side[*n_sat] = if up { AT_UPPER } else { AT_LOWER };
    *n_sat += 1;
    true
}

/// Task scaling factor for `u(s) = b + s a` against the box: the largest `s ∈ [0, 1]` keeping
/// every joint inside (a joint with `a_i = 0` limits nothing unless `b_i` is outside).
fn scaling<N: Dim, M: Dim>(p: &Problem<N, M>, ws: &Workspace<N, M>, n: usize) -> Scaling
where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let (mut s_lo, mut s_hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut critical = None;
    let mut crit_s = f64::INFINITY;
    let mut feasible = true;
    for i in 0..n {
        let (lo, hi) = (p.lower[i], p.upper[i]);
        let tol = box_tol(lo, hi);
        let mut dlo = lo - ws.b[i];
        let mut dhi = hi - ws.b[i];
        if dlo > 0.0 && dlo <= tol {
            dlo = 0.0;
        }
        if dhi < 0.0 && dhi >= -tol {
            dhi = 0.0;
        }
        let a = ws.a[i];
        let (smax, smin, up) = if a > 0.0 {
            (dhi / a, dlo / a, true)
        } else if a < 0.0 {
            (dlo / a, dhi / a, false)
        } else if dlo > 0.0 {
            feasible = false;
            (f64::NEG_INFINITY, f64::INFINITY, false)
        } else if dhi < 0.0 {
            feasible = false;
            (f64::NEG_INFINITY, f64::INFINITY, true)
        } else {
            continue;
        };
        s_hi = s_hi.min(smax);
        s_lo = s_lo.max(smin);
        if smax < crit_s && movable(ws, i) > MOVABLE {
            crit_s = smax;
            critical = Some((i, up));
        }
    }
    let s = s_hi.min(1.0);
    feasible = feasible && s_lo <= s_hi && s_hi >= 0.0 && s_lo <= 1.0 && s >= s_lo.max(0.0);
    if s_hi >= 1.0 && s_lo <= 1.0 {
        critical = None;
    }
    Scaling { feasible, s: if feasible { s.max(0.0) } else { 0.0 }, critical }
}

/// Configuration-space task (IROS 2012 Algorithm 4; (27)–(28)): `u ← u + δ_N + s P̄ z`, with
/// `P̄` the null-space projector of the higher tasks, of every joint saturated above (frozen
/// where it is) and of the joints saturated at this level (`δ_N` puts them on their bound).
fn joint_level<N: Dim, M: Dim>(
    p: &Problem<N, M>,
    t: &Task<N, M>,
    l: usize,
    ws: &mut Workspace<N, M>,
) where
    DefaultAllocator: SnsAllocator<N, M>,
{
    let n = p.n;
    start_level(n, ws);
    for j in 0..n {
        if ws.solution.sat_level[j] != 0 && movable(ws, j) > MOVABLE {
            saturate(n, ws, j, None);
        }
        ws.dn[j] = 0.0;
    }
    let znorm = norm2(&t.z, n);
    let mut best_s = -1.0;
    let mut n_sat = 0;
    let mut best_sat = 0;
    #[allow(clippy::explicit_counter_loop)] // n_sat counts saturations, not iterations
    for _ in 0..=n {
        ws.iterations += 1;
        // a = Z̄ Z̄ᵀ z ;  b = u_prev + δ_N (this level's saturated joints at their bounds).
        for l in 0..ws.dbar {
            let mut v = 0.0;
            for c in 0..n {
                v += ws.zbar[(c, l)] * t.z[c];
            }
            ws.dx[l] = v;
        }
        lift(n, ws, true);
        if norm2(&ws.a, n) <= 1e-24 * znorm {
            // Nothing left to move (or z projects to 0).
            break;
        }
        for i in 0..n {
            ws.b[i] = ws.x[i] + ws.dn[i];
        }
        if !keep_best_then_saturate(p, ws, n, &mut best_s, &mut best_sat, &mut n_sat) {
            break;
        }
    }
    if znorm == 0.0 {
        ws.solution.scales[l] = 1.0;
        ws.solution.levels[l] = LevelStatus::Full;
    } else if best_s < 0.0 {
        ws.solution.levels[l] = LevelStatus::NotApplied;
    } else {
        apply_best(p, ws, n, l, best_s, best_sat);
    }
}
