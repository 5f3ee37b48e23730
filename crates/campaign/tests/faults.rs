//! The fault verdicts of the campaign (`metrics::fault_outcomes`) on the shipped `faults`
//! scenario, against the controller's documented reaction rules (docs/controller.md,
//! "Degraded inputs"), and on the same record with the reactions taken out.

use tandem_campaign::campaign::evaluate;
use tandem_campaign::metrics::{REST_RAD_S, braking_time, fault_outcomes};
use tandem_control::StepStatus;
use tandem_sim::scenario::FaultKind;
use tandem_sim::{Scenario, World};

#[test]
fn fault_verdicts_follow_the_documented_reactions_and_catch_a_missing_one() {
    let scenario = Scenario::resolve("faults").unwrap();
    let e = evaluate(&scenario, 0.01).unwrap();
    let p = &scenario.controller;
    let period = e.record.period;
    let kinds: Vec<&str> = e.faults.iter().map(|f| f.kind.as_str()).collect();
    assert_eq!(kinds, ["tracker_dropout", "nan_pose", "frozen_camera", "wrong_size_frame"]);
    // The shipped run: every fault judged, reacted to in time, none late.
    for f in &e.faults {
        let r = f.reaction_s.unwrap_or_else(|| panic!("no reaction: {f:?}"));
        assert!(f.judged && !f.late && r > 0.0 && r <= f.reaction_limit_s, "{f:?}");
    }
    let [dropout, nan, frozen, wrong] = &e.faults[..] else { unreachable!() };
    // The dropout: holding within head_max_age, lost head_grace later (and the mode stop).
    assert!(dropout.reaction_s.unwrap() <= p.head_max_age + 2.0 * period, "{dropout:?}");
    let grace = dropout.safe_s.unwrap() - dropout.reaction_s.unwrap();
    assert!((grace - p.head_grace).abs() <= 2.0 * period, "{dropout:?}");
    // Both head faults: lost once the newest valid pose (from before the fault) is
    // head_max_age + head_grace old.
    for f in [dropout, nan] {
        assert!((f.safe_limit_s - (p.head_max_age + p.head_grace + 2.0 * period)).abs() < 1e-12);
    }
    // 0.5 s of NaN poses is shorter than the grace: held, never lost, and not late for it.
    assert_eq!(nan.safe_s, None);
    // The camera faults: the monitored stop at rest, within the longest braking.
    let braking = braking_time(&World::new(&scenario).unwrap().model);
    for f in [frozen, wrong] {
        let (r, s) = (f.reaction_s.unwrap(), f.safe_s.unwrap());
        assert!(s >= r && s <= r + braking + 5.0 * period, "{f:?}");
    }

    // The same record without any status bit: no reaction, every fault late.
    let mut silent = e.record.clone();
    for row in &mut silent.rows {
        row.diag.status = StepStatus::empty();
    }
    for f in fault_outcomes(&scenario, &silent, braking) {
        assert!(f.judged && f.late && f.reaction_s.is_none(), "{f:?}");
    }
    // With the bits but the arm never at rest: the frozen camera (1 s) never reaches its safe
    // state (late); the wrong-size frames (0.5 s) end before their safe state is due (0.79 s),
    // so only their reaction is judged; the head faults do not depend on the arm's speed.
    let mut moving = e.record.clone();
    for row in &mut moving.rows {
        row.diag.qd[0] = 2.0 * REST_RAD_S;
    }
    let late: Vec<bool> =
        fault_outcomes(&scenario, &moving, braking).iter().map(|f| f.late).collect();
    assert_eq!(late, [false, false, true, false]);
    assert!(wrong.end_s - wrong.start_s < wrong.safe_limit_s);
    // A fault shorter than its reaction bound is not judged, so not late without reaction.
    let mut short = scenario.clone();
    for f in &mut short.fault {
        f.end_s = f.start_s + 0.01;
    }
    for f in fault_outcomes(&short, &silent, braking) {
        assert!(!f.judged && !f.late, "{f:?}");
    }
}

/// NaN poses that start under a tracker dropout are never delivered (the tracker sends
/// nothing): the controller holds by the dropout's rule, later than a NaN pose's own bound,
/// and the verdict judges the NaN poses by that rule. (Found by the 1000-episode campaign,
/// which drew overlapping head faults: two NaN-pose windows judged late by their own bound.)
#[test]
fn nan_poses_under_a_dropout_are_judged_by_the_dropout() {
    let mut scenario = Scenario::resolve("faults").unwrap();
    let p = scenario.controller.clone();
    let (i, j) = (0, 1);
    assert_eq!(
        (scenario.fault[i].kind, scenario.fault[j].kind),
        (FaultKind::TrackerDropout, FaultKind::NanPose)
    );
    let nan_start = scenario.fault[j].start_s;
    scenario.fault[i].start_s = nan_start - 0.02;
    scenario.fault[i].end_s = nan_start + 1.0;
    let e = evaluate(&scenario, 0.01).unwrap();
    let period = e.record.period;
    let nan = &e.faults[j];
    let own = 1.0 / scenario.tracker.rate_hz + scenario.tracker.latency_s + 2.0 * period;
    let reaction = nan.reaction_s.unwrap();
    assert!(reaction > own, "held only by the dropout's rule: {nan:?}");
    let bound = p.head_max_age - 0.02 + 2.0 * period;
    assert!((nan.reaction_limit_s - bound).abs() < 1e-9, "{nan:?}");
    assert!(nan.judged && !nan.late, "{nan:?}");
    assert!(e.faults.iter().all(|f| !f.late), "{:?}", e.faults);
}
