//! The acceleration box of one control step (`docs/equations.md` (23)–(24) and C2–C3,
//! `docs/sns.md` "The box of the step").
//!
//! The command is integrated exactly over the period `T` (`q' = q + q̇T + ½q̈T²`,
//! `q̇' = q̇ + q̈T`). The next velocity `v'` must lie in a window:
//!
//! * hard window `[max(−V, v⁻), min(V, v⁺)]`: the velocity limit and the next-state viability
//!   bound (from the next state it must still be possible to stop before the position limit
//!   braking at `A`, one constant acceleration per period): `v⁺` the largest `v'` with
//!   `Tv' + D(Tv') ≤ D⁺`, `D⁺ = q_max − q − Tq̇/2`, `D` the guard's braking distance (G4) with
//!   `c = AT²` (closed form in `viable_speed`), and the mirror `v⁻` from
//!   `D⁻ = q − q_min + Tq̇/2`;
//! * intersected with the collision-avoidance velocity bounds `[v_lo, v_hi]` of (23);
//! * reachable in one step: `[q̇ − AT, q̇ + AT]`.
//!
//! The box is `[(w_lo − q̇)/T, (w_hi − q̇)/T] ∩ [−A, A]` with `[w_lo, w_hi]` the window.
//! **Empty-box rule** (the box handed to the solver is never empty), in priority order:
//!
//! 1. Hard window empty or a side non-viable (negative discriminant: the state is already past
//!    a limit, or too fast to stop before it): [`BoxStatus::Outside`]. The joint brakes at up
//!    to `A` toward the inside: the window becomes the single velocity
//!    `−sign · min(V, √(A·e))` pointing inside, `e ≥ 0` the excess beyond the violated limit
//!    (0 while still inside: then it stops). The violated side is the non-viable one, else the
//!    one nearer to the next position `q + Tq̇/2`.
//! 2. Collision window disjoint from the hard window: [`BoxStatus::CollisionConflict`]; the
//!    hard limits win: the window becomes the hard-window point nearest to the collision
//!    window.
//! 3. Window not reachable within `±AT`: [`BoxStatus::Braking`]; the box is the single
//!    acceleration `±A` toward the window.
//!
//! In cases 1 and 3 the box is a single point; the braking command is always
//! `clamp(−q̇/T, lower, upper)`, the box point that slows the joint most.

/// One joint's limits (SI units: rad, rad/s, rad/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointBounds {
    /// Lower position limit.
    pub q_min: f64,
    /// Upper position limit.
    pub q_max: f64,
    /// Symmetric velocity limit `|q̇| ≤ v_max` (> 0).
    pub v_max: f64,
    /// Symmetric acceleration limit `|q̈| ≤ a_max` (> 0).
    pub a_max: f64,
}

/// How a joint's box came out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxStatus {
    /// The regular box (non-empty by construction).
    Ok,
    /// The collision-avoidance bounds conflicted with the hard limits; the hard limits won.
    CollisionConflict,
    /// The velocity window could not be reached in one step: full braking toward it.
    Braking,
    /// The state is outside a limit or cannot stop before it: braking toward the inside.
    Outside,
    /// A non-finite or invalid input (limits, state, period): box `[−A, A]` if `A` is valid,
    /// else `[0, 0]`, braking command 0.
    BadInput,
}

/// One joint's box for this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointBox {
    /// Lower acceleration bound.
    pub lower: f64,
    /// Upper acceleration bound (`≥ lower`).
    pub upper: f64,
    /// The braking command inside the box.
    pub brake: f64,
    /// How the box came out.
    pub status: BoxStatus,
}

/// Largest next velocity `v'` from which the joint can still stop before the limit braking at
/// `A` with the commands it is actually given: one constant acceleration per period, the last
/// one `−v/T` when less than `A` is left to remove (`docs/sns.md`, "The box of the step").
/// `dist` is `D⁺` of the module's formulas; `None` when no velocity is viable.
///
/// From `v' ≥ 0` the braking steps cover, with the half step `Tv'/2` of the move to the next
/// state, `g(v') = Tv' + D(Tv')` past `q + Tq̇/2`, `D` the guard's braking distance (G4) with
/// `c = AT²`: on `[kAT, (k+1)AT)` it is `g(v) = (k+1)Tv − ck(k+1)/2`, continuous and
/// increasing, so `v⁺ = (D⁺ + ck(k+1)/2)/((k+1)T)` with `k` the largest integer such that
/// `ck(k+1)/2 ≤ D⁺`. A state a hair too close (`−AT²/8 ≤ D⁺ < 0`, reached only by rounding or
/// from a measurement) keeps the next position on the limit, moving away: `v⁺ = 2D⁺/T`.
fn viable_speed(a: f64, t: f64, dist: f64) -> Option<f64> {
    let c = a * t * t;
    if dist < 0.0 {
        return (dist >= -c / 8.0).then(|| 2.0 * dist / t);
    }
    let u = dist / c;
    let mut k = (((1.0 + 8.0 * u).sqrt() - 1.0) / 2.0).floor().max(0.0);
    // The square root's rounding can leave `k` one off either way.
    while k > 0.0 && k * (k + 1.0) / 2.0 > u {
        k -= 1.0;
    }
    while (k + 1.0) * (k + 2.0) / 2.0 <= u {
        k += 1.0;
    }
    Some((dist + c * k * (k + 1.0) / 2.0) / ((k + 1.0) * t))
}

/// The acceleration box of one joint for this step (see the module doc for the rule).
/// `v_extra = (v_lo, v_hi)` are the collision-avoidance velocity bounds ((23); pass
/// `(−∞, ∞)` for none).
pub fn acceleration_box(
    lim: &JointBounds,
    q: f64,
    qd: f64,
    period: f64,
    v_extra: (f64, f64),
) -> JointBox {
    let (a, v, t) = (lim.a_max, lim.v_max, period);
    let valid = a.is_finite()
        && a > 0.0
        && v.is_finite()
        && v > 0.0
        && t.is_finite()
        && t > 0.0
        && lim.q_min.is_finite()
        && lim.q_max.is_finite()
        && lim.q_min <= lim.q_max
        && q.is_finite()
        && qd.is_finite()
        && !v_extra.0.is_nan()
        && !v_extra.1.is_nan();
    if !valid {
        let a = if a.is_finite() && a > 0.0 { a } else { 0.0 };
        return JointBox { lower: -a, upper: a, brake: 0.0, status: BoxStatus::BadInput };
    }
    let mut status = BoxStatus::Ok;
    let up = viable_speed(a, t, lim.q_max - q - t * qd / 2.0);
    let down = viable_speed(a, t, q - lim.q_min + t * qd / 2.0).map(|s| -s);
    let (mut w_lo, mut w_hi);
    let outside_side = match (up, down) {
        (None, None) => Some(q + t * qd / 2.0 > 0.5 * (lim.q_min + lim.q_max)),
        (None, Some(_)) => Some(true),
        (Some(_), None) => Some(false),
        (Some(vp), Some(vm)) => {
            if vm.max(-v) > vp.min(v) {
                let next = q + t * qd / 2.0;
                Some(lim.q_max - next < next - lim.q_min)
            } else {
                None
            }
        }
    };
    if let Some(upper_side) = outside_side {
        status = BoxStatus::Outside;
        let excess = if upper_side { q - lim.q_max } else { lim.q_min - q };
        let ret = v.min((a * excess.max(0.0)).sqrt());
        w_lo = if upper_side { -ret } else { ret };
        w_hi = w_lo;
    } else {
        w_lo = down.unwrap_or(-v).max(-v);
        w_hi = up.unwrap_or(v).min(v);
        let (c_lo, c_hi) = v_extra;
        if c_lo > w_hi || c_hi < w_lo || c_lo > c_hi {
            status = BoxStatus::CollisionConflict;
            // The hard-window point nearest to the collision window.
            let target = if c_lo > w_hi {
                w_hi
            } else if c_hi < w_lo {
                w_lo
            } else {
                crate::clamp(0.5 * (c_lo + c_hi), w_lo, w_hi)
            };
            w_lo = target;
            w_hi = target;
        } else {
            w_lo = w_lo.max(c_lo);
            w_hi = w_hi.min(c_hi);
        }
    }
    let (reach_lo, reach_hi) = (qd - a * t, qd + a * t);
    let (lower, upper) = if w_hi < reach_lo {
        if status == BoxStatus::Ok {
            status = BoxStatus::Braking;
        }
        (-a, -a)
    } else if w_lo > reach_hi {
        if status == BoxStatus::Ok {
            status = BoxStatus::Braking;
        }
        (a, a)
    } else {
        (((w_lo - qd) / t).max(-a), ((w_hi - qd) / t).min(a))
    };
    // Rounding can put a bound a hair outside [−A, A], or lower a hair above upper when the
    // window is a point.
    let (lower, upper) = (crate::clamp(lower, -a, a), crate::clamp(upper, -a, a));
    let lower = lower.min(upper);
    let brake = crate::clamp(-qd / t, lower, upper);
    JointBox { lower, upper, brake, status }
}

/// The boxes of all joints (`out[i]` for joint `i`). `v_lo`/`v_hi` are the optional
/// collision-avoidance velocity bounds. Returns `false` (and leaves `out` untouched) when the
/// slice lengths disagree.
pub fn shape_acceleration_box(
    limits: &[JointBounds],
    q: &[f64],
    qd: &[f64],
    period: f64,
    v_bounds: Option<(&[f64], &[f64])>,
    out: &mut [JointBox],
) -> bool {
    let n = limits.len();
    if q.len() != n || qd.len() != n || out.len() != n {
        return false;
    }
    if let Some((lo, hi)) = v_bounds
        && (lo.len() != n || hi.len() != n)
    {
        return false;
    }
    for i in 0..n {
        let extra = v_bounds.map_or((f64::NEG_INFINITY, f64::INFINITY), |(lo, hi)| (lo[i], hi[i]));
        out[i] = acceleration_box(&limits[i], q[i], qd[i], period, extra);
    }
    true
}
