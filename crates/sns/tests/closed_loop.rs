//! Closed loop (issue 3 "Verified"): a 7-dof KUKA LWR4 (standard DH of `docs/equations.md`, "Robot:
//! KUKA LWR4"; tool 0.132 m along the flange z axis) driven at the acceleration level to Cartesian
//! targets, with the box shaped from the real limits each 5 ms step and a damping secondary
//! objective (27)–(28). It never exceeds a position, velocity or acceleration limit, and reaches a
//! reachable target.

#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;

use nalgebra::{DMatrix, Matrix4, Vector3};
use tandem_sns::{
    FixedProblem, FixedWorkspace, JointBounds, JointBox, SolverOptions, Status,
    shape_acceleration_box, solve,
};

const ALPHA: [f64; 7] = [PI / 2.0, -PI / 2.0, -PI / 2.0, PI / 2.0, PI / 2.0, -PI / 2.0, 0.0];
const D: [f64; 7] = [0.3105, 0.0, 0.40, 0.0, 0.39, 0.0, 0.078];
const TOOL: f64 = 0.132;
const T: f64 = 0.005;

fn dh(q: f64, d: f64, alpha: f64) -> Matrix4<f64> {
    let (cq, sq, ca, sa) = (q.cos(), q.sin(), alpha.cos(), alpha.sin());
    Matrix4::new(
        cq,
        -sq * ca,
        sq * sa,
        0.0,
        sq,
        cq * ca,
        -cq * sa,
        0.0,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Tool-tip position and its 3×7 position Jacobian (`z_{i−1} × (p − o_{i−1})`).
fn fk(q: &[f64]) -> (Vector3<f64>, DMatrix<f64>) {
    let mut frames = [Matrix4::identity(); 8];
    for i in 0..7 {
        frames[i + 1] = frames[i] * dh(q[i], D[i], ALPHA[i]);
    }
    let tip = frames[7] * nalgebra::Vector4::new(0.0, 0.0, TOOL, 1.0);
    let p = tip.xyz();
    let mut j = DMatrix::zeros(3, 7);
    for i in 0..7 {
        let z = frames[i].fixed_view::<3, 1>(0, 2).into_owned();
        let o = frames[i].fixed_view::<3, 1>(0, 3).into_owned();
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&z.cross(&(p - o)));
    }
    (p, j)
}

fn limits() -> [JointBounds; 7] {
    let deg = PI / 180.0;
    let qlim = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0];
    let vlim = [110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0];
    std::array::from_fn(|i| JointBounds {
        q_min: -qlim[i] * deg,
        q_max: qlim[i] * deg,
        v_max: vlim[i] * deg,
        a_max: 300.0 * deg,
    })
}

struct Run {
    final_error: f64,
    worst_q: f64,
    worst_v: f64,
    worst_a: f64,
}

fn run(q0: [f64; 7], qd0: [f64; 7], target: Vector3<f64>, steps: usize) -> Run {
    let lim = limits();
    let opts = SolverOptions::default();
    let mut p = FixedProblem::new(7).unwrap();
    let mut ws = FixedWorkspace::new(&p);
    let (mut q, mut qd) = (q0, qd0);
    let mut boxes =
        [JointBox { lower: 0.0, upper: 0.0, brake: 0.0, status: tandem_sns::BoxStatus::Ok }; 7];
    let (mut worst_q, mut worst_v, mut worst_a) =
        (f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut err = f64::INFINITY;
    for _ in 0..steps {
        let (x, j) = fk(&q);
        // J̇q̇ by a central difference of J along q̇.
        let h = 1e-6;
        let qp: Vec<f64> = (0..7).map(|i| q[i] + h * qd[i]).collect();
        let qm: Vec<f64> = (0..7).map(|i| q[i] - h * qd[i]).collect();
        let jdot = (fk(&qp).1 - fk(&qm).1) / (2.0 * h);
        let qdv = nalgebra::DVector::from_column_slice(&qd);
        let drift = &jdot * &qdv;
        let xd = &j * &qdv;
        err = (target - x).norm();
        let acc: Vec<f64> = (0..3).map(|r| 25.0 * (target[r] - x[r]) - 10.0 * xd[r]).collect();
        assert!(shape_acceleration_box(&lim, &q, &qd, T, None, &mut boxes));
        let lo: Vec<f64> = boxes.iter().map(|b| b.lower).collect();
        let hi: Vec<f64> = boxes.iter().map(|b| b.upper).collect();
        let br: Vec<f64> = boxes.iter().map(|b| b.brake).collect();
        p.clear_tasks();
        p.set_box(&lo, &hi, Some(&br)).unwrap();
        p.push_task(&j, &acc, drift.as_slice()).unwrap();
        let z: Vec<f64> = qd.iter().map(|v| -4.0 * v).collect();
        p.push_joint_task(&z).unwrap();
        let sol = solve(&opts, &p, &mut ws);
        assert_ne!(sol.status(), Status::BadInput);
        let u = sol.command();
        for i in 0..7 {
            assert!(u[i].is_finite());
            worst_a = worst_a.max(u[i].abs() - lim[i].a_max);
            q[i] += qd[i] * T + 0.5 * u[i] * T * T;
            qd[i] += u[i] * T;
            worst_q = worst_q.max(q[i] - lim[i].q_max).max(lim[i].q_min - q[i]);
            worst_v = worst_v.max(qd[i].abs() - lim[i].v_max);
        }
    }
    Run { final_error: err, worst_q, worst_v, worst_a }
}

fn check(r: &Run) {
    println!(
        "worst excess: position {:e} rad, velocity {:e} rad/s, acceleration {:e} rad/s²; final error {:e} m",
        r.worst_q, r.worst_v, r.worst_a, r.final_error
    );
    assert!(r.worst_q <= 1e-9, "position limit crossed by {}", r.worst_q);
    assert!(r.worst_v <= 1e-9, "velocity limit crossed by {}", r.worst_v);
    assert!(r.worst_a <= 1e-12, "acceleration limit crossed by {}", r.worst_a);
}

#[test]
fn reaches_a_reachable_target_within_limits() {
    let q0 = [0.1, 0.5, 0.0, -1.2, 0.0, 0.6, 0.0];
    let (p0, _) = fk(&q0);
    let target = p0 + Vector3::new(0.25, -0.3, 0.15);
    let r = run(q0, [0.0; 7], target, 1200);
    check(&r);
    assert!(r.final_error < 1e-3, "final error {}", r.final_error);
}

#[test]
fn limits_hold_when_the_target_drives_joints_into_them() {
    let deg = PI / 180.0;
    // Joint 4 near its limit moving toward it; a target that needs it to
    // continue; and an out-of-reach target that stretches the arm.
    let q0 = [0.0, 0.3, 0.0, -115.0 * deg, 0.0, 0.3, 0.0];
    let mut qd0 = [0.0; 7];
    qd0[3] = -40.0 * deg; // stopping distance 2.7° of the 5° left: viable, barely
    let (p0, _) = fk(&q0);
    check(&run(q0, qd0, p0 + Vector3::new(-0.3, 0.0, -0.3), 800));
    check(&run([0.0, 1.9, 0.0, -1.9, 0.0, 1.9, 0.0], [0.5; 7], Vector3::new(2.0, 1.0, 0.3), 800));
}
