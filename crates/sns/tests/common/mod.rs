//! Shared helpers of the SNS integration tests: a seeded generator of random problems and an
//! independent LP oracle (clarabel) for the primary task scale.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use nalgebra::DMatrix;

/// SplitMix64: a tiny deterministic generator, seeded by proptest.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    pub fn normal(&mut self) -> f64 {
        // Box–Muller.
        let u1 = self.unit().max(1e-300);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// One task of a generated problem.
#[derive(Clone, Debug)]
pub struct GenTask {
    pub j: DMatrix<f64>,
    pub dx: Vec<f64>,
    pub drift: Vec<f64>,
    /// Configuration-space objective instead of an operational task.
    pub joint: bool,
}

/// A generated problem.
#[derive(Clone, Debug)]
pub struct Gen {
    pub n: usize,
    pub acc: bool,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub tasks: Vec<GenTask>,
}

/// Random `m × n` matrix of rank `r`.
pub fn random_rank(rng: &mut Rng, m: usize, n: usize, r: usize) -> DMatrix<f64> {
    let a = DMatrix::from_fn(m, r, |_, _| rng.normal());
    let b = DMatrix::from_fn(r, n, |_, _| rng.normal());
    a * b
}

/// Random problem as the issue asks: J of rank ≤ m ≤ n, boxes containing 0, random task
/// vectors, velocity or acceleration level, 1–3 tasks (sometimes a last configuration-space
/// objective).
pub fn random_problem(rng: &mut Rng) -> Gen {
    let n = if rng.unit() < 0.7 { 7 } else { 2 + rng.below(6) };
    let acc = rng.unit() < 0.5;
    let mut lower = Vec::with_capacity(n);
    let mut upper = Vec::with_capacity(n);
    for _ in 0..n {
        let lo = -rng.range(0.0, 2.0);
        let hi = rng.range(0.0, 2.0);
        // Now and then a bound exactly at 0 (a braking joint).
        let (lo, hi) = match rng.below(10) {
            0 => (0.0, hi),
            1 => (lo, 0.0),
            _ => (lo, hi),
        };
        lower.push(lo);
        upper.push(hi);
    }
    let k = 1 + rng.below(3);
    let mut tasks = Vec::new();
    for level in 0..k {
        if level == k - 1 && level > 0 && rng.unit() < 0.3 {
            let z: Vec<f64> = (0..n).map(|_| 2.0 * rng.normal()).collect();
            tasks.push(GenTask {
                j: DMatrix::identity(n, n),
                dx: z,
                drift: vec![0.0; n],
                joint: true,
            });
            break;
        }
        let m = 1 + rng.below(n.min(6));
        // Rank 1..m; rank-deficient one time in ten (when m > 1).
        let r = if rng.unit() < 0.1 { 1 + rng.below(m) } else { m };
        let mut j = if r == m {
            DMatrix::from_fn(m, n, |_, _| rng.normal())
        } else {
            random_rank(rng, m, n, r)
        };
        if rng.unit() < 0.1 {
            // A zero Jacobian column.
            let c = rng.below(n);
            j.column_mut(c).fill(0.0);
        }
        let mag = [0.1, 1.0, 3.0, 10.0][rng.below(4)];
        let consistent = r < m || rng.unit() < 0.3;
        let dx: Vec<f64> = if consistent {
            // In the range of J.
            let y = nalgebra::DVector::from_fn(n, |_, _| rng.normal() * mag);
            (&j * y).iter().copied().collect()
        } else {
            (0..m).map(|_| rng.normal() * mag).collect()
        };
        let drift: Vec<f64> = if acc && rng.unit() < 0.8 {
            // Drift J·x_f with x_f inside the box most of the time (s = 0 feasible), else random.
            if rng.unit() < 0.8 {
                let xf = nalgebra::DVector::from_fn(n, |i, _| rng.range(lower[i], upper[i]));
                (&j * xf).iter().map(|v| -v).collect()
            } else {
                (0..m).map(|_| rng.normal()).collect()
            }
        } else {
            vec![0.0; m]
        };
        tasks.push(GenTask { j, dx, drift, joint: false });
    }
    Gen { n, acc, lower, upper, tasks }
}

/// The oracle at clarabel tolerances 1e-12 (gap and feasibility).
pub fn lp(j: &DMatrix<f64>, dx: &[f64], drift: &[f64], lower: &[f64], upper: &[f64]) -> Lp {
    lp_tol(j, dx, drift, lower, upper, 1e-12)
}

/// [`lp`] for hand-built cases: `None` when infeasible.
pub fn lp_scale(
    j: &DMatrix<f64>,
    dx: &[f64],
    drift: &[f64],
    lower: &[f64],
    upper: &[f64],
) -> Option<f64> {
    lp(j, dx, drift, lower, upper).unwrap_opt()
}

/// Independent LP oracle (clarabel, gap and feasibility tolerance `tol`; on a numerical
/// failure once more at 1e-10 without equilibration): `max s s.t. J u + drift = s dx, lower ≤ u ≤ upper, 0 ≤ s ≤ 1`.
pub fn lp_tol(
    j: &DMatrix<f64>,
    dx: &[f64],
    drift: &[f64],
    lower: &[f64],
    upper: &[f64],
    tol: f64,
) -> Lp {
    let (m, n) = (j.nrows(), j.ncols());
    let nv = n + 1;
    // Equalities E z = b, E = [J, −dx], b = −drift. Interior-point solvers dislike dependent
    // equality rows: keep the independent combinations Uᵣᵀ E z = Uᵣᵀ b (SVD of E), and call an
    // inconsistent system infeasible.
    let e = DMatrix::from_fn(m, nv, |r, c| if c < n { j[(r, c)] } else { -dx[r] });
    let rhs = nalgebra::DVector::from_fn(m, |r, _| -drift[r]);
    let svd = e.clone().svd(true, false);
    let smax = svd.singular_values.max();
    let keep: Vec<usize> =
        (0..svd.singular_values.len()).filter(|&i| svd.singular_values[i] > 1e-10 * smax).collect();
    let u = svd.u.as_ref().unwrap();
    let mut proj = rhs.clone();
    for &i in &keep {
        let c = u.column(i);
        proj -= c * c.dot(&rhs);
    }
    if proj.norm() > 1e-9 * (1.0 + rhs.norm()) {
        return Lp::Infeasible;
    }
    let me = keep.len();
    // Rows: me equalities, then nv upper bounds, then nv lower bounds.
    let mut dense = vec![vec![0.0; nv]; me + 2 * nv];
    let mut b = vec![0.0; me + 2 * nv];
    for (row, &i) in keep.iter().enumerate() {
        let c = u.column(i);
        for v in 0..nv {
            dense[row][v] = (0..m).map(|r| c[r] * e[(r, v)]).sum();
        }
        b[row] = c.dot(&rhs);
    }
    let m = me;
    for i in 0..nv {
        dense[m + i][i] = 1.0;
        b[m + i] = if i < n { upper[i] } else { 1.0 };
        dense[m + nv + i][i] = -1.0;
        b[m + nv + i] = if i < n { -lower[i] } else { 0.0 };
    }
    let a = CscMatrix::from(&dense);
    let p = CscMatrix::<f64>::zeros((nv, nv));
    let mut q = vec![0.0; nv];
    q[n] = -1.0;
    let cones = [ZeroConeT(m), NonnegativeConeT(2 * nv)];
    // Tight tolerances first; on a numerical failure once more with looser ones and no
    // equilibration. `Undecided` only if both fail.
    for (tol, equilibrate) in [(tol, true), (1e-10, false)] {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .equilibrate_enable(equilibrate)
            .max_iter(400)
            .build()
            .unwrap();
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                return Lp::Optimum(solver.solution.x[n]);
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Lp::Infeasible;
            }
            _ => {}
        }
    }
    Lp::Undecided
}

/// Outcome of the LP oracle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lp {
    /// Optimal primary scale.
    Optimum(f64),
    /// No feasible point.
    Infeasible,
    /// clarabel failed numerically twice.
    Undecided,
}

impl Lp {
    /// The optimum, `None` when infeasible; panics when undecided (hand-built cases).
    pub fn unwrap_opt(self) -> Option<f64> {
        match self {
            Lp::Optimum(s) => Some(s),
            Lp::Infeasible => None,
            Lp::Undecided => panic!("clarabel could not decide"),
        }
    }
}

/// Number of random cases: `TANDEM_SNS_CASES` or the default.
pub fn cases(default: u32) -> u32 {
    std::env::var("TANDEM_SNS_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Independent QP oracle (clarabel, tolerances `tol`): the minimum-norm command at scale `s`,
/// `min ‖u‖² s.t. J u + drift = s dx, lower ≤ u ≤ upper`; `None` when clarabel does not solve
/// it (a feasible set that is a single point within rounding, or a numerical failure).
pub fn min_norm_qp(
    j: &DMatrix<f64>,
    dx: &[f64],
    drift: &[f64],
    s: f64,
    lower: &[f64],
    upper: &[f64],
    tol: f64,
) -> Option<Vec<f64>> {
    let (m, n) = (j.nrows(), j.ncols());
    // Independent equality rows only (SVD), as in `lp_tol`.
    let rhs = nalgebra::DVector::from_fn(m, |r, _| s * dx[r] - drift[r]);
    let svd = j.clone().svd(true, false);
    let smax = svd.singular_values.max();
    let keep: Vec<usize> =
        (0..svd.singular_values.len()).filter(|&i| svd.singular_values[i] > 1e-10 * smax).collect();
    let uu = svd.u.as_ref().unwrap();
    // A joint with a zero column does not enter the task: its minimiser is the box point
    // nearest to 0, stated as an equality (an interior-point solve leaves such a variable only
    // as near to it as its tolerance, up to 1e-5 away at 1e-12).
    let idle: Vec<usize> = (0..n).filter(|&v| j.column(v).iter().all(|&x| x == 0.0)).collect();
    let me = keep.len() + idle.len();
    let mut dense = vec![vec![0.0; n]; me + 2 * n];
    let mut b = vec![0.0; me + 2 * n];
    for (row, &i) in keep.iter().enumerate() {
        let c = uu.column(i);
        for v in 0..n {
            dense[row][v] = (0..m).map(|r| c[r] * j[(r, v)]).sum();
        }
        b[row] = c.dot(&rhs);
    }
    for (k, &v) in idle.iter().enumerate() {
        dense[keep.len() + k][v] = 1.0;
        b[keep.len() + k] = 0.0f64.clamp(lower[v], upper[v]);
    }
    for i in 0..n {
        dense[me + i][i] = 1.0;
        b[me + i] = upper[i];
        dense[me + n + i][i] = -1.0;
        b[me + n + i] = -lower[i];
    }
    let a = CscMatrix::from(&dense);
    let p = CscMatrix::identity(n);
    let q = vec![0.0; n];
    let cones = [ZeroConeT(me), NonnegativeConeT(2 * n)];
    let settings = qp_settings(tol);
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved => Some(solver.solution.x.clone()),
        _ => None,
    }
}

/// Independent QP oracle (clarabel, tolerance `tol`) of C5: `min ‖J u + drift‖²` over the box;
/// returns `‖J u + drift‖` at its solution (the optimal residual is unique even where the
/// minimiser is not).
pub fn box_least_squares_residual(
    j: &DMatrix<f64>,
    drift: &[f64],
    lower: &[f64],
    upper: &[f64],
    tol: f64,
) -> Option<f64> {
    let (m, n) = (j.nrows(), j.ncols());
    // ½ uᵀ(JᵀJ)u + (Jᵀ drift)ᵀ u: P's upper triangle, as clarabel reads it.
    let jtj = j.transpose() * j;
    let p: Vec<Vec<f64>> =
        (0..n).map(|r| (0..n).map(|c| if c >= r { jtj[(r, c)] } else { 0.0 }).collect()).collect();
    let q: Vec<f64> = (0..n).map(|c| (0..m).map(|r| j[(r, c)] * drift[r]).sum()).collect();
    let mut dense = vec![vec![0.0; n]; 2 * n];
    let mut b = vec![0.0; 2 * n];
    for i in 0..n {
        dense[i][i] = 1.0;
        b[i] = upper[i];
        dense[n + i][i] = -1.0;
        b[n + i] = -lower[i];
    }
    let settings = qp_settings(tol);
    let (p, a) = (CscMatrix::from(&p), CscMatrix::from(&dense));
    let cones = [NonnegativeConeT(2 * n)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let u = &solver.solution.x;
            let r2: f64 = (0..m)
                .map(|r| {
                    let v = drift[r] + (0..n).map(|c| j[(r, c)] * u[c]).sum::<f64>();
                    v * v
                })
                .sum();
            Some(r2.sqrt())
        }
        _ => None,
    }
}

/// clarabel's settings for the QP oracles: quiet, gap and feasibility tolerance `tol`.
fn qp_settings(tol: f64) -> clarabel::solver::DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .max_iter(400)
        .build()
        .unwrap()
}
