//! The paper's experiments replayed (docs/scenarios.md, "Shipped scenarios"), asserted from the
//! run's summary and time series, plus determinism, the depth-vs-truth check and the fault
//! scenario.
//!
//! Every shipped scenario runs in full (385 simulated seconds together), each asserted against
//! what its description promises. Experiment 1's run is shared by the tests that read it under
//! `cargo test` (nextest runs each test in a process of its own); every other scenario is one
//! test. The sim and control crates are built at opt-level 3 in the dev profile (Cargo.toml).

use std::sync::OnceLock;

use tandem_control::{HeadStatus, Mode, StepStatus};
use tandem_sim::{Record, RunOptions, Scenario, Summary, run};

fn simulate(name: &str, duration: Option<f64>, seed: Option<u64>) -> (Record, Summary) {
    let scenario = Scenario::resolve(name).expect("shipped scenario");
    let record =
        run(&scenario, &RunOptions { seed, duration_s: duration, ..RunOptions::default() })
            .expect("run");
    let summary = Summary::of(&record);
    (record, summary)
}

fn experiment_1() -> &'static (Record, Summary) {
    static RUN: OnceLock<(Record, Summary)> = OnceLock::new();
    RUN.get_or_init(|| simulate("experiment-1", None, None))
}

/// Rows with `t` in `[t0, t1)`.
fn window(record: &Record, t0: f64, t1: f64) -> impl Iterator<Item = &tandem_sim::Row> {
    record.rows.iter().filter(move |r| r.diag.t >= t0 && r.diag.t < t1)
}

fn max_of(it: impl Iterator<Item = f64>) -> f64 {
    it.fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn experiment_1_settles_below_2_mm_without_bound_violations() {
    let (record, s) = experiment_1();
    eprintln!("experiment 1 summary: {}", serde_json::to_string(s).unwrap());
    assert_eq!(record.rows.len(), 15_000);
    let v = s.bound_violations;
    assert_eq!((v.position, v.velocity, v.acceleration), (0, 0, 0));
    // The robot is fed what the port's guard let out: the controller's own commands kept
    // every bound when the guard never had to brake.
    assert_eq!(s.guard_interventions, 0);
    let settled = s.position_error.settled_m.expect("experiment 1 has a still phase of ≥ 15 s");
    assert!(settled < 0.002, "settled error {settled} m");
    // Nothing ever touches the robot (ground truth).
    assert!(s.min_clearance_m.human.unwrap() > 0.05, "{:?}", s.min_clearance_m);
    assert!(s.min_clearance_m.obstacles.unwrap() > 0.05, "{:?}", s.min_clearance_m);
    // The pointing task (lower priority) gives way first (Fig. 12): its error, as the lateral
    // miss at the operator's distance d (rad × m), is larger than the position error (m).
    let d = tandem_control::ControllerParams::default().d;
    let lateral = d * s.pointing_error.rms_unobstructed_rad;
    assert!(lateral > s.position_error.rms_unobstructed_m, "{lateral} m vs {:?}", s.position_error);
}

#[test]
fn experiment_1_head_stays_outside_the_task_limit_sphere() {
    let (record, _) = experiment_1();
    // The shoulder of the LWR4 (joint 2) is fixed at (0, 0, 0.3105).
    let shoulder = nalgebra::Vector3::new(0.0, 0.0, 0.3105);
    for r in &record.rows {
        assert!((r.head_true - shoulder).norm() > 1.0, "head inside S at t = {}", r.diag.t);
        if let Some(head_used) = r.diag.head_used {
            // The projection p̄_s lies on the sphere.
            assert!(((head_used - shoulder).norm() - 1.0).abs() < 1e-6, "t = {}", r.diag.t);
        }
    }
}

#[test]
fn experiment_1_reaction_peaks_at_each_hand_approach_and_the_task_resumes() {
    let (record, _) = experiment_1();
    let quiet = max_of(window(record, 8.0, 16.5).map(|r| r.diag.ee_reaction));
    assert!(quiet < 1e-3, "reaction without a hand: {quiet}");
    for (t0, t1) in [(17.0, 21.0), (25.0, 29.0), (33.0, 37.0)] {
        let peak = max_of(window(record, t0, t1).map(|r| r.diag.ee_reaction));
        let err = max_of(window(record, t0, t1).map(|r| r.diag.position_error.norm()));
        assert!(peak > 0.2, "approach at {t0} s: peak reaction {peak} m/s");
        assert!(err > 0.02, "approach at {t0} s: the error grows ({err} m)");
        // The task resumes: the error falls back (the gains' time constant is ≈ 2 s).
        let after =
            max_of(window(record, t1 + 3.0, t1 + 3.9).map(|r| r.diag.position_error.norm()));
        assert!(after < 0.02, "after the approach at {t0} s: error {after} m");
    }
}

#[test]
fn experiment_1_obstacle_scales_only_the_influenced_joints_and_the_ee_follows() {
    let (record, _) = experiment_1();
    let scale =
        |j: usize| window(record, 43.0, 51.0).map(move |r| r.diag.scale[j]).fold(1.0, f64::min);
    let (s1, s2, s3) = (scale(0), scale(1), scale(2));
    assert!(s1 < 0.7 && s2 < 0.7 && s3 < 0.9, "joints 1-3 scaled to {s1}, {s2}, {s3}");
    eprintln!("experiment 1 scales: {:?}", (0..7).map(scale).collect::<Vec<_>>());
    // The wrist: joints 6 and 7 do not move the arm's control points toward the obstacle and
    // are never scaled. Joint 5 turns the forearm about its axis, and the forearm's control
    // points sit on the kinked link's capsule axis, off that joint axis (docs/robot-description.md),
    // so it has a small influence the paper's on-axis points did not (0.83 measured, where the
    // shoulder and elbow go down to 0.12-0.22).
    for j in 5..7 {
        assert_eq!(scale(j), 1.0, "joint {} must not be scaled", j + 1);
    }
    let s5 = scale(4);
    assert!(s5 > 0.7 && s5 > 2.0 * s3, "joint 5 scaled to {s5} (joint 3: {s3})");
    // Before and after, nothing is scaled.
    let other = window(record, 38.0, 43.0).chain(window(record, 52.0, 75.0));
    assert!(other.flat_map(|r| r.diag.scale[..7].to_vec()).all(|s| s == 1.0));
    // Thanks to redundancy the EE still follows accurately.
    let err = max_of(window(record, 46.0, 51.0).map(|r| r.diag.position_error.norm()));
    assert!(err < 0.005, "EE error with the box near the upper arm: {err} m");
}

/// Depth clearance vs ground truth: never more than the truth plus the sensor's margin when the
/// nearest point is visible (truth: the control point's ball against the scene at the frame's
/// capture time). Margin: 3σ of the Kinect noise at the scene's range (σ = 1.4e-3 z², z ≤ 2 m),
/// one pixel's footprint (the engine samples pixel centres), 1 cm for disparity quantisation,
/// and the self-removal padding (0.03 m): obstacle pixels inside the robot's padded silhouette
/// are removed with the robot, so a hand next to the tool is seen up to that much farther.
#[test]
fn depth_clearance_is_conservative_when_visible() {
    let (record, _) = experiment_1();
    let (mut checked, mut worst) = (0usize, f64::NEG_INFINITY);
    for r in &record.rows {
        for i in 0..record.control_points.len() {
            let (d, truth) = (r.diag.d_min[i], r.cp_truth[i]);
            if !(r.cp_visible[i] && truth < record.rho && d.is_finite()) {
                continue;
            }
            let z = 2.0; // the scene is 1.2–2.0 m from the camera
            let margin = 3.0 * 1.4e-3 * z * z + z / 525.0 + 0.01 + 0.03;
            checked += 1;
            worst = worst.max(d - truth);
            assert!(d <= truth + margin, "t = {} point {i}: depth {d} vs truth {truth}", r.diag.t);
        }
    }
    eprintln!("depth vs truth: {checked} visible cases, worst excess {worst:.4} m");
    assert!(checked > 100, "only {checked} visible cases");
}

/// Reaction peaks and error growth while a hand comes close in `[t0, t1)`, and the task's
/// recovery within `recover` s after it: (peak reaction, largest error, error after).
fn approach(record: &Record, t0: f64, t1: f64, recover: f64) -> (f64, f64, f64) {
    let peak = max_of(window(record, t0, t1).map(|r| r.diag.ee_reaction));
    let err = max_of(window(record, t0, t1).map(|r| r.diag.position_error.norm()));
    let after = max_of(
        window(record, t1 + recover, t1 + recover + 0.9).map(|r| r.diag.position_error.norm()),
    );
    (peak, err, after)
}

/// Stop at `t0` for `[t0, t1)`: the mode is stop, the target frozen, the EE regulates to it
/// and rests.
fn assert_stop_holds(record: &Record, t0: f64, t1: f64) {
    let stop: Vec<_> = window(record, t0 + 0.1, t1).collect();
    assert!(stop.iter().all(|r| r.diag.mode == Mode::Stop), "stop at {t0}");
    let held = stop[0].diag.target;
    assert!(
        stop.iter().all(|r| (r.diag.target - held).norm() < 1e-12),
        "target moved in stop at {t0}"
    );
    let last = stop.last().unwrap();
    assert!(
        last.diag.position_error.norm() < 0.002,
        "error at the end of stop at {t0}: {}",
        last.diag.position_error.norm()
    );
    assert!(
        // (The redundant arm's self-motion dies out more slowly than the EE error: 0.011
        // rad/s on joint 5 at the end of the 10 s stop at 95 s, measured.)
        last.diag.qd[..7].iter().all(|v| v.abs() < 0.02),
        "joints still moving at the end of stop at {t0}: {:?}",
        &last.diag.qd[..7]
    );
}

/// Experiment 2 in full, phase by phase as its description says.
#[test]
fn experiment_2_keeps_every_phase_of_its_script() {
    let (record, s) = simulate("experiment-2", None, None);
    eprintln!("experiment 2 summary: {}", serde_json::to_string(&s).unwrap());
    assert_eq!(record.rows.len(), 36_000);
    let v = s.bound_violations;
    assert_eq!((v.position, v.velocity, v.acceleration), (0, 0, 0));
    // The robot is fed what the port's guard let out: the controller's own commands kept
    // every bound when the guard never had to brake.
    assert_eq!(s.guard_interventions, 0);
    assert!(s.min_clearance_m.human.unwrap() > 0.0, "{:?}", s.min_clearance_m);
    // Follow with the hand intrusion at 9.2-11.4 s.
    // (From the first head sample on: the very first cycle, before any, is a monitored stop.)
    let other = window(&record, 0.1, 17.0).find(|r| r.diag.mode != Mode::Follow);
    assert!(
        other.is_none(),
        "not follow at {:?}",
        other.map(|r| (r.diag.t, r.diag.mode, r.diag.status))
    );
    let (peak, err, after) = approach(&record, 9.2, 11.4, 3.0);
    eprintln!("intrusion at 9.2 s: peak {peak:.3} m/s, error {err:.4} m, after {after:.4} m");
    // The error falls back with the gains' time constant (≈ 2 s: e^-1.5 ≈ 0.22 of its peak
    // after 3 s; measured 0.122 → 0.030 m, the head moving again from 12.5 s on).
    assert!(peak > 0.1 && after < 0.35 * err, "intrusion at 9.2 s: {peak} {err} {after}");
    // Stop at 17 s for 6 s.
    assert_stop_holds(&record, 17.0, 23.0);
    // Circle (24-59 s, operator still): the target turns around the follow target at radius r
    // and the EE follows it around, lagging (time constant ≈ 2 s) on a slightly smaller circle.
    // (The hand intrudes at 40-43.4 s; the EE needs a few seconds to rejoin the circle.)
    let centre = window(&record, 23.5, 23.9).last().unwrap().diag.target;
    let (t0, t1) = (28.0, 39.5);
    let rows: Vec<_> = window(&record, t0, t1).filter(|r| r.diag.mode == Mode::Circle).collect();
    assert!(rows.len() > 2000);
    for r in &rows {
        assert!(
            ((r.diag.target - centre).norm() - 0.2).abs() < 0.01,
            "target off the circle at {}",
            r.diag.t
        );
        let radius = (r.diag.ee_position - centre).norm();
        assert!((0.12..0.24).contains(&radius), "EE at {radius} m from the centre at {}", r.diag.t);
        assert!(
            r.diag.position_error.norm() < 0.12,
            "circle error {} at {}",
            r.diag.position_error.norm(),
            r.diag.t
        );
    }
    // The EE goes around: its direction from the centre sweeps at least 90 % of the angle the
    // target sweeps in the window (a 30 s period).
    let a = (rows[0].diag.ee_position - centre).normalize();
    let mut swept: f64 = 0.0;
    let mut prev = a;
    for r in &rows {
        let d = (r.diag.ee_position - centre).normalize();
        swept += prev.angle(&d);
        prev = d;
    }
    let target_sweep = 2.0 * std::f64::consts::PI * (t1 - t0) / 30.0;
    assert!(swept > 0.9 * target_sweep, "swept {swept} rad of {target_sweep}");
    // The circle until the stop at 95 s, also while the operator walks around (59-87 s).
    assert!(window(&record, 24.1, 95.0).all(|r| r.diag.mode == Mode::Circle));
    // He walks from y = 0 to +0.35 m (67 s), to −0.25 m (77 s) and back (87 s) looking at
    // nearly the same point, so the circle stays where he looks (its sideways sweep measured
    // 0.37 m walking, 0.40 m still: the diameter); the EE keeps following it.
    let walk_err = max_of(window(&record, 62.0, 95.0).map(|r| r.diag.position_error.norm()));
    eprintln!("largest circle error while walking {walk_err:.4} m");
    assert!(walk_err < 0.12, "circle error while walking: {walk_err} m");
    // Stop at 95 s, follow at 105 s.
    assert_stop_holds(&record, 95.0, 105.0);
    assert!(window(&record, 105.1, 180.0).all(|r| r.diag.mode == Mode::Follow));
    // Repeated intrusions (112, 122, 132 s): each makes the EE react, the task resumes.
    for (t0, t1) in [(112.0, 115.4), (122.0, 125.4), (132.0, 135.4)] {
        let (peak, err, after) = approach(&record, t0, t1, 3.0);
        eprintln!("intrusion at {t0} s: peak {peak:.3} m/s, error {err:.4} m, after {after:.4} m");
        assert!(peak > 0.1, "intrusion at {t0} s: peak reaction {peak} m/s");
        // Falls back with the gains' time constant, as at 9.2 s.
        assert!(after < 0.35 * err, "after the intrusion at {t0} s: error {err} → {after} m");
    }
    // Two at once at 140 s: the tool tip and a forearm point react in the same cycles.
    let both = window(&record, 140.0, 144.0)
        .filter(|r| r.diag.risk[8] > 0.0 && r.diag.risk[4..8].iter().any(|&f| f > 0.0))
        .count();
    eprintln!("two hands: {both} cycles with tool and forearm reacting together");
    assert!(both > 10, "two hands at 140 s: {both} cycles");
    // Still from 150 s to the end: the error settles.
    let settled = max_of(window(&record, 170.0, 180.0).map(|r| r.diag.position_error.norm()));
    eprintln!("experiment 2 settled error {settled:.5} m");
    assert!(settled < 0.002, "settled error {settled} m");
}

#[test]
fn runs_are_deterministic_for_a_seed() {
    let a = simulate("experiment-1", Some(2.0), Some(7)).0;
    let b = simulate("experiment-1", Some(2.0), Some(7)).0;
    let c = simulate("experiment-1", Some(2.0), Some(8)).0;
    let key = |r: &Record| {
        r.rows.iter().map(|x| (x.diag.q, x.diag.d_min, x.diag.head_raw)).collect::<Vec<_>>()
    };
    assert_eq!(format!("{:?}", key(&a)), format!("{:?}", key(&b)));
    assert_ne!(format!("{:?}", key(&a)), format!("{:?}", key(&c)));
}

#[test]
fn faults_are_survived_with_the_documented_reactions() {
    let (record, s) = simulate("faults", None, None);
    eprintln!("faults: {}", serde_json::to_string(&s).unwrap());
    let v = s.bound_violations;
    assert_eq!((v.position, v.velocity, v.acceleration), (0, 0, 0));
    // The robot is fed what the port's guard let out: the controller's own commands kept
    // every bound when the guard never had to brake.
    assert_eq!(s.guard_interventions, 0);
    // Any of the bits of `bits` in some cycle of the window (`contains` would need them all).
    let any = |t0: f64, t1: f64, bits: StepStatus| {
        window(&record, t0, t1).any(|r| r.diag.status.bits() & bits.bits() != 0)
    };
    // Tracker dropout 5-7.5 s: holding, then lost (grace 1 s) → stop.
    assert!(any(5.05, 6.0, StepStatus::HEAD_HOLDING));
    assert!(any(6.2, 7.5, StepStatus::HEAD_LOST));
    assert!(window(&record, 6.3, 7.5).all(|r| r.diag.mode == Mode::Stop));
    assert!(window(&record, 9.0, 9.9).all(|r| r.diag.mode == Mode::Follow));
    // NaN poses 10-10.5 s: rejected (the last valid pose is held), never used.
    assert!(
        window(&record, 9.0, 12.0)
            .all(|r| r.diag.head_raw.is_some_and(|(p, _)| p.iter().all(|x| x.is_finite())))
    );
    // Frozen camera 14-15 s: stale depth → monitored stop; wrong-size frames 18-18.5 s: rejected.
    assert!(any(14.2, 15.1, StepStatus::DEPTH_STALE));
    assert!(any(18.05, 18.6, StepStatus::DEPTH_REJECTED));
    assert!(!any(1.0, 4.9, StepStatus::DEPTH_STALE | StepStatus::HEAD_HOLDING));
    // The monitored stop is a stop: from the first stale cycle the arm brakes at its
    // acceleration bounds and is at rest once the slowest joint could have stopped.
    let stale = window(&record, 14.0, 15.1)
        .find(|r| r.diag.status.contains(StepStatus::DEPTH_STALE))
        .expect("the frozen camera is detected");
    let lwr4 = tandem_model::RobotModel::builtin("lwr4").unwrap();
    let brake = (0..7)
        .map(|j| stale.diag.qd[j].abs() / lwr4.joints[j].limits.acceleration)
        .fold(0.0, f64::max);
    let rest_from = stale.diag.t + brake + 0.02;
    assert!(rest_from < 14.9, "braking takes until {rest_from} s");
    for r in window(&record, rest_from, 15.0) {
        assert!(
            r.diag.qd[..7].iter().all(|v| v.abs() < 1e-3),
            "moving at {} s: {:?}",
            r.diag.t,
            r.diag.qd
        );
    }
    // And the run continues: after the last fault, depth is fresh again, the head is tracked
    // and the robot follows the operator (it moves).
    let faulty = StepStatus::DEPTH_STALE
        | StepStatus::DEPTH_REJECTED
        | StepStatus::HEAD_LOST
        | StepStatus::HEAD_HOLDING;
    assert!(!any(20.0, 28.0, faulty));
    assert!(window(&record, 20.0, 28.0).all(|r| r.diag.mode == Mode::Follow));
    // The operator steps 0.2 m back between 20 and 24 s: the tool goes with the target.
    let at = |t: f64| window(&record, t, t + 0.01).next().unwrap().diag;
    let (before, after) = (at(20.0), at(27.9));
    let moved = (after.ee_position - before.ee_position).norm();
    let target_moved = (after.target - before.target).norm();
    assert!(
        moved > 0.8 * target_moved && target_moved > 0.1,
        "tool {moved} m, target {target_moved} m"
    );
    assert!(after.position_error.norm() < 0.02, "error {} m", after.position_error.norm());
}

fn run_edge_case(name: &str) -> Record {
    let (record, s) = simulate(name, None, None);
    eprintln!("{name}: {}", serde_json::to_string(&s).unwrap());
    let v = s.bound_violations;
    assert_eq!((v.position, v.velocity, v.acceleration), (0, 0, 0), "{name}");
    assert_eq!(s.guard_interventions, 0, "{name}: the port's guard braked");
    record
}

#[test]
fn walk_out_of_range_holds_then_stops_then_follows_again() {
    let record = run_edge_case("walk-out-of-range");
    // Beyond 2.5 m from ~8 s: holding (target kept) for the grace period, then lost → stop.
    let holding: Vec<_> =
        window(&record, 6.0, 16.0).filter(|r| r.diag.head_status == HeadStatus::Holding).collect();
    assert!(!holding.is_empty(), "never holding");
    assert!(holding.iter().all(|r| (r.diag.target - holding[0].diag.target).norm() < 1e-9));
    let lost = window(&record, 6.0, 16.0).find(|r| r.diag.head_status == HeadStatus::Lost).unwrap();
    assert!(lost.diag.t > holding[0].diag.t, "lost before holding");
    assert!(window(&record, lost.diag.t + 0.05, 16.0).all(|r| r.diag.mode == Mode::Stop));
    // Back within range by 20 s: tracked and following again.
    assert!(window(&record, 21.0, 30.0).all(|r| r.diag.mode == Mode::Follow));
    assert!(window(&record, 21.0, 30.0).all(|r| r.diag.head_status == HeadStatus::Tracking));
}

#[test]
fn look_away_keeps_the_target_then_follows_again() {
    let record = run_edge_case("look-away");
    // The line of sight misses the sphere: the target is held while looking away.
    let held: Vec<_> = window(&record, 9.0, 16.0).map(|r| r.diag.target).collect();
    assert!(held.iter().all(|t| (t - held[0]).norm() < 1e-9));
    // Looking back (16-18 s) resumes following: the target moves again and the EE reaches it.
    let back = window(&record, 18.0, 26.0).map(|r| (r.diag.target - held[0]).norm());
    assert!(max_of(back) > 0.01, "the target did not move after looking back");
    assert!(window(&record, 9.0, 26.0).all(|r| r.diag.mode == Mode::Follow));
    let end = record.rows.last().unwrap().diag.position_error.norm();
    let trend: Vec<_> = [18.0, 20.0, 22.0, 24.0, 25.9]
        .iter()
        .map(|&t| window(&record, t, t + 0.1).next().map(|r| r.diag.position_error.norm()))
        .collect();
    // The error falls with the gains' time constant (≈ 2 s): 0.61, 0.23, 0.09, 0.035, 0.014 m
    // at 18, 20, 22, 24, 26 s measured; the scenario ends before it is below 1 cm.
    let trend: Vec<f64> = trend.into_iter().map(|e| e.unwrap()).collect();
    assert!(trend.windows(2).all(|w| w[1] < 0.6 * w[0]), "not converging: {trend:?}");
    assert!(end < 0.02, "error at the end {end} m ({trend:?})");
}

#[test]
fn two_hands_make_several_control_points_react_at_once() {
    let record = run_edge_case("two-hands");
    // The right hand near the tool tip (point 8), the left beside the forearm (points 4-7):
    // both react (risk > 0) in the same cycles.
    let both = window(&record, 8.0, 14.5)
        .filter(|r| r.diag.risk[8] > 0.0 && r.diag.risk[4..8].iter().any(|&f| f > 0.0))
        .count();
    eprintln!("two-hands: {both} cycles with tool and forearm reacting together");
    assert!(both > 10, "{both} cycles");
    // Before and after, nothing reacts.
    let loud = |t0, t1| {
        window(&record, t0, t1)
            .find(|r| r.diag.risk[..9].iter().any(|&f| f != 0.0))
            .map(|r| (r.diag.t, r.diag.risk[..9].to_vec()))
    };
    for (t0, t1) in [(2.0, 8.0), (18.0, 22.0)] {
        let worst: Vec<f64> = (0..9)
            .map(|i| window(&record, t0, t1).map(|r| r.diag.risk[i]).fold(0.0, f64::max))
            .collect();
        let n =
            window(&record, t0, t1).filter(|r| r.diag.risk[..9].iter().any(|&f| f != 0.0)).count();
        eprintln!("two-hands {t0}-{t1} s: {n} cycles reacting, worst risk per point {worst:?}");
    }
    // Before the hands arrive only the forearm's wrist-side point (7) reacts, weakly, to the
    // left hand on its way (its housing radius puts it within ρ first; f ≤ 0.041 measured);
    // after they leave, nothing reacts.
    let weak = window(&record, 2.0, 8.0).all(|r| {
        r.diag.risk[..9].iter().enumerate().all(|(i, &f)| f == 0.0 || (i == 7 && f < 0.05))
    });
    let after = loud(18.0, 22.0);
    assert!(weak && after.is_none(), "reacting before {:?} / after {after:?}", loud(2.0, 8.0));
}

#[test]
fn boxed_in_scales_the_influenced_joints_without_contact() {
    let record = run_edge_case("boxed-in");
    // The influenced joints are scaled down hard, yet nothing is violated (above) or touched.
    let min_scale =
        window(&record, 8.0, 24.0).flat_map(|r| r.diag.scale[..4].to_vec()).fold(1.0, f64::min);
    assert!(min_scale < 0.5, "{min_scale}");
    let clearance = record.rows.iter().map(|r| r.gt_obstacles).fold(f64::INFINITY, f64::min);
    eprintln!("boxed-in: min scale {min_scale:.3}, min obstacle clearance {clearance:.4} m");
    assert!(clearance > 0.0, "touched a box: {clearance} m");
}
