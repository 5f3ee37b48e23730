//! Property test of the controller step behind the port's command guard (docs/controller.md,
//! "The guard at the port"): arbitrary input sequences — NaN/∞ anywhere, stamps out of order,
//! equal or in the future, states jumping, modes switched every cycle, parameters changed
//! mid-run — give commands that are all finite and within the bounds relative to the previous
//! command; once the inputs are valid again the controller tracks again within a bounded time.

mod common;

use common::*;
use nalgebra::Vector3;
use proptest::prelude::*;
use tandem_control::{
    CommandStream, Controller, ControllerParams, DepthInput, HeadStatus, Mode, StepInput,
    StepStatus,
};
use tandem_model::RobotModel;

const Q0: [f64; 7] = [0.2, 0.6, -0.1, -1.2, 0.1, 0.8, 0.0];

#[derive(Debug, Clone)]
enum State {
    /// The commanded state, as a position-controlled port gives it.
    Commanded,
    NanPosition(usize),
    InfVelocity(usize),
    /// A measurement far from the command (a port that steps from measurements).
    Jump(f64),
}

#[derive(Debug, Clone)]
enum Head {
    Fresh,
    None,
    Nan,
    Future(f64),
    Old(f64),
    Repeat,
}

#[derive(Debug, Clone)]
enum Depth {
    Fresh,
    None,
    Stale,
    Future,
    NanStamp,
}

#[derive(Debug, Clone)]
enum Operator {
    Nothing,
    Mode(u8),
    ThetaD(f64),
    Params { v_max: f64, k_p: f64 },
    BadParams,
}

#[derive(Debug, Clone)]
struct Cycle {
    state: State,
    head: Head,
    depth: Depth,
    operator: Operator,
    nan_time: bool,
}

fn cycle() -> impl Strategy<Value = Cycle> {
    let state = prop_oneof![
        6 => Just(State::Commanded),
        1 => (0usize..7).prop_map(State::NanPosition),
        1 => (0usize..7).prop_map(State::InfVelocity),
        1 => (-1.0f64..1.0).prop_map(State::Jump),
    ];
    let head = prop_oneof![
        4 => Just(Head::Fresh),
        1 => Just(Head::None),
        1 => Just(Head::Nan),
        1 => (0.01f64..100.0).prop_map(Head::Future),
        1 => (0.0f64..2.0).prop_map(Head::Old),
        1 => Just(Head::Repeat),
    ];
    let depth = prop_oneof![
        4 => Just(Depth::Fresh),
        1 => Just(Depth::None),
        1 => Just(Depth::Stale),
        1 => Just(Depth::Future),
        1 => Just(Depth::NanStamp),
    ];
    let operator = prop_oneof![
        6 => Just(Operator::Nothing),
        2 => (0u8..3).prop_map(Operator::Mode),
        1 => (-10.0f64..200.0).prop_map(Operator::ThetaD),
        1 => (0.05f64..1.0, 0.5f64..10.0).prop_map(|(v_max, k_p)| Operator::Params { v_max, k_p }),
        1 => Just(Operator::BadParams),
    ];
    (state, head, depth, operator, prop::bool::weighted(0.05)).prop_map(
        |(state, head, depth, operator, nan_time)| Cycle { state, head, depth, operator, nan_time },
    )
}

/// The bounds check of a command stream, independent of the guard's code.
struct Checker {
    limits: Vec<(f64, f64, f64, f64)>,
    period: f64,
    prev: Vec<f64>,
    prev_step: Vec<f64>,
}

impl Checker {
    fn check(&mut self, k: usize, q: &[f64]) -> Result<(), TestCaseError> {
        for (j, &(lo, hi, v, a)) in self.limits.iter().enumerate() {
            let step = q[j] - self.prev[j];
            prop_assert!(q[j].is_finite(), "cycle {k} joint {j}: {}", q[j]);
            prop_assert!(
                q[j] >= lo - 1e-9 && q[j] <= hi + 1e-9,
                "cycle {k} joint {j}: position {}",
                q[j]
            );
            prop_assert!(
                step.abs() <= v * self.period * (1.0 + 1e-9) + 1e-12,
                "cycle {k} joint {j}: velocity {}",
                step / self.period
            );
            let second = step - self.prev_step[j];
            prop_assert!(
                second.abs() <= a * self.period * self.period * (1.0 + 1e-9) + 1e-12,
                "cycle {k} joint {j}: acceleration {}",
                second / (self.period * self.period)
            );
            self.prev_step[j] = step;
            self.prev[j] = q[j];
        }
        Ok(())
    }
}

/// Misbehaving inputs for `cycles`, then 4 s of valid ones: every command the port sends stays
/// within the bounds, and tracking resumes (`closes`: the tool also closes half its error, or
/// what one second at the speed limit closes).
fn misbehave_then_recover(cycles: &[Cycle], closes: bool) -> Result<(), TestCaseError> {
    let model = RobotModel::builtin("lwr4").unwrap();
    let camera = workspace_camera();
    let frame = frame_of(&camera, &[]);
    let frames = [&frame];
    let params = ControllerParams::default();
    let period = params.period;
    let mut ctl =
        Controller::new(model.clone(), params.clone(), depth_perception(&camera)).unwrap();
    ctl.set_mode(Mode::Follow, 0.0);
    let mut port = CommandStream::new(ctl.joint_limits(), period).unwrap();
    port.sync(&Q0, &[0.0; 7]).unwrap();
    let mut checker = Checker {
        limits: model
            .joints
            .iter()
            .map(|j| (j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.acceleration))
            .collect(),
        period,
        prev: Q0.to_vec(),
        prev_step: vec![0.0; 7],
    };
    let operator_head = |t: f64| {
        head(t, Vector3::new(1.6, 0.1, 1.1), looking_along(&Vector3::new(-1.0, 0.0, -0.2)))
    };
    let mut last_head = operator_head(0.0);
    let mut speed_limit = params.v_max;
    let mut t = 0.0;
    for (k, c) in cycles.iter().enumerate() {
        t += period;
        match c.operator {
            Operator::Nothing => {}
            Operator::Mode(m) => {
                ctl.set_mode([Mode::Follow, Mode::Circle, Mode::Stop][m as usize], t)
            }
            Operator::ThetaD(d) => {
                let _ = ctl.set_theta_d(d);
            }
            Operator::Params { v_max, k_p } => {
                ctl.set_params(ControllerParams { v_max, k_p, ..params.clone() }).unwrap();
                speed_limit = v_max;
            }
            Operator::BadParams => {
                let bad = ControllerParams { rho: f64::NAN, ..params.clone() };
                prop_assert!(ctl.set_params(bad).is_err());
            }
        }
        let (cq, cqd) = port.state();
        let (mut q, mut qd) = (cq.to_vec(), cqd.to_vec());
        match c.state {
            State::Commanded => {}
            State::NanPosition(j) => q[j] = f64::NAN,
            State::InfVelocity(j) => qd[j] = f64::INFINITY,
            State::Jump(d) => q.iter_mut().for_each(|x| *x += d),
        }
        let h = match c.head {
            Head::Fresh => {
                last_head = operator_head(t);
                Some(last_head)
            }
            Head::None => None,
            Head::Nan => {
                let mut h = operator_head(t);
                h.position.x = f64::NAN;
                Some(h)
            }
            Head::Future(dt) => Some(operator_head(t + dt)),
            Head::Old(dt) => Some(operator_head(t - dt)),
            Head::Repeat => Some(last_head),
        };
        let depth = match c.depth {
            Depth::Fresh => Some(DepthInput { frames: &frames, stamp: t }),
            Depth::None => None,
            Depth::Stale => Some(DepthInput { frames: &frames, stamp: t - 1.0 }),
            Depth::Future => Some(DepthInput { frames: &frames, stamp: t + 5.0 }),
            Depth::NanStamp => Some(DepthInput { frames: &frames, stamp: f64::NAN }),
        };
        let time = if c.nan_time { f64::NAN } else { t };
        let out =
            ctl.step(&StepInput { t: time, q: &q, qd: &qd, head: h.as_ref(), depth }).ok().copied();
        let (sent, _) = port.send(out.as_ref()).unwrap();
        checker.check(k, sent.q())?;
    }
    // Valid inputs again: fresh head and depth, the commanded state, follow mode.
    ctl.set_mode(Mode::Follow, t);
    let resumed_at = t;
    let mut interventions_at_2s = None;
    let mut error_at_resume = None;
    for k in 0..800 {
        t += period;
        let h = operator_head(t);
        let (cq, cqd) = port.state();
        let (q, qd) = (cq.to_vec(), cqd.to_vec());
        let out = *ctl
            .step(&StepInput {
                t,
                q: &q,
                qd: &qd,
                head: Some(&h),
                depth: Some(DepthInput { frames: &frames, stamp: t }),
            })
            .unwrap();
        let (sent, _) = port.send(Some(&out)).unwrap();
        checker.check(cycles.len() + k, sent.q())?;
        let d = ctl.diagnostics();
        if error_at_resume.is_none() && d.head_status == HeadStatus::Tracking {
            error_at_resume = Some(d.position_error.norm());
        }
        if t - resumed_at >= 2.0 && interventions_at_2s.is_none() {
            interventions_at_2s = Some(port.stats().interventions);
            // Within 2 s the controller tracks the head with clean inputs.
            prop_assert_eq!(d.head_status, HeadStatus::Tracking);
            prop_assert_eq!(d.mode, Mode::Follow);
            prop_assert!(!d.status.contains(StepStatus::BAD_ROBOT_STATE));
            prop_assert!(!d.status.contains(StepStatus::DEPTH_STALE));
        }
    }
    // No guard intervention once the inputs are valid (the controller's own commands pass),
    // and the tool approaches its target; with `closes`, within 4 s at least half the error
    // it had when tracking resumed is gone, or it is within 5 mm (a controller that only
    // braked or held would keep the error).
    prop_assert_eq!(port.stats().interventions, interventions_at_2s.unwrap());
    let d = ctl.diagnostics();
    let (now, then) = (d.position_error.norm(), error_at_resume.unwrap());
    // Half the error, or what 1 s at the operator's last speed limit closes.
    let allowed = if closes { then - (0.5 * then).min(speed_limit) + 0.005 } else { then + 1e-3 };
    prop_assert!(
        now <= allowed,
        "error {} at the end, {} when tracking resumed",
        d.position_error.norm(),
        error_at_resume.unwrap()
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn every_command_stays_within_the_bounds_and_tracking_recovers(
        cycles in prop::collection::vec(cycle(), 50..400),
    ) {
        misbehave_then_recover(&cycles, false)?;
    }

    /// After misbehaving inputs the tool closes on its target again. This found that the SNS
    /// primary level could cycle to its iteration cap every cycle (`Degenerate`, the arm
    /// braking and holding 1.3 m from its target while tracking) when the task acceleration
    /// dwarfed the Jacobian; fixed in the solver (docs/sns.md, "Tolerances": the scale
    /// column), the problem kept in crates/sns/tests/cases.rs.
    #[test]
    fn after_misbehaving_inputs_the_tool_closes_on_its_target(
        cycles in prop::collection::vec(cycle(), 50..400),
    ) {
        misbehave_then_recover(&cycles, true)?;
    }
}
