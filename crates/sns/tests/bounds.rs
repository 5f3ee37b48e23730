//! The acceleration box (`docs/equations.md` (24), C2–C3; `docs/sns.md` "The box of the step"):
//! viability under worst-case (bang-bang) commands, the empty-box rule, states outside the limits
//! brought back, bad input.

#![allow(clippy::needless_range_loop)]

mod common;

use common::{Rng, cases};
use tandem_sns::{BoxStatus, JointBounds, acceleration_box};

const T: f64 = 0.005;

fn lim() -> JointBounds {
    JointBounds { q_min: -2.0, q_max: 2.5, v_max: 2.0, a_max: 5.0 }
}

fn step(q: f64, qd: f64, a: f64) -> (f64, f64) {
    (q + qd * T + 0.5 * a * T * T, qd + a * T)
}

/// From random viable states inside the limits, commands at the box edges (or anywhere
/// inside) for 2 s, with random collision velocity bounds that change suddenly, never leave
/// the position or velocity limits by more than 1e-9 and never exceed the acceleration limit.
#[test]
fn bang_bang_inside_box_never_leaves_limits() {
    let mut rng = Rng(7);
    let l = lim();
    let (mut worst_q, mut worst_v) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let states = cases(20_000) / 20;
    for case in 0..states {
        // A viable start: |q̇| ≤ V and braking from it stops inside the limits.
        let (mut q, mut qd);
        loop {
            q = rng.range(l.q_min, l.q_max);
            qd = rng.range(-l.v_max, l.v_max);
            let room = if qd > 0.0 { l.q_max - q } else { q - l.q_min };
            if braking_overrun(&l, q, qd) <= room {
                break;
            }
        }
        let with_collision = case % 2 == 1;
        let mut extra = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..400 {
            if with_collision && k % 50 == 0 {
                extra = (-rng.range(0.0, l.v_max), rng.range(0.0, l.v_max));
            }
            let b = acceleration_box(&l, q, qd, T, extra);
            assert!(b.lower <= b.upper, "{b:?}");
            assert!(b.lower >= -l.a_max && b.upper <= l.a_max, "{b:?}");
            assert!((b.lower..=b.upper).contains(&b.brake));
            assert_ne!(
                b.status,
                BoxStatus::Outside,
                "a viable state became non-viable at q={q} qd={qd}"
            );
            let a = match rng.below(3) {
                0 => b.lower,
                1 => b.upper,
                _ => rng.range(b.lower, b.upper),
            };
            let before = qd;
            (q, qd) = step(q, qd, a);
            // In a regular box the next velocity keeps the collision bounds too; braking
            // toward them brings it nearer.
            let outside = |v: f64| (extra.0 - v).max(v - extra.1).max(0.0);
            match b.status {
                BoxStatus::Ok => assert!(outside(qd) <= 1e-9, "{qd} outside {extra:?}: {b:?}"),
                BoxStatus::Braking => {
                    assert!(outside(qd) < outside(before) || outside(qd) == 0.0, "{b:?}");
                }
                _ => {}
            }
            worst_q = worst_q.max(q - l.q_max).max(l.q_min - q);
            worst_v = worst_v.max(qd.abs() - l.v_max);
        }
    }
    println!("worst position excess {worst_q:e}, velocity excess {worst_v:e}");
    assert!(worst_q <= 1e-9, "position limit crossed by {worst_q}");
    assert!(worst_v <= 1e-9, "velocity limit crossed by {worst_v}");
}

/// Full speed toward the upper limit, at the last moment it can still stop: the box forces
/// braking, and the braking keeps the joint inside.
#[test]
fn full_speed_near_limit_brakes() {
    let l = lim();
    let qd = l.v_max;
    let q = l.q_max - qd * qd / (2.0 * l.a_max) - qd * T;
    let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
    assert!(b.upper < 0.0, "must decelerate: {b:?}");
    let (mut q, mut qd) = (q, qd);
    for _ in 0..400 {
        let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
        (q, qd) = step(q, qd, b.upper);
        assert!(q <= l.q_max + 1e-9, "crossed: q = {q}");
    }
}

/// How far past `q` (toward the side `v` moves to) the joint still goes when it brakes from
/// velocity `v` with the commands a controller gives: one constant acceleration per period,
/// `A` while more than `AT` is left to remove, then the `−v/T` that ends at rest. Simulated
/// step by step, independent of the module's closed form.
fn braking_overrun(l: &JointBounds, q: f64, v: f64) -> f64 {
    let s = v.signum();
    let (mut p, mut w) = (q, v);
    while w * s > 0.0 {
        let a = -s * (w.abs() / T).min(l.a_max);
        (p, w) = step(p, w, a);
    }
    (p - q) * s
}

/// Where the viability bound binds inside the reachable window, the box's upper edge is it:
/// the largest next velocity `v` from whose next state `q' = q + T(q̇ + v)/2` braking (as
/// [`braking_overrun`] simulates it) still stops at `q_max`, found by bisection on that
/// definition. (The tests above only check the box's sign and safety: a more conservative
/// formula would pass them. The continuous condition `v²/(2A)` the box used before is not it:
/// it lets the joint closer by up to `AT²/8`, from where it can only stop by turning round.)
#[test]
fn the_upper_edge_is_the_last_velocity_that_can_still_stop() {
    let l = lim();
    // Moving away (v ≤ 0) the braking runs away from q_max: only the next position counts.
    let stops = |q: f64, qd: f64, v: f64| {
        let next = q + T * (qd + v) / 2.0;
        next + braking_overrun(&l, next, v.max(0.0)) <= l.q_max
    };
    let mut rng = Rng(3);
    let mut checked = 0;
    for _ in 0..1000 {
        let qd = rng.range(-1.5, 1.5);
        // A state from which the next velocity qd + f·AT is the last viable one, f in (−1, 1):
        // the position from which braking from it ends exactly on the limit.
        let v = qd + rng.range(-0.9, 0.9) * l.a_max * T;
        if v.abs() >= l.v_max || v <= 0.0 {
            continue;
        }
        let q = l.q_max - T * (qd + v) / 2.0 - braking_overrun(&l, 0.0, v);
        let (mut lo, mut hi) = (-l.v_max, l.v_max);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if stops(q, qd, mid) { lo = mid } else { hi = mid }
        }
        let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
        assert_eq!(b.status, BoxStatus::Ok, "q {q} qd {qd}: {b:?}");
        let want = (lo - qd) / T;
        assert!((b.upper - want).abs() < 1e-6, "q {q} qd {qd}: upper {} vs {want}", b.upper);
        checked += 1;
    }
    assert!(checked > 300, "{checked}");
}

/// A joint driven at its box's upper edge (the most a solver may ask toward the limit) comes
/// to rest on the limit without ever turning round, from random speeds and distances, and at
/// rest there its box no longer lets it move toward the limit. With the old continuous
/// condition it arrived a hair too close and bounced off the limit every other period, its
/// velocity alternating in sign (the chatter of `default-2026-e000323`, docs/sns.md).
#[test]
fn a_joint_driven_into_its_limit_stops_on_it_without_turning_round() {
    let l = lim();
    let mut rng = Rng(5);
    for _ in 0..500 {
        // A viable start: from it, braking stops inside the limit (and some way before it).
        let mut qd = rng.range(0.0, l.v_max);
        let mut q = l.q_max - braking_overrun(&l, 0.0, qd) - rng.range(0.0, 0.3);
        for k in 0..1000 {
            let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
            assert_ne!(b.status, BoxStatus::Outside, "step {k}: q {q} qd {qd}");
            (q, qd) = step(q, qd, b.upper);
            // (Rounding on the limit itself can leave 10⁻¹² rad/s the other way.)
            assert!(qd >= -1e-9, "turned round at step {k}: q {q} qd {qd}");
            assert!(q <= l.q_max, "crossed at step {k}: q {q}");
        }
        assert!(l.q_max - q < 1e-9 && qd < 1e-9, "not at rest on the limit: {q} {qd}");
        let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
        assert!(b.upper * T + qd <= 1e-9, "let toward the limit at rest: {b:?}");
    }
}

/// A state a hair closer to the limit than braking from it allows (`D⁺ = q_max − q − Tq̇/2`
/// slightly negative: rounding, or a measured state): within `AT²/8` the box keeps the next
/// position on the limit, moving away (`v' = 2D⁺/T`), and calls the state regular; beyond
/// that it is non-viable (`Outside`) and the joint stops.
#[test]
fn a_state_a_hair_too_close_keeps_the_next_position_on_the_limit() {
    let l = lim();
    let c = l.a_max * T * T;
    let q = l.q_max - 1e-6;
    for (over, outside) in [(c / 16.0, false), (c / 4.0, true)] {
        // qd such that D⁺ = −over.
        let qd = 2.0 * (1e-6 + over) / T;
        let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
        assert_eq!(b.status == BoxStatus::Outside, outside, "D⁺ = −{over}: {b:?}");
        let (q1, v1) = step(q, qd, b.upper);
        if outside {
            assert!(v1.abs() < 1e-12, "not stopped: {v1}");
        } else {
            assert!((v1 - (-2.0 * over / T)).abs() < 1e-9, "next velocity {v1}");
            assert!((q1 - l.q_max).abs() < 1e-12, "next position {q1}");
        }
    }
}

/// States outside the limits, or too fast to stop: the box is a single braking command toward
/// the inside, reported `Outside`, and the joint is back inside within a bounded time.
#[test]
fn outside_states_are_brought_back() {
    let mut rng = Rng(11);
    let l = lim();
    for _ in 0..2000 {
        let upper_side = rng.unit() < 0.5;
        let excess = rng.range(0.0, 0.5);
        let mut q = if upper_side { l.q_max + excess } else { l.q_min - excess };
        let mut qd = rng.range(-1.5 * l.v_max, 1.5 * l.v_max);
        let b0 = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
        assert!(b0.lower <= b0.upper);
        let mut inside_at = None;
        for k in 0..2000 {
            let b = acceleration_box(&l, q, qd, T, (f64::NEG_INFINITY, f64::INFINITY));
            assert!(b.lower <= b.upper && b.lower >= -l.a_max && b.upper <= l.a_max);
            if inside_at.is_none() && q >= l.q_min && q <= l.q_max && b.status == BoxStatus::Ok {
                inside_at = Some(k);
            }
            if inside_at.is_some() {
                // Once back and viable it stays inside.
                assert!(q >= l.q_min - 1e-9 && q <= l.q_max + 1e-9, "left again: q = {q}");
            }
            let a = if rng.unit() < 0.5 { b.lower } else { b.upper };
            (q, qd) = step(q, qd, a);
        }
        assert!(inside_at.is_some(), "never came back from q={q} qd={qd}");
    }
}

/// Collision bounds that exclude every velocity the hard limits allow: the hard limits win.
#[test]
fn collision_conflict_keeps_hard_limits() {
    let l = lim();
    // Near the lower limit at rest; collision avoidance asks to move down fast.
    let b = acceleration_box(&l, l.q_min + 1e-4, 0.0, T, (f64::NEG_INFINITY, -1.5));
    assert_eq!(b.status, BoxStatus::CollisionConflict);
    let (q1, _) = step(l.q_min + 1e-4, 0.0, b.lower);
    assert!(q1 >= l.q_min);
    // A collision bound asks for v ≤ 0 while moving up: decelerate at most A per step.
    let b = acceleration_box(&l, 0.0, 1.0, T, (-2.0, 0.0));
    assert_eq!(b.status, BoxStatus::Braking);
    assert_eq!((b.lower, b.upper), (-l.a_max, -l.a_max));
}

/// Non-finite state or limits: `BadInput`, a finite box, braking command 0.
#[test]
fn bad_input_gives_a_finite_box() {
    let l = lim();
    for (q, qd, t) in
        [(f64::NAN, 0.0, T), (0.0, f64::INFINITY, T), (0.0, 0.0, 0.0), (0.0, 0.0, f64::NAN)]
    {
        let b = acceleration_box(&l, q, qd, t, (f64::NEG_INFINITY, f64::INFINITY));
        assert_eq!(b.status, BoxStatus::BadInput);
        assert!(b.lower.is_finite() && b.upper.is_finite() && b.lower <= b.upper && b.brake == 0.0);
    }
    let bad = JointBounds { a_max: f64::NAN, ..l };
    let b = acceleration_box(&bad, 0.0, 0.0, T, (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!((b.status, b.lower, b.upper), (BoxStatus::BadInput, 0.0, 0.0));
}

/// The shaped box at rest in the middle is the plain acceleration limit.
#[test]
fn box_at_rest_is_the_acceleration_limit() {
    let l = lim();
    let b = acceleration_box(&l, 0.0, 0.0, T, (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!((b.lower, b.upper, b.brake, b.status), (-l.a_max, l.a_max, 0.0, BoxStatus::Ok));
}
