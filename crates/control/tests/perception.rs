//! Self-removal at the frame's capture time: the joint history, and a moving arm whose frame
//! arrives late.

mod common;

use common::*;
use tandem_control::perception::{JointHistory, PerceptionError, SelfRemoval};
use tandem_depth::{
    Ball, Capsule, DistanceEngine, DistanceParams, PointDistance, ProcessingParams,
};
use tandem_model::{KinematicsData, RobotModel, forward_kinematics};

#[test]
fn the_history_interpolates_and_refuses_times_it_does_not_hold() {
    let mut h = JointHistory::new(2, 8);
    let mut out = [0.0; 2];
    assert!(matches!(h.at(0.0, &mut out), Err(PerceptionError::OutsideHistory { .. })));
    // q(t) = (t, −2t), sampled every 0.1 s; the ring holds 8 samples.
    for k in 0..20 {
        let t = k as f64 * 0.1;
        h.push(t, &[t, -2.0 * t]);
    }
    for t in [1.21, 1.25, 1.333, 1.9] {
        h.at(t, &mut out).unwrap();
        assert!((out[0] - t).abs() < 1e-12 && (out[1] + 2.0 * t).abs() < 1e-12, "{t}: {out:?}");
    }
    // Older than the ring, or too far in the future.
    assert!(h.at(1.0, &mut out).is_err());
    assert!(h.at(1.95, &mut out).is_err());
    // Just past the newest sample: the newest sample.
    h.at(1.905, &mut out).unwrap();
    assert!((out[0] - 1.9).abs() < 1e-12 && (out[1] + 3.8).abs() < 1e-12);
    // Out-of-order, non-finite and wrong-length samples are ignored.
    h.push(1.5, &[0.0, 0.0]);
    h.push(f64::NAN, &[0.0, 0.0]);
    h.push(2.0, &[f64::NAN, 0.0]);
    h.push(2.0, &[1.0]);
    h.at(1.9, &mut out).unwrap();
    assert!((out[0] - 1.9).abs() < 1e-12 && (out[1] + 3.8).abs() < 1e-12, "{out:?}");
}

#[test]
fn a_late_frame_of_a_moving_arm_is_cleaned_at_its_capture_time() {
    let model = RobotModel::builtin("lwr4").unwrap();
    let camera = workspace_camera();
    let q_at = |t: f64| [0.8 * t, 0.5 + 0.3 * t, 0.0, -1.2, 0.0, 0.7, 0.0];
    // The arm moves; the frame was captured at 0.40 s and arrives at 0.50 s.
    let mut history = JointHistory::new(7, 200);
    for k in 0..=100 {
        let t = k as f64 * 0.005;
        history.push(t, &q_at(t));
    }
    let captured = 0.40;
    let mut kin = KinematicsData::new(&model);
    forward_kinematics(&model, &mut kin, &q_at(captured), &[0.0; 7]).unwrap();
    let arm: Vec<Capsule> = (0..model.collision.len())
        .map(|i| {
            let (a, b, r) = kin.collision_world(&model, i).segment();
            Capsule { a: a.coords, b: b.coords, radius: r }
        })
        .collect();
    let mut frame = frame_of(&camera, &arm);
    let mut stale = frame.clone();
    let mut pipeline =
        SelfRemoval::new(model.clone(), vec![camera.clone()], ProcessingParams::default());
    pipeline.process(0, &mut frame, captured, &history).unwrap();
    // Cleaned at "now" (the configuration of 0.5 s) instead: slivers of the arm remain.
    pipeline.process(0, &mut stale, 0.5, &history).unwrap();

    // The control points at the capture time see nothing in the cleaned frame.
    let engine = DistanceEngine::new(vec![camera.clone()]).unwrap();
    let points: Vec<Ball> = model
        .control_points
        .iter()
        .zip(kin.control_points())
        .map(|(c, k)| Ball { p_world: k.p_world, radius: c.radius })
        .collect();
    let mut out = vec![PointDistance::default(); points.len()];
    engine.evaluate(&[&frame], &points, &DistanceParams::default(), &mut out).unwrap();
    assert!(
        out.iter().all(|d| d.h == 0),
        "the arm still sees itself: {:?}",
        out.iter().map(|d| d.h).collect::<Vec<_>>()
    );
    engine.evaluate(&[&stale], &points, &DistanceParams::default(), &mut out).unwrap();
    assert!(out.iter().any(|d| d.h > 0), "the wrong configuration should leave robot pixels");
    // A frame from before the history began is refused, not silently cleaned with a guess.
    let mut old = frame_of(&camera, &arm);
    assert!(matches!(
        pipeline.process(0, &mut old, -1.0, &history),
        Err(PerceptionError::OutsideHistory { .. })
    ));
    assert!(matches!(
        pipeline.process(3, &mut old, captured, &history),
        Err(PerceptionError::NoCamera(3))
    ));
}
