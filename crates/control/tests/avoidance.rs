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

/// The exact clearance between a sphere and the robot's collision shapes at `q`.
fn shape_clearance(model: &RobotModel, q: &[f64], centre: &Vector3<f64>, radius: f64) -> f64 {
    let mut kin = KinematicsData::new(model);
    forward_kinematics(model, &mut kin, q, &vec![0.0; q.len()]).unwrap();
    (0..model.collision.len())
        .map(|i| {
            let (a, b, r) = kin.collision_world(model, i).segment();
            segment_distance(centre, &a.coords, &b.coords) - r - radius
        })
        .fold(f64::INFINITY, f64::min)
}

/// C12 on the whole ball (docs/equations.md): a body inside the ball of the LWR4's elbow point
/// (`upper_arm_4`, on the axes of joints 3, 4 and 5) or its wrist point (`forearm_4`, on those
/// of joints 5, 6 and 7) is turned into by no joint, although no column of those joints moves
/// the point. From random starts with the task pulling the arm, a sphere
/// 3 cm inside the ball (not touching the links) never comes closer to the robot's collision
/// shapes than at the start. (With C12 judging the ball's centre only, joints 3–5 went on
/// turning the links at the elbow into it.)
#[test]
fn a_body_inside_a_ball_on_a_joint_axis_is_not_turned_into() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let params = ControllerParams::default();
    let camera = workspace_camera();
    for name in ["upper_arm_4", "forearm_4"] {
        a_body_inside_the_ball_is_not_turned_into(&model, &params, &camera, name);
    }
}

fn a_body_inside_the_ball_is_not_turned_into(
    model: &RobotModel,
    params: &ControllerParams,
    camera: &tandem_depth::Camera,
    name: &str,
) {
    let point = model.control_points.iter().position(|c| c.name == name).unwrap();
    const RADIUS: f64 = 0.04;
    let mut rng = Rng(77);
    let mut cases = 0;
    for _ in 0..500 {
        if cases == 6 {
            return;
        }
        let q_t = random_q(model, &mut rng, 0.2);
        let Some(pose) = reachable_head(model, &q_t, params.d, params.theta_d_deg.to_radians())
        else {
            continue;
        };
        let q0: Vec<f64> = q_t.iter().map(|q| q + rng.uniform(-0.4, 0.4)).collect();
        let Some((centre, start)) = body_inside_the_ball(model, camera, &q0, point, RADIUS) else {
            continue;
        };
        cases += 1;
        let frame = frame_of(camera, &[Capsule::sphere(centre, RADIUS)]);
        let frames = [&frame];
        let mut lp = Loop::new(model.clone(), params.clone(), depth_perception(camera), &q0);
        let mut closest = start;
        for _ in 0..800 {
            let h = head(lp.t, pose.0, pose.1);
            lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: lp.t }));
            assert!(lp.ctl.diagnostics().d_min[point] <= 0.0, "the body is inside the ball");
            closest = closest.min(shape_clearance(model, &lp.q, &centre, RADIUS));
        }
        eprintln!(
            "{name} case {cases}: clearance {start:.4} m at the start, closest {closest:.4} m"
        );
        assert!(closest >= start - 1e-9, "{name} case {cases}: from {start} to {closest}");
        assert_eq!(lp.violations, [0, 0, 0]);
    }
    panic!("{name}: {cases} starts of 500 leave room for the body inside the ball");
}

/// A sphere of `radius` 3 cm inside the ball of control point `point` at `q`, toward the
/// camera, in the direction (of 26) with the most room to the links: its centre and its exact
/// clearance to the collision shapes, if that is at least 5 mm.
fn body_inside_the_ball(
    model: &RobotModel,
    camera: &tandem_depth::Camera,
    q: &[f64],
    point: usize,
    radius: f64,
) -> Option<(Vector3<f64>, f64)> {
    let mut kin = KinematicsData::new(model);
    forward_kinematics(model, &mut kin, q, &vec![0.0; q.len()]).unwrap();
    let c = kin.control_points()[point].p_world;
    let ball = model.control_points[point].radius;
    let to_camera = (camera.p_cam_in_world() - c).normalize();
    (0..27)
        .filter(|&k| k != 13)
        .map(|k| {
            Vector3::new((k % 3) as f64 - 1.0, ((k / 3) % 3) as f64 - 1.0, (k / 9) as f64 - 1.0)
        })
        .map(|d| d.normalize())
        .filter(|d| d.dot(&to_camera) > 0.0)
        .map(|d| {
            let centre = c + d * (ball + radius - 0.03);
            (centre, shape_clearance(model, q, &centre, radius))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .filter(|(_, clearance)| *clearance >= 0.005)
}

/// The LWR4, the default parameters, the workspace camera and the index of the elbow's point.
fn lwr4_elbow() -> (RobotModel, ControllerParams, tandem_depth::Camera, usize) {
    let model = RobotModel::builtin("lwr4").unwrap();
    let elbow = model.control_points.iter().position(|c| c.name == "upper_arm_4").unwrap();
    (model, ControllerParams::default(), workspace_camera(), elbow)
}

/// C12 at the body, for a joint before the point's link: the LWR4's joint 3 turns the elbow's
/// ball about an axis through its centre (its column for `upper_arm_4` is 0), so it slides the
/// arm at a body inside that ball along it. Started at ±0.3 rad/s with such a body, it is held
/// in both directions. (Judged at the centre, it was held in neither.) Starts where another
/// point perceives the body within the contact margin, and so may bound the joint too, or where
/// the body lies within 1 cm of the joint's axis, are passed over.
#[test]
fn a_joint_turning_the_ball_about_its_centre_is_held() {
    let (model, params, camera, elbow) = lwr4_elbow();
    const RADIUS: f64 = 0.04;
    let mut rng = Rng(91);
    let mut cases = 0;
    'start: for _ in 0..500 {
        let q0 = random_q(&model, &mut rng, 0.2);
        let Some((centre, _)) = body_inside_the_ball(&model, &camera, &q0, elbow, RADIUS) else {
            continue;
        };
        let frame = frame_of(&camera, &[Capsule::sphere(centre, RADIUS)]);
        let frames = [&frame];
        let (p_t, _, _) = tool(&model, &q0);
        let looking = head(0.0, p_t + Vector3::new(0.3, 0.0, 0.0), looking_along(&-Vector3::x()));
        for speed in [0.3, -0.3] {
            let mut lp = Loop::new(model.clone(), params.clone(), depth_perception(&camera), &q0);
            lp.qd[2] = speed;
            lp.cycle(Some(&looking), Some(DepthInput { frames: &frames, stamp: 0.0 }));
            let d = lp.ctl.diagnostics();
            assert!(d.d_min[elbow] <= 0.0, "the body is inside the ball");
            if (0..d.n_points).any(|i| i != elbow && d.d_min[i] <= params.contact_margin) {
                continue 'start;
            }
            let kin = lp.ctl.kinematics();
            let body = d.nearest[elbow].unwrap();
            let (e, o) = (kin.joint_axis(2), kin.joint_origin(2));
            if e.cross(&(body - o)).norm() < 0.01 {
                continue 'start;
            }
            assert!(kin.control_points()[elbow].jacobian[2].norm() < 1e-9, "on the joint's axis");
            assert_eq!((d.v_lower[2], d.v_upper[2]), (0.0, 0.0), "joint 3 at {speed} rad/s");
        }
        cases += 1;
        if cases == 6 {
            return;
        }
    }
    panic!("{cases} starts of 500 leave room for the body inside the ball");
}

/// C12, a joint moving the arm out of a body inside a ball: it may go on, not faster. The
/// LWR4's joint 2 moves the elbow's ball rigidly; started at 0.3 rad/s in the direction that
/// moves both the ball's centre and the perceived body point away from the body, with the task
/// pulling elsewhere, its bound in that direction is its current speed and the other one 0,
/// and over the next cycles its speed never grows while the body stays inside the ball.
/// (Before, such a joint kept its whole speed limit: in the campaign, with the first task's
/// scale at 0, the SNS drove such joints at their acceleration limits to keep the tool's
/// velocity, and a Panda's link 6 swept into a person at 0.57 m/s.) Starts where another point
/// perceives the body within the contact margin are passed over.
#[test]
fn a_joint_moving_the_arm_out_of_a_body_is_not_sped_up() {
    let (model, params, camera, elbow) = lwr4_elbow();
    const RADIUS: f64 = 0.04;
    const JOINT: usize = 1;
    let mut rng = Rng(17);
    let mut cases = 0;
    for _ in 0..500 {
        let q0 = random_q(&model, &mut rng, 0.2);
        let Some((centre, _)) = body_inside_the_ball(&model, &camera, &q0, elbow, RADIUS) else {
            continue;
        };
        let frame = frame_of(&camera, &[Capsule::sphere(centre, RADIUS)]);
        let frames = [&frame];
        let depth = || Some(DepthInput { frames: &frames, stamp: 0.0 });
        let (p_t, _, _) = tool(&model, &q0);
        let looking = head(0.0, p_t + Vector3::new(0.3, 0.0, 0.0), looking_along(&-Vector3::x()));
        // Which way joint 2 moves the ball away from the body: from a cycle at rest.
        let mut probe = Loop::new(model.clone(), params.clone(), depth_perception(&camera), &q0);
        probe.cycle(Some(&looking), depth());
        let d = probe.ctl.diagnostics();
        if (0..d.n_points).any(|i| i != elbow && d.d_min[i] <= params.contact_margin) {
            continue;
        }
        let kin = probe.ctl.kinematics();
        let (c, body) = (kin.control_points()[elbow].p_world, d.nearest[elbow].unwrap());
        let u = (body - c).normalize();
        let (e, o) = (kin.joint_axis(JOINT), kin.joint_origin(JOINT));
        let (at_centre, at_body) = (e.cross(&(c - o)).dot(&u), e.cross(&(body - o)).dot(&u));
        if at_centre * at_body <= 0.0 || at_body.abs() < 0.05 {
            continue;
        }
        let speed = -0.3 * at_body.signum();
        let mut lp = Loop::new(model.clone(), params.clone(), depth_perception(&camera), &q0);
        lp.qd[JOINT] = speed;
        lp.cycle(Some(&looking), depth());
        let d = lp.ctl.diagnostics();
        assert!(d.d_min[elbow] <= 0.0, "the body is inside the ball");
        let (lo, hi) = (d.v_lower[JOINT], d.v_upper[JOINT]);
        let want = if speed > 0.0 { (0.0, speed) } else { (speed, 0.0) };
        assert!((lo - want.0).abs() < 1e-12 && (hi - want.1).abs() < 1e-12, "{lo} {hi} {want:?}");
        // Other points' bounds can only lower the joint's further.
        for _ in 0..40 {
            if lp.ctl.diagnostics().d_min[elbow] > 0.0 {
                break;
            }
            assert!(lp.qd[JOINT].abs() <= 0.3 + 1e-12, "joint 2 sped up: {}", lp.qd[JOINT]);
            lp.cycle(Some(&looking), depth());
        }
        assert_eq!(lp.violations, [0, 0, 0]);
        cases += 1;
        if cases == 6 {
            return;
        }
    }
    panic!("{cases} starts of 500 leave room for a body joint 2 moves the ball away from");
}
