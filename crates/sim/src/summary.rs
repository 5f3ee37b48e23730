//! The summary figures of a run (docs/scenarios.md, "Outputs", `summary.json`).
//!
//! - *unobstructed* cycles: no obstacle within ρ of any control point (ground truth) and the
//!   target within the arm's reach;
//! - an *episode*: a maximal run of obstructed cycles; *re-convergence*: time from the
//!   episode's end until the position error is back under `max(5 mm, error just before it)`
//!   (`null` when it is not before the next episode or the end of the run);
//! - *settled*: the largest error at the end of the phases in which nothing moves (operator and
//!   obstacles), nothing is within ρ, the head is tracked and the mode is follow or stop and does
//!   not change (a mode switch moves the target), for at least [`SETTLE_S`] (`null` when the run
//!   has no such phase);
//! - pointing error in radians: `max(0, θ − θ_d)` (zero inside the relaxed cone).

use serde::Serialize;
use tandem_control::{HeadStatus, Mode};

use crate::record::Record;
use crate::robot::Violations;

/// The still time after which the error counts as settled \[s\].
pub const SETTLE_S: f64 = 15.0;
/// Re-convergence floor \[m\].
pub const RECONVERGED_M: f64 = 0.005;

/// Position error figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PositionError {
    /// RMS of ‖p_eed − p_ee‖ over unobstructed cycles \[m\].
    pub rms_unobstructed_m: f64,
    /// Largest over unobstructed cycles \[m\].
    pub max_unobstructed_m: f64,
    /// Largest at the end of the still phases \[m\].
    pub settled_m: Option<f64>,
}

/// Pointing error figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PointingError {
    /// RMS of `max(0, θ − θ_d)` over unobstructed cycles \[rad\].
    pub rms_unobstructed_rad: f64,
}

/// Ground-truth clearances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MinClearance {
    /// Robot ↔ person \[m\] (`null` when there is no person in the scene).
    pub human: Option<f64>,
    /// Robot ↔ other obstacles \[m\] (`null` without obstacles).
    pub obstacles: Option<f64>,
}

/// The summary (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Simulated time \[s\].
    pub sim_time_s: f64,
    /// Wall time \[s\].
    pub wall_time_s: f64,
    /// `sim_time_s / wall_time_s`.
    pub realtime_factor: f64,
    /// Joint bound violations the robot counted (joint-cycles).
    pub bound_violations: Violations,
    /// Cycles in which the robot port's command guard replaced the controller's command by
    /// braking (docs/controller.md, "The guard at the port").
    pub guard_interventions: u64,
    /// Controller steps that took longer than the control period.
    pub deadline_misses: u64,
    /// Position error.
    pub position_error: PositionError,
    /// Pointing error.
    pub pointing_error: PointingError,
    /// Minimum ground-truth clearances.
    pub min_clearance_m: MinClearance,
    /// Time to re-converge after each obstacle episode \[s\].
    pub reconvergence_s: Vec<Option<f64>>,
}

/// An obstacle episode: rows `[start, end)`.
pub fn episodes(record: &Record) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, r) in record.rows.iter().enumerate() {
        match (r.obstructed, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, record.rows.len()));
    }
    out
}

/// Still phases of at least [`SETTLE_S`]: rows `[start, end)`.
pub fn still_phases(record: &Record) -> Vec<(usize, usize)> {
    let still = |r: &crate::record::Row| {
        !r.moving
            && !r.obstructed
            && r.diag.head_status == HeadStatus::Tracking
            && matches!(r.diag.mode, Mode::Follow | Mode::Stop)
    };
    let min_len = (SETTLE_S / record.period).round() as usize;
    let mut out = Vec::new();
    let mut start = None;
    for (k, r) in record.rows.iter().enumerate() {
        let switched = k > 0 && record.rows[k - 1].diag.mode != r.diag.mode;
        if let Some(s) = start
            && (!still(r) || switched)
        {
            if k - s >= min_len {
                out.push((s, k));
            }
            start = None;
        }
        if start.is_none() && still(r) {
            start = Some(k);
        }
    }
    if let Some(s) = start
        && record.rows.len() - s >= min_len
    {
        out.push((s, record.rows.len()));
    }
    out
}

fn finite_min(it: impl Iterator<Item = f64>) -> Option<f64> {
    let m = it.filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    m.is_finite().then_some(m)
}

impl Summary {
    /// The summary of a record.
    pub fn of(record: &Record) -> Summary {
        let rows = &record.rows;
        let unobstructed = || rows.iter().filter(|r| !r.obstructed && r.reachable);
        let (mut n, mut sum2, mut max) = (0usize, 0.0, 0.0f64);
        for r in unobstructed() {
            let e = r.diag.position_error.norm();
            n += 1;
            sum2 += e * e;
            max = max.max(e);
        }
        let rms = if n > 0 { (sum2 / n as f64).sqrt() } else { f64::NAN };
        let (mut np, mut sum2p) = (0usize, 0.0);
        for p in unobstructed().filter_map(|r| r.diag.pointing_excess()).filter(|p| p.is_finite()) {
            np += 1;
            sum2p += p * p;
        }
        let settled = still_phases(record)
            .iter()
            .map(|&(_, e)| rows[e - 1].diag.position_error.norm())
            .fold(None, |acc: Option<f64>, e| Some(acc.map_or(e, |a| a.max(e))));
        let eps = episodes(record);
        let mut reconvergence = Vec::new();
        for (i, &(s, e)) in eps.iter().enumerate() {
            let threshold = RECONVERGED_M.max(rows[s.saturating_sub(1)].diag.position_error.norm());
            let limit = eps.get(i + 1).map_or(rows.len(), |next| next.0);
            let back = (e..limit).find(|&k| rows[k].diag.position_error.norm() <= threshold);
            reconvergence.push(back.map(|k| (k - e) as f64 * record.period));
        }
        let sim = record.sim_time_s();
        Summary {
            scenario: record.scenario.clone(),
            sim_time_s: sim,
            wall_time_s: record.wall_time_s,
            realtime_factor: if record.wall_time_s > 0.0 {
                sim / record.wall_time_s
            } else {
                f64::INFINITY
            },
            bound_violations: record.violations,
            guard_interventions: record.guard_interventions,
            deadline_misses: rows.iter().filter(|r| r.step_wall_s > record.period).count() as u64,
            position_error: PositionError {
                rms_unobstructed_m: rms,
                max_unobstructed_m: max,
                settled_m: settled,
            },
            pointing_error: PointingError {
                rms_unobstructed_rad: if np > 0 { (sum2p / np as f64).sqrt() } else { f64::NAN },
            },
            min_clearance_m: MinClearance {
                human: finite_min(rows.iter().map(|r| r.gt_human)),
                obstacles: finite_min(rows.iter().map(|r| r.gt_obstacles)),
            },
            reconvergence_s: reconvergence,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::Row;
    use nalgebra::Vector3;
    use tandem_control::Diagnostics;

    /// 30 s at 5 ms: error 2 mm, an obstacle episode at 5–6 s with 50 mm, then a linear decay
    /// of 0.1 mm per cycle down to 1 mm; the operator still, the head tracked, follow.
    fn record() -> Record {
        let mut rows = Vec::new();
        for k in 0..6000 {
            let mut d = Diagnostics {
                head_status: HeadStatus::Tracking,
                mode: Mode::Follow,
                ..Diagnostics::default()
            };
            d.t = k as f64 * 0.005;
            let e = match k {
                0..1000 => 0.002,
                1000..1200 => 0.05,
                _ => (0.05 - (k - 1200) as f64 * 1e-4).max(0.001),
            };
            d.position_error = Vector3::new(e, 0.0, 0.0);
            let mut r = Row::new(&d);
            r.obstructed = (1000..1200).contains(&k);
            r.gt_human = 0.5 - if r.obstructed { 0.3 } else { 0.0 };
            rows.push(r);
        }
        Record {
            scenario: "synthetic".into(),
            robot: "lwr4".into(),
            duration_s: 30.0,
            period: 0.005,
            n: 7,
            joint_names: vec![],
            control_points: vec![],
            gt_names: vec!["human".into()],
            rho: 0.3,
            reach: 1.0,
            rows,
            gt: vec![],
            frames: vec![],
            violations: Violations::default(),
            guard_interventions: 0,
            wall_time_s: 3.0,
        }
    }

    #[test]
    fn figures_follow_their_definitions() {
        let r = record();
        let s = Summary::of(&r);
        // One episode, re-converged when the error is back at max(5 mm, 2 mm) = 5 mm: 450
        // cycles after its end.
        assert_eq!(episodes(&r), vec![(1000, 1200)]);
        assert_eq!(s.reconvergence_s.len(), 1);
        assert!((s.reconvergence_s[0].unwrap() - 450.0 * 0.005).abs() < 1e-9);
        // One still phase (1200..6000, 24 s ≥ 15 s); the first (5 s) is too short.
        assert_eq!(still_phases(&r), vec![(1200, 6000)]);
        assert!((s.position_error.settled_m.unwrap() - 0.001).abs() < 1e-12);
        // RMS and max over the unobstructed cycles, by direct sums.
        let errs: Vec<f64> =
            r.rows.iter().filter(|x| !x.obstructed).map(|x| x.diag.position_error.x).collect();
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        assert!((s.position_error.rms_unobstructed_m - rms).abs() < 1e-12);
        assert!((s.position_error.max_unobstructed_m - 0.05).abs() < 1e-12); // first cycle after
        assert_eq!(s.min_clearance_m.human, Some(0.2));
        assert_eq!(s.min_clearance_m.obstacles, None);
        assert!((s.realtime_factor - 10.0).abs() < 1e-12);
        // A mode switch splits a still phase.
        let mut r2 = r.clone();
        for row in &mut r2.rows[3000..] {
            row.diag.mode = Mode::Stop;
        }
        assert_eq!(still_phases(&r2), vec![(3000, 6000)]);
    }
}
