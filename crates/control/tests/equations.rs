//! One test per equation of docs/equations.md with hand-computed numbers, and Algorithm 1 with one
//! test per branch.

use nalgebra::{Matrix3, Rotation3, Vector3};
use tandem_control::sphere::{SphereDecision, clamp_into_sphere, task_limit_check};
use tandem_control::tasks::{
    Pointing, circle_target, follow_target, nominal_velocity, pointing_axis, repulsion,
    speed_profile, task_acceleration,
};
use tandem_control::{SsmParams, avoidance::RiskBounds, ssm};
use tandem_model::{KinematicsData, RobotModel, forward_kinematics};

const C: Vector3<f64> = Vector3::new(0.0, 0.0, 0.3105);

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

#[test]
fn algorithm_1_inside_and_looking_in_uses_the_head() {
    // Head 0.5 m from the centre, looking across the sphere: the front intersection is 1.5 m away.
    let d = task_limit_check(&(C + v(0.5, 0.0, 0.0)), &v(-1.0, 0.0, 0.0), &C, 1.0);
    assert_eq!(d, SphereDecision::UseCurrent);
}

#[test]
fn algorithm_1_inside_and_looking_out_keeps_the_last() {
    // Looking outward: the front intersection is only 0.5 m away (< r_s).
    let d = task_limit_check(&(C + v(0.5, 0.0, 0.0)), &v(1.0, 0.0, 0.0), &C, 1.0);
    assert_eq!(d, SphereDecision::KeepLast);
}

#[test]
fn algorithm_1_outside_looking_at_s_projects_to_the_nearest_front_point() {
    let p_s = C + v(2.0, 0.0, 0.0);
    match task_limit_check(&p_s, &v(-1.0, 0.0, 0.0), &C, 1.0) {
        SphereDecision::UseProjected(p) => assert!((p - (C + v(1.0, 0.0, 0.0))).norm() < 1e-12),
        d => panic!("{d:?}"),
    }
    // Off-centre line of sight: y = 0.6 → intersection at x = 0.8.
    match task_limit_check(&(C + v(2.0, 0.6, 0.0)), &v(-2.0, 0.0, 0.0), &C, 1.0) {
        SphereDecision::UseProjected(p) => assert!((p - (C + v(0.8, 0.6, 0.0))).norm() < 1e-12),
        d => panic!("{d:?}"),
    }
}

#[test]
fn algorithm_1_outside_looking_away_or_missing_keeps_the_last() {
    // Looking away: both intersections behind.
    assert_eq!(
        task_limit_check(&(C + v(2.0, 0.0, 0.0)), &v(1.0, 0.0, 0.0), &C, 1.0),
        SphereDecision::KeepLast
    );
    // Missing S.
    assert_eq!(
        task_limit_check(&(C + v(2.0, 1.5, 0.0)), &v(-1.0, 0.0, 0.0), &C, 1.0),
        SphereDecision::KeepLast
    );
    // A degenerate line of sight.
    assert_eq!(
        task_limit_check(&(C + v(2.0, 0.0, 0.0)), &v(0.0, 0.0, 0.0), &C, 1.0),
        SphereDecision::KeepLast
    );
}

#[test]
fn algorithm_1_tangent_keeps_the_last() {
    // Δ = 0 exactly: the line touches S at one point.
    assert_eq!(
        task_limit_check(&(C + v(2.0, 1.0, 0.0)), &v(-1.0, 0.0, 0.0), &C, 1.0),
        SphereDecision::KeepLast
    );
}

#[test]
fn follow_and_circle_targets() {
    // (2): d along the line of sight (head z axis).
    let r = *Rotation3::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2).matrix();
    let p = v(1.5, 0.2, 1.0);
    let t = follow_target(&p, &r, 0.3);
    assert!((t - v(1.2, 0.2, 1.0)).norm() < 1e-12);
    // (3)–(4): radius r in the plane orthogonal to the line of sight, x_s at s = 0, y_s at π/2.
    let far = (&C, 100.0);
    let c0 = circle_target(&p, &r, 0.3, 0.2, 0.0, far);
    assert!((c0 - (t + r.column(0) * 0.2)).norm() < 1e-12);
    let c1 = circle_target(&p, &r, 0.3, 0.2, std::f64::consts::FRAC_PI_2, far);
    assert!((c1 - (t + r.column(1) * 0.2)).norm() < 1e-12);
    assert!(((c1 - t).dot(&r.column(2))).abs() < 1e-12);
    // Points outside S are projected radially onto it.
    let q = clamp_into_sphere(&v(3.0, 0.0, 0.3105), &C, 1.0);
    assert!((q - v(1.0, 0.0, 0.3105)).norm() < 1e-12);
    assert_eq!(clamp_into_sphere(&v(0.5, 0.0, 0.3105), &C, 1.0), v(0.5, 0.0, 0.3105));
}

#[test]
fn pointing_task_numbers() {
    // (5): z_d = −z_s.
    let r = Matrix3::identity();
    assert_eq!(pointing_axis(&r), v(0.0, 0.0, -1.0));
    // (6)–(8), (26): z_e at 60° from z_d, θ_d = 5°.
    let z_e = v(60f64.to_radians().sin(), 0.0, -(60f64.to_radians().cos()));
    let p = Pointing::new(pointing_axis(&r), &z_e, 5f64.to_radians());
    assert!((p.cos_theta - 0.5).abs() < 1e-12);
    assert!((p.error - (5f64.to_radians().cos() - 0.5)).abs() < 1e-12);
    assert!((p.cost - 0.5 * p.error * p.error).abs() < 1e-15);
    assert!((p.theta() - 60f64.to_radians()).abs() < 1e-12);
}

#[test]
fn pointing_gradient_matches_finite_differences_of_the_cost() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let mut data = KinematicsData::new(&model);
    let z_d = v(0.3, -0.8, 0.52).normalize();
    let theta_d = 5f64.to_radians();
    let zeros = [0.0; 7];
    let cost = |data: &mut KinematicsData, q: &[f64]| {
        forward_kinematics(&model, data, q, &zeros).unwrap();
        Pointing::new(z_d, &data.ee().rotation.column(2).into_owned(), theta_d).cost
    };
    let q = [0.3, -0.7, 0.4, 1.2, -0.5, 0.9, 0.2];
    forward_kinematics(&model, &mut data, &q, &zeros).unwrap();
    let z_e = data.ee().rotation.column(2).into_owned();
    let p = Pointing::new(z_d, &z_e, theta_d);
    for i in 0..7 {
        let g = p.gradient_component(&z_e, &data.joint_axis(i), true);
        let (mut qp, mut qm) = (q, q);
        qp[i] += 1e-6;
        qm[i] -= 1e-6;
        let mut d2 = KinematicsData::new(&model);
        let fd = (cost(&mut d2, &qp) - cost(&mut d2, &qm)) / 2e-6;
        assert!((g - fd).abs() < 1e-8, "joint {i}: {g} vs {fd}");
    }
}

#[test]
fn speed_profile_and_task_acceleration() {
    // (19): v = k_p e − k_d v_prev, in [0, v_max].
    assert!((speed_profile(0.2, 0.05, 0.5, 0.05, 0.4) - (0.1 - 0.0025)).abs() < 1e-15);
    assert_eq!(speed_profile(2.0, 0.0, 0.5, 0.05, 0.4), 0.4);
    assert_eq!(speed_profile(0.0, 0.3, 0.5, 0.05, 0.4), 0.0);
    // Its fixed point: v = k_p e / (1 + k_d).
    let mut s = 0.0;
    for _ in 0..100 {
        s = speed_profile(0.1, s, 0.5, 0.05, 0.4);
    }
    assert!((s - 0.05 / 1.05).abs() < 1e-12);
    // (18).
    assert!((nominal_velocity(&v(0.0, 3.0, 4.0), 0.5) - v(0.0, 0.3, 0.4)).norm() < 1e-15);
    assert_eq!(nominal_velocity(&Vector3::zeros(), 0.5), Vector3::zeros());
    // (16): away from the obstacles.
    assert_eq!(repulsion(1.2, Some(&v(1.0, 0.0, 0.0))), v(-1.2, 0.0, 0.0));
    assert_eq!(repulsion(0.0, Some(&v(1.0, 0.0, 0.0))), Vector3::zeros());
    assert_eq!(repulsion(1.0, None), Vector3::zeros());
    // (20).
    assert_eq!(task_acceleration(&v(0.1, 0.0, 0.0), &v(0.05, 0.0, 0.0), 200.0), v(10.0, 0.0, 0.0));
}

#[test]
fn risk_bounds_reduce_only_the_directions_toward_the_obstacle() {
    let mut b = RiskBounds::default();
    let jac = [v(1.0, 0.0, 0.0), v(-0.5, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.0, 0.0, 0.0)];
    // Obstacle along +x, f = 0.4: joint 0 (moves c toward it) loses 40 % of its positive range,
    // joint 1 of its negative range, joints 2–3 (no influence) nothing.
    b.add_point(&jac, &v(1.0, 0.0, 0.0), 0.4, 1e-3);
    assert_eq!((b.scale_positive[0], b.scale_negative[0]), (0.6, 1.0));
    assert_eq!((b.scale_positive[1], b.scale_negative[1]), (1.0, 0.6));
    assert_eq!((b.scale(2), b.scale(3)), (1.0, 1.0));
    let (lo, hi) = b.velocity_bounds(0, 2.0);
    assert!(lo == -2.0 && (hi - 1.2).abs() < 1e-15);
    // A second point with a larger risk wins; a smaller one does not undo it.
    b.add_point(&jac, &v(1.0, 0.0, 0.0), 0.9, 1e-3);
    b.add_point(&jac, &v(1.0, 0.0, 0.0), 0.1, 1e-3);
    assert!((b.scale_positive[0] - 0.1).abs() < 1e-15);
    // Zero risk changes nothing.
    let mut c = RiskBounds::default();
    c.add_point(&jac, &v(1.0, 0.0, 0.0), 0.0, 1e-3);
    assert_eq!(c, RiskBounds::default());
}

/// C12: a point with something inside its ball holds, in both directions, every joint that
/// moves the arm there and is not already moving it away by more than ε per unit speed; a joint
/// moving it away may keep its speed but not exceed it or turn back, and a joint that does not
/// move it (column below ε) is left alone.
#[test]
fn an_overlapped_point_holds_the_joints_not_moving_it_away() {
    let mut b = RiskBounds::default();
    let jac = [
        v(1.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(0.0, 1.0, 0.0),
        v(0.0, 0.0, 0.0),
        v(-1.0, 0.0, 0.0),
        v(-1e-4, 1.0, 0.0),
    ];
    // Obstacle along +x. Joint 0 moves the point toward it, joint 1 away (−x at q̇ < 0),
    // joint 2 along it (tangential), joint 3 not at all, joint 4 at rest, joint 5 along it and
    // away by less than ε per unit speed.
    let qd = [0.5, -0.5, 0.3, 0.7, 0.0, 0.6];
    b.freeze_point(&jac, &v(1.0, 0.0, 0.0), &qd, &[2.0; 6], 1e-3);
    assert_eq!((b.scale_positive[0], b.scale_negative[0]), (0.0, 0.0), "toward: held");
    assert_eq!((b.scale_positive[1], b.scale_negative[1]), (0.0, 0.25), "away: not faster");
    assert_eq!(b.velocity_bounds(1, 2.0), (-0.5, 0.0));
    assert_eq!((b.scale_positive[2], b.scale_negative[2]), (0.0, 0.0), "tangential: held");
    assert_eq!((b.scale_positive[3], b.scale_negative[3]), (1.0, 1.0), "no influence");
    assert_eq!((b.scale_positive[4], b.scale_negative[4]), (0.0, 0.0), "at rest: held");
    assert_eq!((b.scale_positive[5], b.scale_negative[5]), (0.0, 0.0), "sliding: held");
    assert_eq!(b.velocity_bounds(0, 2.0), (-0.0, 0.0));
}

#[test]
fn ssm_protective_distance_matches_the_worked_example() {
    // docs/equations.md, SSM: v_h = 1.6, T_r = 0.1, T_s = 0.3, v_r = 0.5, C = 0.2, Z_d = 0.05,
    // Z_r = 0.01 → ≈ 1.03 m.
    let p = SsmParams::default();
    let s = ssm::protective_distance(&p, 0.5);
    assert!((s - (0.64 + 0.05 + 0.075 + 0.26)).abs() < 1e-12 && (s - 1.025).abs() < 1e-12);
    // The speed limit inverts it.
    assert!((ssm::speed_limit(&p, s) - 0.5).abs() < 1e-12);
    assert_eq!(ssm::speed_limit(&p, 0.3), 0.0);
}
