//! Collision avoidance through real depth frames (rendered obstacles, the depth engine, the
//! risk bounds and the SNS solve): a static obstacle next to the forearm, and one that cannot
//! be avoided.

mod common;

use common::*;
use nalgebra::Vector3;
use tandem_control::{ControllerParams, DepthInput};
use tandem_depth::Capsule;
use tandem_model::{KinematicsData, RobotModel, forward_kinematics};

#[test]
fn an_obstacle_next_to_the_forearm_is_avoided_by_redundancy() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let params = ControllerParams::default();
    let camera = workspace_camera();
    let mut rng = Rng(4242);
    // A reachable target, and a start 0.3 rad away from it.
    let (q_t, pose) = loop {
        let q_t = random_q(&model, &mut rng, 0.2);
        if let Some(p) = reachable_head(&model, &q_t, params.d, params.theta_d_deg.to_radians()) {
            break (q_t, p);
        }
    };
    let q0: Vec<f64> =
        q_t.iter().enumerate().map(|(i, q)| q + if i < 4 { 0.25 } else { -0.2 }).collect();
    // An obstacle where the forearm's middle ends up at the target configuration (overlapping
    // its ball by `OVERLAP`), on the side facing the camera: without avoidance the arm runs
    // into it.
    const OVERLAP: f64 = 0.01;
    let mut kin = KinematicsData::new(&model);
    forward_kinematics(&model, &mut kin, &q_t, &[0.0; 7]).unwrap();
    let fore = kin.control_points()[5].p_world;
    let along = (kin.joint_origin(5) - kin.joint_origin(3)).normalize();
    let side = along.cross(&(camera.p_cam_in_world() - fore)).normalize();
    let centre = fore + side * (model.control_points[5].radius + 0.04 - OVERLAP);
    let obstacle = Capsule { a: centre, b: centre, radius: 0.04 };
    let frame = frame_of(&camera, &[obstacle]);
    let frames = [&frame];

    // The same approach with and without avoidance; clearance by exact geometry.
    let run = |perception| {
        let mut lp = Loop::new(model.clone(), params.clone(), perception, &q0);
        let mut reduced = [false; 7];
        let mut clearance = Vec::new();
        for _ in 0..4000 {
            let h = head(lp.t, pose.0, pose.1);
            lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: lp.t }));
            let d = lp.ctl.diagnostics();
            let kin = lp.ctl.kinematics();
            let c = (4..8)
                .map(|i| {
                    (kin.control_points()[i].p_world - centre).norm()
                        - 0.04
                        - model.control_points[i].radius
                })
                .fold(f64::INFINITY, f64::min);
            clearance.push(c);
            for j in 0..7 {
                reduced[j] |= d.scale[j] < 1.0;
                // (23)–(24): the velocity reached at the next sample respects the shaped bound
                // (or the box is braking toward it at the acceleration limit).
                let next = lp.qd[j];
                let a = model.joints[j].limits.acceleration * params.period;
                assert!(
                    next <= d.v_upper[j].max(d.qd[j] - a) + 1e-9,
                    "joint {j}: {next} above {}",
                    d.v_upper[j]
                );
                assert!(
                    next >= d.v_lower[j].min(d.qd[j] + a) - 1e-9,
                    "joint {j}: {next} below {} t {} status {:?} scale {:?} qd {}",
                    d.v_lower[j],
                    d.t,
                    d.status.names().collect::<Vec<_>>(),
                    d.scale,
                    d.qd[j]
                );
            }
        }
        (lp, clearance, reduced)
    };
    let (lp, with, reduced) = run(depth_perception(&camera));
    let (blind, without, _) = run(tandem_control::Perception::Disabled);
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let d = lp.ctl.diagnostics();
    eprintln!(
        "forearm clearance: start {:.4} m, min with avoidance {:.4} m, without {:.4} m; final error {:.5} m; reduced {reduced:?}",
        with[0],
        min(&with),
        min(&without),
        d.position_error.norm()
    );
    // The bounds (23) slow the motions toward the obstacle, to none at the contact margin
    // (C10); they push nothing away (docs/controller.md). The difference they make: without
    // them the forearm runs into the obstacle, with them it stops short of it and the tool
    // reaches its target all the same (redundancy); every commanded velocity stays inside the
    // risk-shaped bounds (checked inside `run`).
    assert!(min(&without) < 0.0, "the blind arm must run into the obstacle: {}", min(&without));
    assert!(min(&with) > 0.0, "touched the obstacle: {}", min(&with));
    assert!(with[0] < params.rho, "the obstacle must be within ρ from the start");
    // The tool still converges (redundancy), as it does without the obstacle.
    assert!(d.position_error.norm() < 0.005, "error {}", d.position_error.norm());
    assert!(blind.ctl.diagnostics().position_error.norm() < 0.005);
    // A6 rolls the hand about its own axis: it moves no body point (the tool tip is not one,
    // I10), so it is never reduced (I11). A5 swings the hand point, which sees the obstacle
    // too (C13).
    assert!(!reduced[6], "{reduced:?}");
    assert!(reduced[..5].iter().any(|r| *r), "some joint before the forearm must be reduced");
    assert_eq!(lp.violations, [0, 0, 0]);
}

#[test]
fn an_unavoidable_obstacle_brings_the_arm_to_rest_within_its_bounds() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let params = ControllerParams::default();
    let camera = workspace_camera();
    let q0 = [0.0, 0.5, 0.0, -1.3, 0.0, 0.7, 0.0];
    let (p_tool, _, _) = tool(&model, &q0);
    // A target 0.5 m to the side of the tool, with a slab of obstacle across the way.
    let target = p_tool + Vector3::new(0.0, 0.5, 0.0);
    let z_s = Vector3::new(-1.0, 0.0, 0.0);
    let p_s = target - z_s * params.d;
    let wall_y = p_tool.y + 0.2;
    let wall = [
        Capsule {
            a: Vector3::new(p_tool.x - 0.3, wall_y, p_tool.z - 0.5),
            b: Vector3::new(p_tool.x - 0.3, wall_y, p_tool.z + 0.5),
            radius: 0.06,
        },
        Capsule {
            a: Vector3::new(p_tool.x, wall_y, p_tool.z - 0.5),
            b: Vector3::new(p_tool.x, wall_y, p_tool.z + 0.5),
            radius: 0.06,
        },
        Capsule {
            a: Vector3::new(p_tool.x + 0.3, wall_y, p_tool.z - 0.5),
            b: Vector3::new(p_tool.x + 0.3, wall_y, p_tool.z + 0.5),
            radius: 0.06,
        },
    ];
    let frame = frame_of(&camera, &wall);
    let frames = [&frame];
    let params = ControllerParams { sphere_radius: 3.0, ..params };
    // The same approach with and without avoidance; clearance by exact geometry (every control
    // point's ball against the wall's capsules).
    let run = |perception, depth: bool| {
        let mut lp = Loop::new(model.clone(), params.clone(), perception, &q0);
        let mut min_clearance = f64::INFINITY;
        // The robot's own kinematics (the controller's skips the control points when
        // perception is disabled).
        let mut kin = KinematicsData::new(&model);
        for _ in 0..3000 {
            let h = head(lp.t, p_s, looking_along(&z_s));
            let input = depth.then_some(DepthInput { frames: &frames, stamp: lp.t });
            lp.cycle(Some(&h), input);
            forward_kinematics(&model, &mut kin, &lp.q, &lp.qd).unwrap();
            for (i, cp) in model.control_points.iter().enumerate() {
                let p = kin.control_points()[i].p_world;
                for c in &wall {
                    let d = segment_distance(&p, &c.a, &c.b) - c.radius - cp.radius;
                    min_clearance = min_clearance.min(d);
                }
            }
        }
        (lp, min_clearance)
    };
    let (lp, min_clearance) = run(depth_perception(&camera), true);
    let (blind, blind_clearance) = run(tandem_control::Perception::Disabled, false);
    let d = lp.ctl.diagnostics();
    eprintln!(
        "min clearance {min_clearance:.4} m (without avoidance {blind_clearance:.4} m), final error {:.4} m (without {:.4} m)",
        d.position_error.norm(),
        blind.ctl.diagnostics().position_error.norm()
    );
    assert!(d.position_error.norm() > 0.1, "the target should stay blocked");
    assert!(min_clearance > 0.0, "touched the obstacle: {min_clearance}");
    // The difference avoidance makes: without it the same approach reaches the target. (On
    // this tree the blind path comes no closer to the slab's capsules than the start, 0.057 m:
    // what stops the avoiding arm is the depth-space distance, which counts the camera's
    // shadow behind the slab as occupied; it is conservative, not exact.)
    assert!(blind.ctl.diagnostics().position_error.norm() < 0.01);
    assert!(lp.qd.iter().all(|v| v.abs() < 1e-3), "not at rest: {:?}", lp.qd);
    assert_eq!(lp.violations, [0, 0, 0]);
}

/// Distance from `p` to the segment `[a, b]`.
fn segment_distance(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}
