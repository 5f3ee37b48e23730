//! `Simulation` one cycle at a time: the same run as `run`, an external robot that follows its
//! commands gives the same run, a head pose from elsewhere drives the target, the period can
//! follow a KRC before the first cycle only, live sessions keep one row, bad robot states are
//! refused.

use nalgebra::{Matrix3, Vector3};
use tandem_control::HeadSample;
use tandem_sim::{RunOptions, Scenario, SimError, Simulation, run};

fn options(duration: f64) -> RunOptions {
    RunOptions { duration_s: Some(duration), ..RunOptions::default() }
}

fn key(rows: &[tandem_sim::Row]) -> Vec<String> {
    rows.iter()
        .map(|r| format!("{:?} {:?} {:?} {:?}", r.diag.q, r.diag.target, r.diag.d_min, r.cp_truth))
        .collect()
}

#[test]
fn stepping_by_hand_is_the_run_and_an_external_robot_that_follows_is_the_same() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let reference = run(&scenario, &options(1.0)).unwrap();
    let mut sim = Simulation::new(&scenario, &options(1.0)).unwrap();
    while sim.step().unwrap() {}
    assert!(sim.finished());
    assert!(!sim.step().unwrap(), "nothing after the end");
    let by_hand = sim.finish();
    assert_eq!(by_hand.rows.len(), 200);
    assert_eq!(key(&reference.rows), key(&by_hand.rows));
    // An external robot that is where it was commanded, moving as commanded.
    let mut ext = Simulation::new(&scenario, &options(1.0)).unwrap();
    let n = 7;
    let mut q: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
    let mut qd = vec![0.0; n];
    while !ext.finished() {
        let out = ext.step_measured(&q, &qd).unwrap().expect("a command every cycle");
        q.copy_from_slice(out.q());
        qd.copy_from_slice(out.qd());
    }
    assert_eq!(key(&reference.rows), key(&ext.finish().rows));
}

#[test]
fn a_head_pose_from_elsewhere_becomes_the_controllers_head_input() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let mut sim = Simulation::new(&scenario, &options(4.0)).unwrap();
    // A headset 1.2 m in front of the robot, 1.0 m high, looking back at it (−x): outside the
    // task limit sphere, so the target is 0.3 m inside the sphere on the line of sight, within
    // the arm's reach (C11 would move a target beyond it off that line).
    let position = Vector3::new(1.2, 0.1, 1.0);
    let look = Vector3::new(-1.0, 0.0, 0.0);
    let rotation = Matrix3::from_columns(&[Vector3::y(), -Vector3::z(), look]);
    for _ in 0..400 {
        let t = sim.time();
        sim.set_head_override(Some(HeadSample { t, position, rotation, valid: true }));
        sim.step().unwrap();
    }
    let d = sim.controller().diagnostics();
    let raw = d.head_raw.expect("a head sample accepted").0;
    assert!((raw - position).norm() < 1e-12, "{raw:?}");
    // The target lies on the line of sight, in front of the face.
    let along = (d.target - position).dot(&look);
    let off = ((d.target - position) - look * along).norm();
    assert!(along > 0.1 && off < 1e-6, "target {:?}", d.target);
    // Back to the simulated tracker: its samples are the operator's, elsewhere.
    sim.set_head_override(None);
    for _ in 0..50 {
        sim.step().unwrap();
    }
    let raw = sim.controller().diagnostics().head_raw.unwrap().0;
    assert!((raw - position).norm() > 0.05, "{raw:?}");
}

#[test]
fn the_period_follows_a_krc_before_the_first_cycle_only() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let mut sim = Simulation::new(&scenario, &options(0.5)).unwrap();
    sim.set_period(0.001).unwrap();
    assert_eq!(sim.controller().params().period, 0.001);
    assert!(sim.set_period(0.5).is_err(), "outside the controller's range");
    let mut cycles = 0;
    while sim.step().unwrap() {
        cycles += 1;
    }
    assert_eq!(cycles, 500, "0.5 s at 1 ms");
    let mut late = Simulation::new(&scenario, &options(0.5)).unwrap();
    late.step().unwrap();
    assert!(matches!(late.set_period(0.001), Err(SimError::Scenario(_))));
}

#[test]
fn a_live_session_keeps_only_the_latest_row() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let live = RunOptions { live: true, real_time: true, ..options(1.0) };
    let mut sim = Simulation::new(&scenario, &live).unwrap();
    for k in 0..100 {
        sim.step().unwrap();
        assert_eq!(sim.record().rows.len(), 1);
        assert!((sim.last_row().unwrap().diag.t - k as f64 * 0.005).abs() < 1e-9);
    }
    assert!(!sim.scene().is_empty());
}

#[test]
fn an_external_robot_state_of_the_wrong_size_or_not_finite_is_refused() {
    let scenario = Scenario::resolve("experiment-1").unwrap();
    let mut sim = Simulation::new(&scenario, &options(1.0)).unwrap();
    assert!(matches!(sim.step_measured(&[0.0; 6], &[0.0; 6]), Err(SimError::Robot(_))));
    // At the robot's own state (no re-sync), a NaN in one position or one velocity.
    let q0: Vec<f64> = scenario.robot.q0_deg.iter().map(|d| d.to_radians()).collect();
    let not_finite = |r: Result<_, SimError>| {
        matches!(r, Err(SimError::Robot(tandem_sim::robot::RobotError::NotFinite)))
    };
    let mut q = q0.clone();
    q[2] = f64::NAN;
    assert!(not_finite(sim.step_measured(&q, &[0.0; 7])));
    let mut qd = [0.0; 7];
    qd[4] = f64::NAN;
    assert!(not_finite(sim.step_measured(&q0, &qd)));
    qd[4] = f64::INFINITY;
    assert!(not_finite(sim.step_measured(&q0, &qd)));
    assert_eq!(sim.time(), 0.0, "no cycle was run");
    assert!(sim.step_measured(&q0, &[0.0; 7]).unwrap().is_some());
    assert!(sim.time() > 0.0);
}
