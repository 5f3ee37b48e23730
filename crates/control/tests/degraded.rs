//! Defined behaviour for every degraded input: head missing, stale, invalid, malformed or
//! jumping; depth stale or malformed; NaN robot state; an unreachable target.

mod common;

use common::*;
use nalgebra::{Matrix3, Vector3};
use tandem_control::step::REACH_MARGIN;
use tandem_control::{
    ControlError, Controller, ControllerParams, DepthInput, HeadRejection, HeadStatus, Mode,
    Perception, StepInput, StepStatus,
};
use tandem_model::RobotModel;

const Q0: [f64; 7] = [0.2, 0.6, -0.1, -1.2, 0.1, 0.8, 0.0];

fn lwr4() -> RobotModel {
    RobotModel::builtin("lwr4").unwrap()
}

/// A head 1.6 m in front of the robot at face height, looking back at it.
fn operator_head(t: f64) -> tandem_control::HeadSample {
    head(t, Vector3::new(1.6, 0.1, 1.1), looking_along(&Vector3::new(-1.0, 0.0, -0.2)))
}

#[test]
fn no_head_ever_holds_the_tool_where_it_is() {
    let mut lp = Loop::new(lwr4(), ControllerParams::default(), Perception::Disabled, &Q0);
    lp.cycle(None, None);
    let start = lp.ctl.diagnostics().ee_position;
    for _ in 0..400 {
        lp.cycle(None, None);
    }
    let d = lp.ctl.diagnostics();
    assert_eq!((d.mode, d.head_status), (Mode::Stop, HeadStatus::Lost));
    assert!(d.status.contains(StepStatus::HEAD_LOST));
    assert!((d.ee_position - start).norm() < 1e-4, "drifted {}", (d.ee_position - start).norm());
}

#[test]
fn a_silent_tracker_holds_for_the_grace_period_then_stops_and_recovers() {
    let params = ControllerParams::default();
    let (age, grace) = (params.head_max_age, params.head_grace);
    let mut lp = Loop::new(lwr4(), params, Perception::Disabled, &Q0);
    for _ in 0..200 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), None);
    }
    assert_eq!(lp.ctl.diagnostics().head_status, HeadStatus::Tracking);
    let last = operator_head(lp.t - 0.005);
    let target = lp.ctl.diagnostics().target;
    // The tracker goes silent: the same old sample keeps arriving.
    let mut saw_holding = false;
    while lp.t < last.t + age + grace + 0.2 {
        lp.cycle(Some(&last), None);
        let d = lp.ctl.diagnostics();
        if lp.t - last.t < age + grace - 0.01 {
            assert!(d.head_status != HeadStatus::Lost);
            saw_holding |= d.head_status == HeadStatus::Holding;
            assert_eq!(d.mode, Mode::Follow);
            assert_eq!(d.target, target, "the last valid target is kept");
        }
    }
    assert!(saw_holding);
    let d = lp.ctl.diagnostics();
    assert_eq!((d.mode, d.head_status), (Mode::Stop, HeadStatus::Lost));
    assert_eq!(d.requested_mode, Mode::Follow);
    // A fresh sample: tracking resumes in the requested mode.
    let h = operator_head(lp.t);
    lp.cycle(Some(&h), None);
    assert_eq!(
        (lp.ctl.diagnostics().mode, lp.ctl.diagnostics().head_status),
        (Mode::Follow, HeadStatus::Tracking)
    );
    assert_eq!(lp.violations, [0, 0, 0]);
}

#[test]
fn invalid_malformed_and_jumping_samples_are_rejected() {
    let mut lp = Loop::new(lwr4(), ControllerParams::default(), Perception::Disabled, &Q0);
    for _ in 0..100 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), None);
    }
    let target = lp.ctl.diagnostics().target;
    let mut cases: Vec<(tandem_control::HeadSample, HeadRejection)> = Vec::new();
    let mut h = operator_head(0.0);
    h.valid = false;
    cases.push((h, HeadRejection::Invalid));
    let mut h = operator_head(0.0);
    h.position.y = f64::NAN;
    cases.push((h, HeadRejection::Malformed));
    let mut h = operator_head(0.0);
    h.rotation = Matrix3::new(1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0);
    cases.push((h, HeadRejection::Malformed));
    let mut h = operator_head(0.0);
    h.position.x += 1.0; // 1 m in 5 ms
    cases.push((h, HeadRejection::Outlier));
    for (mut sample, why) in cases {
        sample.t = lp.t;
        lp.cycle(Some(&sample), None);
        let d = lp.ctl.diagnostics();
        assert_eq!(d.head_rejection, Some(why));
        assert_eq!(d.head_status, HeadStatus::Holding);
        assert!((d.target - target).norm() < 1e-9, "{why:?} moved the target");
    }
    // A sample stamped in the future is stale.
    let mut h = operator_head(lp.t + 1.0);
    h.t = lp.t + 1.0;
    lp.cycle(Some(&h), None);
    assert_eq!(lp.ctl.diagnostics().head_rejection, Some(HeadRejection::Stale));
}

#[test]
fn stale_depth_brings_the_robot_to_rest_within_its_bounds_and_fresh_depth_resumes() {
    let camera = workspace_camera();
    let frame = frame_of(&camera, &[]);
    let frames = [&frame];
    let model = lwr4();
    let mut lp =
        Loop::new(model.clone(), ControllerParams::default(), depth_perception(&camera), &Q0);
    // Moving toward the head with fresh (empty) depth.
    for _ in 0..300 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: lp.t }));
    }
    let speed = lp.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(speed > 0.05, "should be moving, joint speed {speed}");
    assert!(!lp.ctl.diagnostics().status.contains(StepStatus::DEPTH_STALE));
    // The camera freezes: its last frame ages past 100 ms.
    let frozen = lp.t;
    let mut prev = speed;
    for _ in 0..200 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: frozen }));
        let s = lp.qd.iter().map(|v| v * v).sum::<f64>().sqrt();
        if lp.t - frozen > 0.11 {
            assert!(lp.ctl.diagnostics().status.contains(StepStatus::DEPTH_STALE));
            assert!(s <= prev + 1e-12, "speed rose in the monitored stop");
        }
        prev = s;
    }
    assert!(prev < 1e-9, "not at rest: {prev}");
    assert_eq!(lp.violations, [0, 0, 0]);
    // No depth at all is the same; fresh data resumes the task.
    let h = operator_head(lp.t);
    lp.cycle(Some(&h), None);
    assert!(lp.ctl.diagnostics().status.contains(StepStatus::DEPTH_STALE));
    for _ in 0..100 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: lp.t }));
    }
    assert!(lp.qd.iter().map(|v| v * v).sum::<f64>().sqrt() > 0.01);
}

#[test]
fn a_wrong_size_or_missing_camera_frame_is_a_monitored_stop() {
    let camera = workspace_camera();
    let small = tandem_depth::DepthImage::new(320, 240).unwrap();
    let mut ctl =
        Controller::new(lwr4(), ControllerParams::default(), depth_perception(&camera)).unwrap();
    let qd = [0.0; 7];
    let h = operator_head(0.0);
    let frames = [&small];
    ctl.step(&StepInput {
        t: 0.0,
        q: &Q0,
        qd: &qd,
        head: Some(&h),
        depth: Some(DepthInput { frames: &frames, stamp: 0.0 }),
    })
    .unwrap();
    let s = ctl.diagnostics().status;
    assert!(s.contains(StepStatus::DEPTH_REJECTED) && s.contains(StepStatus::DEPTH_STALE));
    let none: [&tandem_depth::DepthImage; 0] = [];
    ctl.step(&StepInput {
        t: 0.005,
        q: &Q0,
        qd: &qd,
        head: Some(&h),
        depth: Some(DepthInput { frames: &none, stamp: 0.0 }),
    })
    .unwrap();
    assert!(ctl.diagnostics().status.contains(StepStatus::DEPTH_REJECTED));
}

#[test]
fn a_nan_robot_state_gives_a_bounded_braking_step() {
    let model = lwr4();
    let mut ctl =
        Controller::new(model.clone(), ControllerParams::default(), Perception::Disabled).unwrap();
    let mut q = Q0;
    q[2] = f64::NAN;
    let qd = [0.0; 7];
    // No valid state yet: nothing can be commanded.
    let e = ctl.step(&StepInput { t: 0.0, q: &q, qd: &qd, head: None, depth: None }).unwrap_err();
    assert_eq!(e, ControlError::NoValidState);
    // Wrong length.
    assert!(matches!(
        ctl.step(&StepInput { t: 0.0, q: &Q0[..6], qd: &qd, head: None, depth: None }),
        Err(ControlError::StateLength { .. })
    ));
    // Moving, then NaN: brake from the last valid state.
    let qd_moving = [0.5, -0.4, 0.3, 0.2, -0.6, 0.1, 0.9];
    ctl.step(&StepInput { t: 0.0, q: &Q0, qd: &qd_moving, head: None, depth: None }).unwrap();
    let out =
        *ctl.step(&StepInput { t: 0.005, q: &q, qd: &qd_moving, head: None, depth: None }).unwrap();
    assert!(ctl.diagnostics().status.contains(StepStatus::BAD_ROBOT_STATE));
    for j in 0..7 {
        let a = model.joints[j].limits.acceleration;
        assert!(out.qdd[j].abs() <= a + 1e-12 && out.q[j].is_finite());
        // Decelerating: the speed shrinks.
        assert!(out.qd[j].abs() < qd_moving[j].abs());
    }
    // NaN velocity, and a NaN time, likewise.
    let mut bad = qd_moving;
    bad[0] = f64::INFINITY;
    ctl.step(&StepInput { t: 0.01, q: &Q0, qd: &bad, head: None, depth: None }).unwrap();
    assert!(ctl.diagnostics().status.contains(StepStatus::BAD_ROBOT_STATE));
    ctl.step(&StepInput { t: f64::NAN, q: &Q0, qd: &qd, head: None, depth: None }).unwrap();
    assert!(ctl.diagnostics().status.contains(StepStatus::BAD_ROBOT_STATE));
}

/// A task limit sphere far larger than the arm's reach and a head 3 m away: the target
/// (0.3 m in front of the head) is out of reach. The controller keeps the follow target
/// `REACH_MARGIN` inside the reach (C11), so the arm comes to rest as close to the requested
/// target as that ball allows, off the stretched, singular pose (docs/controller.md,
/// "Singularities"; without C11 it stalled stretched 0.15 m short of that, the SNS scale ~0).
#[test]
fn an_unreachable_target_is_approached_as_close_as_the_arm_reaches() {
    let params = ControllerParams { sphere_radius: 5.0, ..ControllerParams::default() };
    let d = params.d;
    let mut lp = Loop::new(lwr4(), params, Perception::Disabled, &Q0);
    let far =
        head(0.0, Vector3::new(2.5, 1.5, 2.5), looking_along(&Vector3::new(-1.0, -0.6, -0.9)));
    let requested = tandem_control::tasks::follow_target(&far.position, &far.rotation, d);
    let shoulder = Vector3::new(0.0, 0.0, 0.3105);
    // The LWR4 stretched: the tool 1 m from the shoulder.
    let reach = 1.0;
    let (mut fallbacks, mut tool_then, mut jerkiest) = (0, Vector3::zeros(), 0.0f64);
    for k in 0..7000 {
        let mut h = far;
        h.t = lp.t;
        let before = lp.qd.clone();
        lp.cycle(Some(&h), None);
        if k >= 6000 && lp.ctl.diagnostics().status.contains(StepStatus::SOLVER_FALLBACK) {
            fallbacks += 1;
        }
        if k == 6800 {
            tool_then = lp.ctl.diagnostics().ee_position;
        }
        if k > 6800 {
            let dt = lp.ctl.params().period;
            let most = before.iter().zip(&lp.qd).map(|(a, b)| ((b - a) / dt).abs());
            jerkiest = most.fold(jerkiest, f64::max);
        }
    }
    let diag = lp.ctl.diagnostics();
    let closest = (requested - shoulder).norm() - reach;
    assert!(closest > 2.0, "the target was reachable after all: {closest}");
    // The target in use: on the line from the shoulder to the requested one, REACH_MARGIN
    // inside the reach; the tool on it and at rest, the task met in full.
    let along = (diag.target - shoulder).normalize().dot(&(requested - shoulder).normalize());
    assert!((along - 1.0).abs() < 1e-9, "target off the line: {along}");
    let radius = (diag.target - shoulder).norm();
    assert!((radius - (reach - REACH_MARGIN)).abs() < 1e-9, "target at {radius} m");
    assert!(diag.position_error.norm() < 1e-3, "error {} m", diag.position_error.norm());
    let to_requested = (diag.ee_position - requested).norm();
    assert!(to_requested < closest + REACH_MARGIN + 1e-3, "{to_requested} m, closest {closest} m");
    // The tool at rest; the arm may still turn slowly in the null space toward the pointing
    // cone (the second task), but smoothly: no joint chattering at ±A.
    let moved = (diag.ee_position - tool_then).norm();
    assert!(moved < 1e-4, "the tool moved {moved} m in the last second");
    assert!(lp.qd.iter().all(|v| v.abs() < 1e-2), "not at rest: {:?}", lp.qd);
    assert!(jerkiest < 0.1, "a joint accelerated at {jerkiest} rad/s² in the last second");
    assert_eq!(fallbacks, 0, "solver fallbacks over the last 5 s");
    assert_eq!(lp.violations, [0, 0, 0]);
}

#[test]
fn mode_and_parameter_changes_take_effect_next_cycle_within_bounds() {
    let mut lp = Loop::new(lwr4(), ControllerParams::default(), Perception::Disabled, &Q0);
    let (mut frozen, mut fastest) = (None, 0.0f64);
    for k in 0..2400 {
        let h = operator_head(lp.t);
        match k {
            400 => lp.ctl.set_mode(Mode::Circle, lp.t),
            900 => lp.ctl.set_theta_d(90.0).unwrap(),
            1300 => lp.ctl.set_mode(Mode::Stop, lp.t),
            1700 => {
                let mut p = lp.ctl.params().clone();
                p.v_max = 0.05;
                p.d = 0.25;
                lp.ctl.set_params(p).unwrap();
                lp.ctl.set_mode(Mode::Follow, lp.t);
            }
            _ => {}
        }
        lp.cycle(Some(&h), None);
        let d = lp.ctl.diagnostics();
        if k == 401 {
            assert_eq!(d.mode, Mode::Circle);
        }
        if k == 901 {
            assert!((d.theta_d - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        }
        // Stop freezes the target where it was.
        if k == 1301 {
            assert_eq!(d.mode, Mode::Stop);
            frozen = Some(d.target);
        }
        if (1302..1700).contains(&k) {
            assert_eq!(Some(d.target), frozen, "cycle {k}");
        }
        // The new speed limit holds from the next cycle, and binds (the error after the stop
        // asks for more).
        if k > 1701 {
            assert!(d.speed <= 0.05 + 1e-12, "cycle {k}: {} m/s", d.speed);
            fastest = fastest.max(d.speed);
        }
    }
    assert!(fastest > 0.05 - 1e-9, "the limit never bound: at most {fastest} m/s");
    assert!(lp.ctl.set_theta_d(200.0).is_err());
    let mut bad = lp.ctl.params().clone();
    bad.k_v = f64::NAN;
    assert!(lp.ctl.set_params(bad).is_err());
    assert_eq!(lp.violations, [0, 0, 0]);
}

/// A robot state that stays non-finite: the braking integrates from its own previous command,
/// every command within the acceleration bound of the one before, to rest, then holds — never
/// the same position sent again while the previous command was still moving.
#[test]
fn a_robot_state_that_stays_nan_brakes_from_the_previous_command_to_rest() {
    let model = lwr4();
    let mut ctl =
        Controller::new(model.clone(), ControllerParams::default(), Perception::Disabled).unwrap();
    let qd_moving = [0.5, -0.4, 0.3, 0.2, -0.6, 0.1, 0.9];
    let first =
        *ctl.step(&StepInput { t: 0.0, q: &Q0, qd: &qd_moving, head: None, depth: None }).unwrap();
    let mut nan = Q0;
    nan[3] = f64::NAN;
    let period = ctl.params().period;
    let (mut prev_q, mut prev_step) = (first.q, [0.0; 7]);
    for j in 0..7 {
        prev_step[j] = first.q[j] - Q0[j];
    }
    for k in 0..400 {
        let t = period * (k + 1) as f64;
        let out =
            *ctl.step(&StepInput { t, q: &nan, qd: &qd_moving, head: None, depth: None }).unwrap();
        assert!(ctl.diagnostics().status.contains(StepStatus::BAD_ROBOT_STATE));
        for j in 0..7 {
            let l = &model.joints[j].limits;
            let step = out.q[j] - prev_q[j];
            assert!(step.abs() <= l.velocity * period + 1e-12, "cycle {k} joint {j}");
            let second = step - prev_step[j];
            assert!(
                second.abs() <= l.acceleration * period * period * (1.0 + 1e-9),
                "cycle {k} joint {j}: second difference {second}"
            );
            prev_step[j] = step;
        }
        prev_q = out.q;
    }
    // At rest, holding one position.
    assert!(ctl.diagnostics().qd.iter().all(|v| v.abs() < 1e-12), "{:?}", ctl.diagnostics().qd);
    assert!(prev_step.iter().all(|w| w.abs() < 1e-12));
    // It did travel: the brake from 0.9 rad/s at 5.2 rad/s² covers ≈ 0.08 rad on joint 7.
    assert!((prev_q[6] - Q0[6]) > 0.05, "joint 7 moved {}", prev_q[6] - Q0[6]);
}

/// One head sample stamped in the future is rejected and does not lock out the valid samples
/// that follow it.
#[test]
fn a_head_sample_from_the_future_does_not_lock_tracking_out() {
    let mut lp = Loop::new(lwr4(), ControllerParams::default(), Perception::Disabled, &Q0);
    for _ in 0..50 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), None);
    }
    assert_eq!(lp.ctl.diagnostics().head_status, HeadStatus::Tracking);
    let future = operator_head(lp.t + 30.0);
    lp.cycle(Some(&future), None);
    assert_eq!(lp.ctl.diagnostics().head_rejection, Some(HeadRejection::Stale));
    // The next valid sample is tracked at once.
    let h = operator_head(lp.t);
    lp.cycle(Some(&h), None);
    let d = lp.ctl.diagnostics();
    assert_eq!((d.head_status, d.head_rejection), (HeadStatus::Tracking, None));
    for _ in 0..20 {
        let h = operator_head(lp.t);
        lp.cycle(Some(&h), None);
        assert_eq!(lp.ctl.diagnostics().head_status, HeadStatus::Tracking);
    }
}

/// An `ee_point` that names no control point is refused at construction and by `set_params`,
/// naming the key (it would silently switch the end-effector repulsion off).
#[test]
fn an_unknown_ee_point_is_refused_naming_the_key() {
    let bad = ControllerParams { ee_point: "tooltip".into(), ..ControllerParams::default() };
    let e = Controller::new(lwr4(), bad.clone(), Perception::Disabled).err().unwrap();
    let text = e.to_string();
    assert!(text.contains("`ee_point`") && text.contains("tooltip"), "{text}");
    assert!(text.contains("tool_tip"), "lists the robot's points: {text}");
    let mut ctl =
        Controller::new(lwr4(), ControllerParams::default(), Perception::Disabled).unwrap();
    let e = ctl.set_params(bad).unwrap_err();
    assert!(e.to_string().contains("`ee_point`"), "{e}");
    assert_eq!(ctl.params().ee_point, "tool_tip", "nothing changed");
}

/// The parameter rules this controller adds or shares: `θ_d` in [0, 180] (the same check for
/// a whole parameter set and for a menu choice), the contact margin (C10) non-negative and
/// below ρ, and a TOML table that does not parse is a typed error naming the key.
#[test]
fn bad_parameters_are_refused_with_the_key() {
    use tandem_control::{ControllerParams, ParamError};
    for th in [-0.1, 180.1, f64::NAN] {
        let e = ControllerParams::check_theta_d(th).unwrap_err();
        assert_eq!(e.key(), "theta_d_deg");
        let whole = ControllerParams { theta_d_deg: th, ..ControllerParams::default() };
        assert_eq!(whole.validate().unwrap_err().to_string(), e.to_string());
    }
    assert!(
        ControllerParams::check_theta_d(0.0).is_ok()
            && ControllerParams::check_theta_d(180.0).is_ok()
    );
    let d = ControllerParams::default();
    for m in [-0.001, d.rho, f64::INFINITY] {
        let p = ControllerParams { contact_margin: m, ..d.clone() };
        assert_eq!(p.validate().unwrap_err().key(), "contact_margin", "{m}");
    }
    assert!(ControllerParams { contact_margin: 0.0, ..d.clone() }.validate().is_ok());
    let e = ControllerParams::from_toml_str("contact_margn = 0.02\n").unwrap_err();
    assert!(matches!(&e, ParamError::Toml(m) if m.contains("contact_margn")), "{e}");
    let e = ControllerParams::from_toml_str("contact_margin = 0.5\n").unwrap_err();
    assert_eq!(e.key(), "contact_margin");
}

/// The state of the test below, with a body perceived 0.2 m from the arm's first control
/// point (the iiwa's upper arm): when the task is infeasible C5 brakes, and goes on braking
/// until the arm is at rest, instead of braking one cycle between cycles that drive the arm
/// again — the chatter of the campaign's `e000043` near a person. Without the latch the first
/// braking run here ends after one cycle with the arm still moving; with it, over 5 s, two
/// runs, each to rest.
#[test]
fn with_a_body_near_an_infeasible_task_brakes_the_arm_to_rest() {
    let model = RobotModel::builtin("iiwa14").unwrap();
    let q0 = [1.0006938, -0.1255808, -0.8584036, 2.0943949, -1.4808587, -2.094391, 0.0050615];
    let mut kin = tandem_model::KinematicsData::new(&model);
    tandem_model::forward_kinematics(&model, &mut kin, &q0, &[0.0; 7]).unwrap();
    let near = kin.control_points()[0].p_world + Vector3::new(0.2, 0.0, 0.0);
    let camera = workspace_camera();
    let frame = frame_of(&camera, &[tandem_depth::Capsule::sphere(near, 0.03)]);
    let frames = [&frame];
    let mut lp = Loop::new(model, ControllerParams::default(), depth_perception(&camera), &q0);
    lp.qd = vec![0.0261799, 0.0261799, -0.0199959, 0.0014649, 0.0062681, -0.0065465, 0.0];
    let eye = Vector3::new(0.4998518, 0.7115124, 0.8538605);
    let sight = Vector3::new(0.045091004, -0.98568809, -0.16243702);
    // A braking run: from a fallback cycle until every joint is below 1e-3 rad/s. Broken:
    // a cycle inside one that is not a fallback (the solver drove the arm again).
    let (mut runs, mut braking, mut broken, mut fastest) = (0, false, 0, 0.0f64);
    for _ in 0..1000 {
        let h = head(lp.t, eye, looking_along(&sight));
        let speed = lp.qd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        lp.cycle(Some(&h), Some(DepthInput { frames: &frames, stamp: lp.t }));
        let d = lp.ctl.diagnostics();
        assert!(d.d_min.iter().any(|m| *m < 0.3), "the body is not perceived within ρ");
        let now = d.status.contains(StepStatus::SOLVER_FALLBACK);
        if now && !braking {
            runs += 1;
            fastest = fastest.max(speed);
        }
        broken += usize::from(braking && !now);
        braking = (braking || now) && lp.qd.iter().any(|v| v.abs() > 1e-3);
    }
    eprintln!("runs {runs} broken {broken} fastest start {fastest}");
    assert_eq!(broken, 0, "{broken} braking runs ended before the arm was at rest");
    assert!(runs >= 1, "the task never became infeasible");
    assert_eq!(lp.violations, [0, 0, 0]);
}

/// A target that pulls two joints further into their position limits (the iiwa's joints 4 and
/// 6 at +120° and −120°: the state of the campaign episode `default-2026-e000323` at 1.59 s,
/// to 7 digits): the arm must leave the limits and close on its target, not chatter on them.
/// With the box's old continuous braking condition a joint on its limit was let back toward it
/// and then had to turn round within one period (docs/sns.md, "The box of the step"); the
/// reversal made the task's drift infeasible every other cycle, C5 braked, and joints 1 and 2
/// were driven at ±A, 100 times a second, while the target pulled: 100 separate solver
/// fallbacks and 196 turns on a limit in this second, the tool 0.863 m from its target at the
/// end against 0.866 m at the start (the episode sat 0.98 m from its target for 2 s doing it).
/// With the exact condition no joint turns on a limit, but the drift is still infeasible while
/// joints 1 and 2 turn fast (it needs joints 4 and 6 to move into their limits): when C5 braked
/// there, its 12 separate braking runs (26 cycles) drove joints 1 and 2 at ±A in alternate
/// cycles: 47 times a joint's acceleration flipped sign from one cycle to the next at more
/// than 1 rad/s² each side, the tool 0.707 m from its target at the end. With C5's command
/// nearest to meeting the drift: 2 runs (40 cycles), 3 such flips, 0.735 m.
#[test]
fn an_arm_held_at_two_joint_limits_does_not_chatter() {
    let model = RobotModel::builtin("iiwa14").unwrap();
    let limits: Vec<_> = model.joints.iter().map(|j| j.limits).collect();
    let q0 = [1.0006938, -0.1255808, -0.8584036, 2.0943949, -1.4808587, -2.094391, 0.0050615];
    let mut lp = Loop::new(model, ControllerParams::default(), Perception::Disabled, &q0);
    lp.qd = vec![0.0261799, 0.0261799, -0.0199959, 0.0014649, 0.0062681, -0.0065465, 0.0];
    let eye = Vector3::new(0.4998518, 0.7115124, 0.8538605);
    let sight = Vector3::new(0.045091004, -0.98568809, -0.16243702);
    lp.cycle(Some(&head(lp.t, eye, looking_along(&sight))), None);
    let start = lp.ctl.diagnostics().position_error.norm();
    let period = lp.ctl.params().period;
    let (mut entries, mut fallback, mut bounces, mut flips) = (0, false, 0, 0);
    let mut last_qdd: Option<Vec<f64>> = None;
    for k in 0..200 {
        let h = head(lp.t, eye, looking_along(&sight));
        let before = lp.qd.clone();
        lp.cycle(Some(&h), None);
        let now = lp.ctl.diagnostics().status.contains(StepStatus::SOLVER_FALLBACK);
        entries += usize::from(now && !fallback);
        fallback = now;
        // A joint on a limit that turns round within one cycle (after the first few: the
        // start state comes from the old rule). The old rule's turns were at ~AT/2 = 0.03
        // rad/s; a joint 5e-10 rad short of its limit may creep at 2e-7 rad/s either way.
        for (j, (a, b)) in before.iter().zip(&lp.qd).enumerate() {
            let l = &limits[j];
            let on_limit = (lp.q[j] - l.lower).min(l.upper - lp.q[j]) < 1e-6;
            bounces += usize::from(k > 3 && on_limit && a * b < 0.0 && a.abs().min(b.abs()) > 1e-6);
        }
        // Chatter: a joint's acceleration flips sign from one cycle to the next, > 1 rad/s²
        // on both sides.
        let qdd: Vec<f64> = before.iter().zip(&lp.qd).map(|(a, b)| (b - a) / period).collect();
        if let Some(last) = &last_qdd {
            flips += last
                .iter()
                .zip(&qdd)
                .filter(|(a, b)| *a * *b < 0.0 && a.abs().min(b.abs()) > 1.0)
                .count();
        }
        last_qdd = Some(qdd);
    }
    let error = lp.ctl.diagnostics().position_error.norm();
    assert_eq!(bounces, 0, "joints turned round on a limit {bounces} times");
    assert!(flips <= 6, "accelerations flipped sign {flips} times between cycles");
    assert!(entries <= 5, "{entries} separate solver fallbacks in 1 s");
    assert!(error < start - 0.1, "the tool stayed {error} m from its target (from {start} m)");
    assert_eq!(lp.violations, [0, 0, 0]);
}
