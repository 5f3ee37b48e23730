//! Property tests of the command guard (docs/controller.md "The guard at the port", (G1)–(G4)):
//! whatever is proposed, every command that leaves is finite and within the bounds relative to the
//! previous one; and a stream the controller's own box allows (`docs/equations.md` (24), C2,
//! integrated as the step does) is never touched.

use proptest::prelude::*;
use tandem_sns::{CommandGuard, JointBounds, Verdict, acceleration_box, braking_distance};

#[derive(Debug, Clone)]
enum Proposal {
    /// The last step changed by `g · A·T²`, plus `f` hundredths of `V·T`.
    Near(f64, f64),
    /// Anywhere in `[-10, 10]` rad.
    Jump(f64),
    Nan,
    Infinite,
    Missing,
}

fn proposal() -> impl Strategy<Value = Proposal> {
    prop_oneof![
        4 => (-1.2f64..1.2, -1.5f64..1.5).prop_map(|(f, g)| Proposal::Near(f, g)),
        1 => (-10.0f64..10.0).prop_map(Proposal::Jump),
        1 => Just(Proposal::Nan),
        1 => Just(Proposal::Infinite),
        1 => Just(Proposal::Missing),
    ]
}

fn limits() -> impl Strategy<Value = JointBounds> {
    (-3.0f64..0.0, 0.05f64..3.0, 0.2f64..4.0, 1.0f64..30.0).prop_map(|(lo, span, v, a)| {
        JointBounds { q_min: lo, q_max: lo + span, v_max: v, a_max: a }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn nothing_that_leaves_breaks_a_bound(
        lims in prop::collection::vec(limits(), 1..=7),
        period in prop::sample::select(vec![0.001, 0.002, 0.005, 0.01]),
        start in prop::collection::vec((0.0f64..1.0, -1.5f64..1.5), 7),
        seq in prop::collection::vec(prop::collection::vec(proposal(), 7), 1..200),
    ) {
        let n = lims.len();
        let q0: Vec<f64> = (0..n).map(|j| lims[j].q_min + start[j].0 * (lims[j].q_max - lims[j].q_min)).collect();
        let qd0: Vec<f64> = (0..n).map(|j| start[j].1 * lims[j].v_max).collect();
        let mut g = CommandGuard::new(&lims, period).unwrap();
        g.reset(&q0, &qd0).unwrap();
        let mut prev: Vec<f64> = g.command().to_vec();
        let mut v = vec![0.0; n];
        g.velocity(&mut v);
        let mut prev_step: Vec<f64> = v.iter().map(|v| v * period).collect();
        let mut interventions = 0u64;
        for (k, row) in seq.iter().enumerate() {
            let mut x = vec![0.0; n];
            let mut missing = false;
            for j in 0..n {
                let (vt, c) = (lims[j].v_max * period, lims[j].a_max * period * period);
                x[j] = match row[j] {
                    Proposal::Near(f, gg) => prev[j] + prev_step[j] + gg * c + 0.01 * f * vt,
                    Proposal::Jump(y) => y,
                    Proposal::Nan => f64::NAN,
                    Proposal::Infinite => f64::INFINITY,
                    Proposal::Missing => { missing = true; 0.0 }
                };
            }
            let (out, verdict) = g.admit(if missing { None } else { Some(&x) }).unwrap();
            // A missing proposal brakes but is no intervention; the counter counts the others.
            if missing {
                prop_assert!(matches!(verdict, Verdict::Braked(_)) && !verdict.is_intervention());
            }
            interventions += u64::from(verdict.is_intervention());
            for j in 0..n {
                let l = lims[j];
                let (vt, c) = (l.v_max * period, l.a_max * period * period);
                let w = out[j] - prev[j];
                let tol = 1e-9;
                prop_assert!(out[j].is_finite(), "cycle {k} joint {j}");
                prop_assert!(w.abs() <= vt * (1.0 + tol) + 1e-12, "cycle {k} joint {j}: step {w} > V T {vt}");
                prop_assert!((w - prev_step[j]).abs() <= c * (1.0 + tol) + 1e-12,
                    "cycle {k} joint {j}: second difference {} > A T² {c}", w - prev_step[j]);
                prop_assert!(out[j] >= l.q_min - 1e-9 && out[j] <= l.q_max + 1e-9,
                    "cycle {k} joint {j}: {} outside [{}, {}]", out[j], l.q_min, l.q_max);
                // (G4) holds after every command, so braking could always stop inside.
                let stop = braking_distance(w, c);
                let viable = if w >= 0.0 {
                    out[j] + stop <= l.q_max + 1e-9
                } else {
                    out[j] - stop >= l.q_min - 1e-9
                };
                prop_assert!(viable, "cycle {} joint {}: cannot stop inside the limits", k, j);
                prev_step[j] = w;
                prev[j] = out[j];
            }
        }
        prop_assert_eq!(g.stats().interventions, interventions);
        // Braking from wherever the stream is reaches rest within ⌈V/(A T)⌉ + 1 cycles.
        let most = lims.iter().map(|l| (l.v_max / (l.a_max * period)).ceil() as usize).max().unwrap();
        for _ in 0..=most { g.admit(None).unwrap(); }
        prop_assert!(g.at_rest());
    }

    /// The controller's own commands — the box of `docs/equations.md` C2 with any acceleration
    /// inside it, integrated exactly over T — pass the guard untouched, near the limits too.
    #[test]
    fn the_controllers_box_never_trips_the_guard(
        lim in limits(),
        period in prop::sample::select(vec![0.001, 0.005, 0.01]),
        start in 0.0f64..1.0,
        picks in prop::collection::vec(0.0f64..=1.0, 1..600),
        v_extra in prop::option::of((-1.0f64..0.0, 0.0f64..1.0)),
    ) {
        let mut q = lim.q_min + start * (lim.q_max - lim.q_min);
        let mut qd = 0.0;
        let mut g = CommandGuard::new(&[lim], period).unwrap();
        g.reset(&[q], &[qd]).unwrap();
        let extra = v_extra.map_or((f64::NEG_INFINITY, f64::INFINITY), |(a, b)| (a * lim.v_max, b * lim.v_max));
        for (k, &p) in picks.iter().enumerate() {
            let b = acceleration_box(&lim, q, qd, period, extra);
            // Push toward the limits often: the extremes of the box.
            let qdd = if p < 0.3 { b.upper } else if p > 0.7 { b.lower } else { b.lower + p * (b.upper - b.lower) };
            let next_q = q + qd * period + 0.5 * qdd * period * period;
            let next_qd = qd + qdd * period;
            let (_, verdict) = g.admit(Some(&[next_q])).unwrap();
            prop_assert_eq!(verdict, Verdict::Passed, "cycle {}: q {} qd {} box {:?}", k, q, qd, b);
            q = next_q;
            qd = next_qd;
        }
    }
}
