//! Hand-built SNS cases (issue 3 "Verified"): all joints saturated, a task orthogonal to every
//! free joint, rank-deficient J, a zero Jacobian column, boxes that exclude 0, braking near a
//! position limit, near-singular J, bad input.

#![allow(clippy::needless_range_loop)]

mod common;

use common::lp_scale;
use nalgebra::DMatrix;
use tandem_sns::{
    FixedProblem, FixedWorkspace, InfeasibleCommand, InputError, JointBounds, LevelStatus,
    SolverOptions, Status, acceleration_box, solve,
};

/// Row-major matrix.
fn mat(rows: &[&[f64]]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |r, c| rows[r][c])
}

fn solve_one(
    j: &DMatrix<f64>,
    dx: &[f64],
    drift: &[f64],
    lo: &[f64],
    hi: &[f64],
) -> (Vec<f64>, Vec<f64>, Status) {
    let mut p = FixedProblem::new(j.ncols()).unwrap();
    p.set_box(lo, hi, None).unwrap();
    p.push_task(j, dx, drift).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let s = solve(&SolverOptions::default(), &p, &mut ws);
    (s.command().to_vec(), s.scales().to_vec(), s.status())
}

fn task_residual(j: &DMatrix<f64>, u: &[f64], drift: &[f64], s: f64, dx: &[f64]) -> f64 {
    (0..j.nrows())
        .map(|r| {
            ((0..j.ncols()).map(|c| j[(r, c)] * u[c]).sum::<f64>() + drift[r] - s * dx[r]).abs()
        })
        .fold(0.0, f64::max)
}

fn assert_in_box(u: &[f64], lo: &[f64], hi: &[f64]) {
    for i in 0..u.len() {
        assert!(
            u[i] >= lo[i] && u[i] <= hi[i],
            "joint {i}: {} not in [{}, {}]",
            u[i],
            lo[i],
            hi[i]
        );
    }
}

/// A task far beyond what the box allows saturates every joint; the scale is the LP optimum.
#[test]
fn all_joints_saturated() {
    let j = mat(&[&[1.0, 1.0, 1.0, 1.0]]);
    let (lo, hi) = (vec![-1.0; 4], vec![1.0; 4]);
    let (u, s, st) = solve_one(&j, &[100.0], &[0.0], &lo, &hi);
    assert_eq!(st, Status::Scaled);
    assert!((s[0] - 0.04).abs() < 1e-14, "{s:?}");
    assert_eq!(u, vec![1.0; 4]);
    assert!((s[0] - lp_scale(&j, &[100.0], &[0.0], &lo, &hi).unwrap()).abs() < 1e-9);
}

/// The only joints that move the task have zero-width boxes: the task gets scale 0 (the
/// drift is met), never NaN.
#[test]
fn task_orthogonal_to_all_free_joints() {
    let j = mat(&[&[0.0, 0.0, 1.0], &[0.0, 0.0, 2.0]]);
    let (lo, hi) = (vec![-1.0, -1.0, 0.5], vec![1.0, 1.0, 0.5]);
    let drift = [-0.5, -1.0];
    let (u, s, st) = solve_one(&j, &[1.0, 2.0], &drift, &lo, &hi);
    assert_eq!(st, Status::Scaled);
    assert_eq!(s[0], 0.0);
    assert_in_box(&u, &lo, &hi);
    assert!(task_residual(&j, &u, &drift, 0.0, &[1.0, 2.0]) < 1e-12);
    assert!(lp_scale(&j, &[1.0, 2.0], &drift, &lo, &hi).unwrap().abs() < 1e-9);
}

/// Duplicate rows (rank 2 of 3) with a consistent target: met in full; inconsistent: scale 0.
#[test]
fn rank_deficient_jacobian() {
    let j = mat(&[&[1.0, 0.5, 0.0, 0.2], &[1.0, 0.5, 0.0, 0.2], &[0.0, 1.0, 1.0, 0.0]]);
    let (lo, hi) = (vec![-2.0; 4], vec![2.0; 4]);
    let dx = [0.3, 0.3, -0.4];
    let (u, s, st) = solve_one(&j, &dx, &[0.0; 3], &lo, &hi);
    assert_eq!((st, s[0]), (Status::Ok, 1.0));
    assert!(task_residual(&j, &u, &[0.0; 3], 1.0, &dx) < 1e-12);
    // Inconsistent rows: no s > 0 can meet them; s = 0 is feasible (u = 0).
    let dx = [0.3, -0.3, -0.4];
    let (u, s, st) = solve_one(&j, &dx, &[0.0; 3], &lo, &hi);
    assert_eq!(st, Status::Scaled);
    assert!(s[0].abs() < 1e-15, "{s:?}");
    assert!(u.iter().all(|v| v.abs() < 1e-12));
}

/// A zero Jacobian column (a joint that does not move the task) limits nothing.
#[test]
fn zero_jacobian_column() {
    let j = mat(&[&[1.0, 0.0, 0.5], &[0.0, 0.0, 1.0]]);
    let (lo, hi) = (vec![-1.0, -0.1, -1.0], vec![1.0, 0.1, 1.0]);
    let dx = [1.2, 0.8];
    let (u, s, st) = solve_one(&j, &dx, &[0.0; 2], &lo, &hi);
    let lp = lp_scale(&j, &dx, &[0.0; 2], &lo, &hi).unwrap();
    assert!(s[0] > 0.5 && (s[0] - lp).abs() < 1e-9, "{s:?} vs {lp}");
    assert_eq!(u[1], 0.0);
    assert_ne!(st, Status::Infeasible);
}

/// Boxes that exclude 0 (every joint must brake): the LP optimum is still found; a box whose
/// drift cannot be met is `Infeasible` with the braking command, or with the box's command
/// nearest to meeting the drift when the options ask for it (C5).
#[test]
fn boxes_excluding_zero() {
    let j = mat(&[&[1.0, 1.0, 0.0], &[0.0, 1.0, 1.0]]);
    let (lo, hi) = (vec![0.5, 0.2, -3.0], vec![1.0, 0.8, -2.0]);
    let dx = [3.0, -1.0];
    let drift = [-1.0, 2.0];
    let (u, s, _) = solve_one(&j, &dx, &drift, &lo, &hi);
    assert_in_box(&u, &lo, &hi);
    let lp = lp_scale(&j, &dx, &drift, &lo, &hi);
    assert!((s[0] - lp.unwrap()).abs() < 1e-9, "{s:?} vs {lp:?}");
    assert!(task_residual(&j, &u, &drift, s[0], &dx) < 1e-12);
    // Drift that no point of the box meets.
    let mut p = FixedProblem::new(3).unwrap();
    p.set_box(&lo, &hi, Some(&[0.7, 0.3, -2.5])).unwrap();
    p.push_task(&j, &dx, &[100.0, 0.0]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let sol = solve(&SolverOptions::default(), &p, &mut ws);
    assert_eq!(sol.status(), Status::Infeasible);
    assert_eq!(sol.command(), &[0.7, 0.3, -2.5]);
    assert_eq!(sol.level_status()[0], LevelStatus::NotApplied);
    let nearest =
        SolverOptions { infeasible: InfeasibleCommand::NearestToDrift, ..SolverOptions::default() };
    let sol = solve(&nearest, &p, &mut ws);
    assert_eq!(sol.status(), Status::Infeasible);
    // ‖J u + c‖² = (u₁ + u₂ + 100)² + (u₂ + u₃)²: its gradient (2(u₁ + u₂ + 100),
    // 2(2u₂ + u₁ + u₃ + 100), 2(u₂ + u₃)) is positive, positive and (u₂ + u₃ ≤ 0.8 − 2 < 0)
    // negative over the whole box, so the minimiser is the corner (0.5, 0.2, −2).
    assert_eq!(sol.command(), &[0.5, 0.2, -2.0]);
    assert_eq!(sol.level_status()[0], LevelStatus::NotApplied);
    assert!(lp_scale(&j, &dx, &[100.0, 0.0], &lo, &hi).is_none());
}

/// A joint at full speed right before its position limit: the shaped box forces braking, the
/// solver's command brakes, and one step later the joint is still inside and viable.
#[test]
fn braking_near_position_limit() {
    let t = 0.005;
    let lim = JointBounds { q_min: -1.0, q_max: 1.0, v_max: 2.0, a_max: 10.0 };
    let (q, qd) = (1.0 - 4.0 / 20.0 - 0.005, 2.0);
    let jb = [
        acceleration_box(&lim, q, qd, t, (f64::NEG_INFINITY, f64::INFINITY)),
        acceleration_box(&lim, 0.0, 0.0, t, (f64::NEG_INFINITY, f64::INFINITY)),
    ];
    assert!(jb[0].upper < 0.0);
    let lo = [jb[0].lower, jb[1].lower];
    let hi = [jb[0].upper, jb[1].upper];
    // The task wants joint 0 to speed up further.
    let j = mat(&[&[1.0, 1.0]]);
    let (u, s, _) = solve_one(&j, &[50.0], &[0.0], &lo, &hi);
    assert_in_box(&u, &lo, &hi);
    assert!(u[0] < 0.0);
    assert!((s[0] - lp_scale(&j, &[50.0], &[0.0], &lo, &hi).unwrap()).abs() < 1e-9);
    let (q1, qd1) = (q + qd * t + 0.5 * u[0] * t * t, qd + u[0] * t);
    assert!(q1 < 1.0 && qd1 * qd1 <= 2.0 * lim.a_max * (1.0 - q1) + 1e-12);
}

/// Near a singularity the command stays bounded (inside the box, finite) and the task scale
/// shrinks continuously; past the rank tolerance the singular direction is given up.
#[test]
fn near_singular_jacobian_stays_bounded() {
    let (lo, hi) = (vec![-1.0; 3], vec![1.0; 3]);
    let mut prev = f64::INFINITY;
    for e in 2..=16 {
        let eps = 10f64.powi(-e);
        let j = mat(&[&[1.0, 0.0, 0.0], &[0.0, eps, eps]]);
        let dx = [0.1, 1.0];
        let (u, s, st) = solve_one(&j, &dx, &[0.0; 2], &lo, &hi);
        assert!(u.iter().all(|v| v.is_finite()));
        assert_in_box(&u, &lo, &hi);
        assert!(s[0] <= prev + 1e-15, "scale grew near the singularity");
        prev = s[0];
        assert!(task_residual(&j, &u, &[0.0; 2], s[0], &dx) < 1e-12, "eps {eps}: {st:?}");
        // Analytic optimum: ε(u₁ + u₂) = s needs s ≤ 2ε (interior-point LP solvers lose
        // this at small ε), while the rank tolerance (1e-10) gives the direction up below it.
        let opt = if eps * 2f64.sqrt() > 1e-10 { (2.0 * eps).min(1.0) } else { 0.0 };
        assert!((s[0] - opt).abs() < 1e-12, "eps {eps}: {} vs {opt}", s[0]);
    }
}

/// NaN, infinity, an empty box: `BadInput`, the braking command inside the box, the reason.
#[test]
fn bad_input_is_reported() {
    let j = mat(&[&[1.0, 0.0], &[0.0, 1.0]]);
    let opts = SolverOptions::default();
    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&[-1.0, -1.0], &[1.0, 1.0], Some(&[0.5, 3.0])).unwrap();
    p.push_task(&j, &[f64::NAN, 0.0], &[0.0, 0.0]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let s = solve(&opts, &p, &mut ws);
    assert_eq!(s.status(), Status::BadInput);
    assert_eq!(s.command(), &[0.5, 1.0]);
    assert!(matches!(s.input_error(), Some(InputError::NonFinite { what: "desired", task: 0 })));

    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&[-1.0, 2.0], &[1.0, 1.0], None).unwrap();
    p.push_task(&j, &[0.0, 0.0], &[0.0, 0.0]).unwrap();
    let s = solve(&opts, &p, &mut ws);
    assert_eq!(s.status(), Status::BadInput);
    assert!(s.command().iter().all(|v| v.is_finite()));
    assert!(matches!(s.input_error(), Some(InputError::EmptyBox { joint: 1, .. })));

    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&[-1.0, f64::NAN], &[1.0, 1.0], None).unwrap();
    p.push_task(&mat(&[&[f64::INFINITY, 0.0]]), &[0.0], &[0.0]).unwrap();
    let s = solve(&opts, &p, &mut ws);
    assert_eq!(s.status(), Status::BadInput);
    assert_eq!(s.command(), &[0.0, 0.0]);

    // Magnitudes that could overflow inside the solver.
    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&[-1.0, -1.0], &[1.0, 1.0], None).unwrap();
    p.push_task(&mat(&[&[1e200, 1.0]]), &[1.0], &[0.0]).unwrap();
    let s = solve(&opts, &p, &mut ws);
    assert_eq!(s.status(), Status::BadInput);
    assert!(matches!(s.input_error(), Some(InputError::OutOfRange { what: "J", task: 0 })));

    // Size errors are typed at construction.
    assert!(FixedProblem::new(8).is_err());
    let mut p = FixedProblem::new(2).unwrap();
    assert!(matches!(p.set_box(&[0.0], &[0.0, 0.0], None), Err(InputError::Length { .. })));
    assert!(p.push_task(&DMatrix::<f64>::zeros(7, 2), &[0.0; 7], &[0.0; 7]).is_err());
    assert!(p.push_task(&j, &[0.0], &[0.0, 0.0]).is_err());
    p.push_joint_task(&[0.0, 0.0]).unwrap();
    assert_eq!(p.push_task(&j, &[0.0, 0.0], &[0.0, 0.0]), Err(InputError::JointTaskNotLast));
}

/// The paper's two-level stack: a 3-D task and a configuration-space objective (27)–(28). The
/// objective never changes the task, never moves a joint saturated by the task, and is scaled
/// only when the box requires it.
#[test]
fn secondary_objective_keeps_task_and_saturated_joints() {
    let j = mat(&[&[1.0, 0.3, 0.0, 0.2], &[0.0, 1.0, 0.5, 0.0]]);
    let (lo, hi) = ([-1.0, -1.0, -0.2, -1.0], [1.0, 1.0, 0.2, 1.0]);
    let dx = [0.5, 1.2];
    let z = [3.0, -2.0, 1.0, 4.0];
    let mut p = FixedProblem::new(4).unwrap();
    p.set_box(&lo, &hi, None).unwrap();
    p.push_task(&j, &dx, &[0.0; 2]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let u1 = solve(&SolverOptions::default(), &p, &mut ws).clone();
    p.push_joint_task(&z).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let u2 = solve(&SolverOptions::default(), &p, &mut ws);
    assert_eq!(u1.scales()[0], u2.scales()[0]);
    assert!(task_residual(&j, u2.command(), &[0.0; 2], u2.scales()[0], &dx) < 1e-12);
    assert!(u1.saturated_at(1).count() > 0);
    for i in u1.saturated_at(1) {
        assert!((u1.command()[i] - u2.command()[i]).abs() < 1e-12, "saturated joint {i} moved");
    }
    assert_in_box(u2.command(), &lo, &hi);
    assert!(u2.scales()[1] > 0.0 && u2.scales()[1] <= 1.0);
}

/// No task at all, or only a configuration-space objective: the command starts from the
/// braking command (and stays inside the box); never a stale value of a previous solve.
#[test]
fn empty_stack_gives_the_braking_command() {
    let opts = SolverOptions::default();
    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&[-1.0, -1.0], &[1.0, 1.0], None).unwrap();
    p.push_task(&mat(&[&[1.0, 1.0]]), &[1.5], &[0.0]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    assert!(solve(&opts, &p, &mut ws).command().iter().all(|v| (v - 0.75).abs() < 1e-15));
    p.clear_tasks();
    p.set_box(&[-1.0, -1.0], &[1.0, 1.0], Some(&[0.25, -0.5])).unwrap();
    let s = solve(&opts, &p, &mut ws);
    assert_eq!((s.status(), s.command()), (Status::Ok, &[0.25, -0.5][..]));
    p.push_joint_task(&[1.0, 0.0]).unwrap();
    let s = solve(&opts, &p, &mut ws);
    assert_eq!((s.command(), s.scales()), (&[1.0, -0.5][..], &[0.75][..]));
}

/// The iteration cap: `Degenerate`, a command inside the box that meets the task at the scale
/// reported (cap hit in phase 2) or the braking command (cap hit before the drift was met).
#[test]
fn iteration_cap_is_degenerate_and_safe() {
    let j = mat(&[&[1.0, 0.5, 0.2, 0.1], &[0.0, 1.0, 0.3, 0.7]]);
    let (lo, hi) = ([-0.3, -0.2, -0.25, -0.1], [0.3, 0.2, 0.25, 0.1]);
    let (dx, drift) = ([5.0, -4.0], [0.01, 0.02]);
    let mut p = FixedProblem::new(4).unwrap();
    p.set_box(&lo, &hi, Some(&[0.1, 0.0, 0.0, 0.0])).unwrap();
    p.push_task(&j, &dx, &drift).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let full = solve(&SolverOptions::default(), &p, &mut ws).clone();
    assert!(full.iterations() > 2, "needs several iterations: {full:?}");
    let lp = lp_scale(&j, &dx, &drift, &lo, &hi).unwrap();
    assert!((full.scales()[0] - lp).abs() < 1e-9);
    let mut degenerate = 0;
    for cap in 1..=full.iterations() {
        let opts = SolverOptions { max_iterations: cap, ..SolverOptions::default() };
        let s = solve(&opts, &p, &mut ws);
        assert_in_box(s.command(), &lo, &hi);
        if s.status() != Status::Degenerate {
            // The cap applies per phase: once both fit, the full solution.
            assert_eq!((s.command(), s.scales()), (full.command(), full.scales()));
            break;
        }
        degenerate += 1;
        if s.scales()[0] > 0.0 {
            assert!(s.scales()[0] <= lp + 1e-12);
            assert!(task_residual(&j, s.command(), &drift, s.scales()[0], &dx) < 1e-12);
        } else {
            assert_eq!(s.command(), &[0.1, 0.0, 0.0, 0.0]);
        }
    }
    assert!(degenerate > 0);
}

/// Issue 17: the path's start in the shrunk box (joint 2's `[−5, 0.6]` shrunk by 1/8 excludes
/// 0) must not leave self-motion in the command: `[0.5, 0.5]`, not `[0.55, 0.45]`.
#[test]
fn primary_command_is_minimum_norm_when_the_start_is_not_zero() {
    let j = mat(&[&[1.0, 1.0]]);
    let (lo, hi) = ([-5.0, -5.0], [5.0, 0.6]);
    let (u, s, st) = solve_one(&j, &[1.0], &[0.0], &lo, &hi);
    assert_eq!(st, Status::Ok);
    assert_eq!(s, vec![1.0]);
    assert!((u[0] - 0.5).abs() < 1e-15 && (u[1] - 0.5).abs() < 1e-15, "{u:?}");
}

/// A joint on its bound in the minimum-norm command: `u₂` wants 1.5 but stops at 0.6, the
/// other joint takes the rest (`[2.4, 0.6]`), and the bound is reported as a saturation.
#[test]
fn minimum_norm_command_with_a_joint_on_its_bound() {
    let j = mat(&[&[1.0, 1.0]]);
    let (lo, hi) = ([-5.0, -5.0], [5.0, 0.6]);
    let mut p = FixedProblem::new(2).unwrap();
    p.set_box(&lo, &hi, None).unwrap();
    p.push_task(&j, &[3.0], &[0.0]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let sol = solve(&SolverOptions::default(), &p, &mut ws);
    assert_eq!(sol.status(), Status::Ok);
    let u = sol.command();
    assert!((u[0] - 2.4).abs() < 1e-14 && u[1] == 0.6, "{u:?}");
    assert_eq!(sol.saturation(1), (1, 1));
    assert_eq!(sol.saturation(0), (0, 0));
}

/// Scaled: the joints the LP certificate binds stay on their bounds, a third joint the task
/// does not see goes to 0 although its box starts the path at 0.1 (`[0.1, 1]` shrunk).
#[test]
fn scaled_command_drops_the_unseen_joint_to_its_least_value() {
    let j = mat(&[&[1.0, 1.0, 0.0]]);
    let (lo, hi) = ([-1.0, -1.0, 0.1], [1.0, 1.0, 1.0]);
    let (u, s, st) = solve_one(&j, &[4.0], &[0.0], &lo, &hi);
    assert_eq!(st, Status::Scaled);
    assert!((s[0] - 0.5).abs() < 1e-15, "{s:?}");
    assert_eq!(u, vec![1.0, 1.0, 0.1]);
}

/// A task acceleration two orders of magnitude above the Jacobian's entries (the LWR4's tool at
/// rest, 1.3 m from its target at 1 m/s: `k_v v = 199 m/s²`), with the controller's relative
/// rank tolerance 1e-3. With the scale variable's column `−ẋ` as it is, it set the rank
/// reference, the Jacobian's weaker directions counted as lost and the primary level cycled to
/// its iteration cap: `Degenerate`, scale 0, the arm braking and holding every cycle (found by
/// `crates/control/tests/guarded_step.rs`). The column is now brought to the Jacobian's norm
/// (docs/sns.md, "Tolerances"); the LP optimum is the reference.
#[test]
fn a_large_task_acceleration_does_not_hide_the_jacobian_under_the_rank_tolerance() {
    let cols: [[f64; 3]; 7] = [
        [0.10076076610398538, -0.6994734824801905, 0.0],
        [-0.06634431396828193, -0.014610249600322922, -0.7047757130641198],
        [0.0760787635904407, -0.5474425320790199, -0.028640318876695922],
        [-0.2601519311847152, -0.06263316869682056, 0.48634737533194966],
        [0.0153952304795131, -0.15232481308004642, 0.002545294101359695],
        [0.1800873191018942, 0.01641711671083271, -0.10676626703971367],
        [8.673617379884035e-18, 0.0, -5.204170427930421e-18],
    ];
    let j = DMatrix::from_fn(3, 7, |r, c| cols[c][r]);
    let dx = [181.35976569039508, 30.857129234207775, 76.49109358741444];
    let a = 300f64.to_radians();
    let (lo, hi) = (vec![-a; 7], vec![a; 7]);
    let mut p = FixedProblem::new(7).unwrap();
    p.set_box(&lo, &hi, None).unwrap();
    p.push_task(&j, &dx, &[0.0; 3]).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let opts = SolverOptions { rank_tol: 1e-3, ..SolverOptions::default() };
    let sol = solve(&opts, &p, &mut ws);
    assert_eq!(sol.status(), Status::Scaled);
    let s = sol.scales()[0];
    let best = lp_scale(&j, &dx, &[0.0; 3], &lo, &hi).expect("the LP decides");
    assert!((s - best).abs() < 1e-9 && s > 0.01, "scale {s}, LP optimum {best}");
    assert_in_box(sol.command(), &lo, &hi);
    assert!(task_residual(&j, sol.command(), &[0.0; 3], s, &dx) < 1e-9);
}
