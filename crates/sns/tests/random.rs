//! Property tests on random problems (issue 3 "Verified"): command inside the box, primary
//! task exact at the LP-optimal scale (clarabel), the primary command the minimum-norm one at
//! that scale (clarabel's QP), lower tasks never disturb higher ones, no
//! NaN, the fixed and the generic-size paths agree. Case count: `TANDEM_SNS_CASES`
//! (default 20 000).

#![allow(clippy::needless_range_loop)]

mod common;

use std::cell::RefCell;

use common::{
    Gen, Lp, Rng, box_least_squares_residual, cases, lp, lp_tol, min_norm_qp, random_problem,
};
use nalgebra::DMatrix;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use tandem_sns::{
    DynProblem, DynWorkspace, FixedProblem, FixedWorkspace, InfeasibleCommand, LevelStatus,
    SolverOptions, Status, solve,
};

fn fixed_problem(g: &Gen, k: usize) -> FixedProblem {
    let mut p = FixedProblem::new(g.n).unwrap();
    p.set_box(&g.lower, &g.upper, None).unwrap();
    for t in &g.tasks[..k] {
        if t.joint {
            p.push_joint_task(&t.dx).unwrap();
        } else {
            p.push_task(&t.j, &t.dx, &t.drift).unwrap();
        }
    }
    p
}

#[derive(Default, Debug)]
struct Stats {
    cases: u64,
    lp_compared: u64,
    /// clarabel failed numerically (the case is still checked for everything else).
    lp_undecided: u64,
    /// Mismatches beyond 1e-9 re-checked with clarabel at 1e-15.
    lp_refined: u64,
    scaled: u64,
    infeasible: u64,
    worst_scale_err: f64,
    worst_task_err: f64,
    worst_box: f64,
    worst_disturb: f64,
    /// Primary commands compared with clarabel's minimum-norm QP at the solver's scale.
    qp_compared: u64,
    /// clarabel did not solve the QP (a single feasible point within rounding, mostly).
    qp_undecided: u64,
    /// Largest `(‖u‖ − ‖u_qp‖) / (1 + ‖u_qp‖)` and `‖u − u_qp‖ / (1 + ‖u_qp‖)`.
    worst_qp_excess: f64,
    worst_qp_dist: f64,
    /// Infeasible primaries whose command was compared with clarabel's box least squares (C5).
    lsq_compared: u64,
    lsq_undecided: u64,
    /// Largest `(‖J u + c‖ − ‖J u_qp + c‖) / (1 + ‖J u_qp + c‖)`.
    worst_lsq_excess: f64,
    /// Most iterations of a solve with the nearest command (the primary level's and the
    /// search's; the search's cap is twice `max_iterations`).
    max_nearest_iterations: usize,
    max_iterations: usize,
}

/// `‖J u + drift‖`.
fn residual_norm(j: &DMatrix<f64>, u: &[f64], drift: &[f64]) -> f64 {
    (0..j.nrows())
        .map(|r| {
            let v = drift[r] + (0..j.ncols()).map(|c| j[(r, c)] * u[c]).sum::<f64>();
            v * v
        })
        .sum::<f64>()
        .sqrt()
}

fn residual(j: &DMatrix<f64>, u: &[f64], drift: &[f64], s: f64, dx: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    for r in 0..j.nrows() {
        let mut v = drift[r] - s * dx[r];
        for c in 0..j.ncols() {
            v += j[(r, c)] * u[c];
        }
        worst = worst.max(v.abs());
    }
    worst
}

fn check(g: &Gen, stats: &mut Stats) -> Result<(), TestCaseError> {
    let opts = SolverOptions::default();
    let k = g.tasks.len();
    let p = fixed_problem(g, k);
    let mut ws = FixedWorkspace::new(&p);
    let sol = solve(&opts, &p, &mut ws).clone();
    stats.cases += 1;
    stats.max_iterations = stats.max_iterations.max(sol.iterations());
    let u = sol.command();
    prop_assert!(u.iter().all(|v| v.is_finite()), "NaN command {:?}", sol);
    prop_assert!(sol.scales().iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
    for i in 0..g.n {
        let out = (g.lower[i] - u[i]).max(u[i] - g.upper[i]).max(0.0);
        stats.worst_box = stats.worst_box.max(out);
        prop_assert!(out <= 1e-12, "joint {i} outside the box by {out}");
    }
    prop_assert_ne!(sol.status(), Status::BadInput);
    prop_assert_ne!(sol.status(), Status::Degenerate, "iteration cap: {:?}", g);
    // Primary task against the LP.
    let t = &g.tasks[0];
    if !t.joint {
        let lp = lp(&t.j, &t.dx, &t.drift, &g.lower, &g.upper);
        let scale = 1.0 + t.dx.iter().chain(&t.drift).fold(0.0f64, |a, v| a.max(v.abs()));
        match lp {
            Lp::Undecided => stats.lp_undecided += 1,
            Lp::Infeasible => {
                prop_assert_eq!(
                    sol.status(),
                    Status::Infeasible,
                    "LP infeasible, solver {:?} {:?}",
                    sol.scales(),
                    g
                );
                stats.infeasible += 1;
                // C5, braking (the default): the braking command, here the box point nearest 0.
                for i in 0..g.n {
                    prop_assert_eq!(u[i], 0.0f64.clamp(g.lower[i], g.upper[i]));
                }
                // C5, nearest: the box's command nearest to meeting the drift.
                let nearest =
                    SolverOptions { infeasible: InfeasibleCommand::NearestToDrift, ..opts };
                let sol = solve(&nearest, &p, &mut ws);
                prop_assert_eq!(sol.status(), Status::Infeasible);
                stats.max_nearest_iterations = stats.max_nearest_iterations.max(sol.iterations());
                let u = sol.command();
                for i in 0..g.n {
                    prop_assert!(
                        g.lower[i] <= u[i] && u[i] <= g.upper[i],
                        "joint {i} outside the box"
                    );
                }
                match box_least_squares_residual(&t.j, &t.drift, &g.lower, &g.upper, 1e-12) {
                    None => stats.lsq_undecided += 1,
                    Some(r_qp) => {
                        let r = residual_norm(&t.j, u, &t.drift);
                        let excess = (r - r_qp) / (1.0 + r_qp);
                        stats.worst_lsq_excess = stats.worst_lsq_excess.max(excess);
                        stats.lsq_compared += 1;
                        prop_assert!(
                            excess <= 1e-7,
                            "drift residual {r} above the box optimum {r_qp}: {u:?}, {g:?}"
                        );
                    }
                }
            }
            Lp::Optimum(s_lp) => {
                prop_assert_ne!(
                    sol.status(),
                    Status::Infeasible,
                    "LP optimum {}, solver infeasible",
                    s_lp
                );
                let s = sol.scales()[0];
                let mut err = (s - s_lp.clamp(0.0, 1.0)).abs();
                if err > 1e-9 {
                    // An interior-point optimum is only as accurate as its tolerance allows on
                    // ill-conditioned (degenerate) LPs: ask clarabel again, at 1e-15.
                    stats.lp_refined += 1;
                    if let Lp::Optimum(s2) =
                        lp_tol(&t.j, &t.dx, &t.drift, &g.lower, &g.upper, 1e-15)
                    {
                        err = (s - s2.clamp(0.0, 1.0)).abs();
                    }
                }
                stats.worst_scale_err = stats.worst_scale_err.max(err);
                stats.lp_compared += 1;
                if s < 1.0 {
                    stats.scaled += 1;
                }
                prop_assert!(err <= 1e-9, "scale {s} vs LP {s_lp}: {g:?}");
                let res = residual(&t.j, u, &t.drift, s, &t.dx) / scale;
                stats.worst_task_err = stats.worst_task_err.max(res);
                prop_assert!(res <= 1e-9, "primary residual {res}");
                check_min_norm(g, s, stats)?;
            }
        }
    }
    // Lower tasks never disturb higher ones: the truncated stacks give the same higher-task
    // values and scales.
    if sol.status() != Status::Infeasible {
        for h in 1..k {
            let ph = fixed_problem(g, h);
            let mut wsh = FixedWorkspace::new(&ph);
            let sh = solve(&opts, &ph, &mut wsh);
            for l in 0..h {
                prop_assert_eq!(sh.scales()[l], sol.scales()[l]);
                let tl = &g.tasks[l];
                if tl.joint {
                    continue;
                }
                let uh = sh.command();
                for r in 0..tl.j.nrows() {
                    let (mut a, mut b) = (0.0, 0.0);
                    for c in 0..g.n {
                        a += tl.j[(r, c)] * u[c];
                        b += tl.j[(r, c)] * uh[c];
                    }
                    let d = (a - b).abs() / (1.0 + b.abs());
                    stats.worst_disturb = stats.worst_disturb.max(d);
                    prop_assert!(d <= 1e-9, "task {l} disturbed by lower tasks: {d}");
                }
            }
        }
        for (l, st) in sol.level_status().iter().enumerate() {
            if *st == LevelStatus::Full {
                prop_assert_eq!(sol.scales()[l], 1.0);
            }
        }
    }
    // The generic-size path runs the same algorithm.
    let mut pd = DynProblem::new_dynamic(g.n, 6, 3).unwrap();
    pd.set_box(&g.lower, &g.upper, None).unwrap();
    for t in &g.tasks {
        if t.joint {
            pd.push_joint_task(&t.dx).unwrap();
        } else {
            pd.push_task(&t.j, &t.dx, &t.drift).unwrap();
        }
    }
    let mut wsd = DynWorkspace::new(&pd);
    let sd = solve(&opts, &pd, &mut wsd);
    prop_assert_eq!(sd.command(), u);
    prop_assert_eq!(sd.scales(), sol.scales());
    Ok(())
}

/// The primary command alone (no lower task) is the minimum-norm command at its scale: against
/// clarabel's QP, no larger in norm and the same vector (the minimiser is unique).
fn check_min_norm(g: &Gen, s: f64, stats: &mut Stats) -> Result<(), TestCaseError> {
    let p = fixed_problem(g, 1);
    let mut ws = FixedWorkspace::new(&p);
    let u = solve(&SolverOptions::default(), &p, &mut ws).command().to_vec();
    let t = &g.tasks[0];
    let Some(q) = min_norm_qp(&t.j, &t.dx, &t.drift, s, &g.lower, &g.upper, 1e-12) else {
        stats.qp_undecided += 1;
        return Ok(());
    };
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (nu, nq) = (norm(&u), norm(&q));
    let excess = (nu - nq) / (1.0 + nq);
    let dist = norm(&u.iter().zip(&q).map(|(a, b)| a - b).collect::<Vec<_>>()) / (1.0 + nq);
    stats.qp_compared += 1;
    stats.worst_qp_excess = stats.worst_qp_excess.max(excess);
    stats.worst_qp_dist = stats.worst_qp_dist.max(dist);
    prop_assert!(excess <= 1e-8, "norm {nu} above the QP's {nq}: {u:?} vs {q:?}, {g:?}");
    prop_assert!(dist <= 1e-5, "command {u:?} vs QP {q:?} ({dist}): {g:?}");
    Ok(())
}

#[test]
fn random_problems_match_lp_and_stay_in_box() {
    let n = cases(20_000);
    let mut runner =
        TestRunner::new(Config { cases: n, failure_persistence: None, ..Config::default() });
    let stats = RefCell::new(Stats::default());
    let result = runner.run(&any::<u64>(), |seed| {
        let g = random_problem(&mut Rng(seed));
        check(&g, &mut stats.borrow_mut())
    });
    let stats = stats.into_inner();
    println!("{stats:#?}");
    if let Err(e) = result {
        panic!("{e}");
    }
    // The comparisons ran: the LP decided nearly every case, the scaled branch was reached,
    // and the minimum-norm QP was compared on most of them (a reference that silently fails
    // would leave the checks above empty).
    assert_eq!(stats.cases, u64::from(n), "{stats:#?}");
    assert!(stats.lp_undecided * 100 <= stats.cases, "{stats:#?}");
    assert!(stats.scaled * 10 >= stats.lp_compared, "{stats:#?}");
    assert!(stats.qp_compared * 10 >= stats.lp_compared * 8, "{stats:#?}");
    assert!(stats.infeasible > 0 && stats.lsq_compared * 10 >= stats.infeasible * 8, "{stats:#?}");
}

/// A case drawn by a test run (seed 4376850949348948498): the scale is 0 and joint 7's column
/// is zero, so the minimum-norm command has `u₇ = 0`, which the solver gives; clarabel left it
/// at −1.3e-5 (a norm 1.7e-10 above the minimum, within its tolerance), and the comparison
/// failed until the reference fixed such joints at the box point nearest to 0.
#[test]
fn a_joint_the_task_does_not_see_is_compared_at_its_minimiser() {
    let g = random_problem(&mut Rng(4376850949348948498));
    let mut stats = Stats::default();
    check(&g, &mut stats).unwrap();
    assert_eq!(stats.qp_compared, 1, "{stats:#?}");
}
