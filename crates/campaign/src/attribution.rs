//! Contact attribution from the exact ground truth (docs/validation.md). At every cycle `k`
//! whose clearance to a body (the person, or an obstacle) is at or below zero (a *contact*) or
//! below the near-contact threshold (a *near contact*), the clearance is recomputed with the
//! robot at its new configuration `q_k` and the body where it was at cycle `k − 1`: the event is
//! **robot-caused** when that is smaller than the clearance at `k − 1` (the robot's motion over
//! the cycle reduced it), otherwise **person-caused** (the person or the obstacle moved into a
//! robot that was braking, moving away, sliding along it or at rest). A contact's first cycle
//! (clearance ≤ 0 there, > 0 the cycle before) is its *onset*: a robot-caused onset is a contact
//! the robot began, and its approach speed there the speed it struck at; the cycles after it,
//! each attributed again, are the robot's and the other body's motions inside that contact.
//! The ground truth resolves
//! overlap (a signed distance, negative by how deep: `tandem_sim::geometry`), so the rule holds
//! in contact too. The robot's approach speed is the reduction over the period (negative:
//! the robot moved away).

use serde::{Deserialize, Serialize};
use tandem_model::{KinematicsData, forward_kinematics};
use tandem_sim::geometry::Solid;
use tandem_sim::{Record, World};

/// Clearance changes up to this are rounding, not motion \[m\].
pub const RESOLUTION_M: f64 = 1e-9;

/// Who made an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The robot's motion over the cycle reduced the clearance.
    Robot,
    /// The other body moved into the robot.
    Person,
}

/// One cycle of contact or near contact with one body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time of the cycle \[s\].
    pub t: f64,
    /// The body: `human` (every body part and the `human` obstacles) or an obstacle's name.
    pub body: String,
    /// Ground-truth clearance \[m\].
    pub clearance_m: f64,
    /// Clearance ≤ 0.
    pub contact: bool,
    /// The first cycle of a contact: clearance ≤ 0 here and > 0 the cycle before (or the run's
    /// first cycle).
    pub onset: bool,
    /// Who made it.
    pub cause: Cause,
    /// How fast the robot's own motion closed the clearance over the cycle \[m/s\].
    pub robot_approach_mps: f64,
    /// What the controller perceived at that cycle: the smallest clearance `d_min` over the
    /// body points (every control point but the end-effector point, I10) \[m\]; `None` when
    /// no body point had anything within ρ or the depth was not fresh (monitored stop). Not
    /// necessarily the same body: the depth image does not say what it sees.
    pub perceived_m: Option<f64>,
    /// Where on the arm: the link of the robot's collision shape nearest the body.
    pub link: String,
    /// The body point whose ball lies nearest that site (the end-effector point left out).
    pub point: String,
    /// How far the site lies outside that point's ball, `‖site − p_c‖ − r_c` \[m\]; ≤ 0: inside
    /// it, so that the point's `d_min` stands for the site; `None` without a body point.
    pub point_gap_m: Option<f64>,
    /// That point's perceived clearance `d_min` \[m\]; `None` as for [`Event::perceived_m`].
    pub point_perceived_m: Option<f64>,
}

/// Where on the arm an event happens ([`GroundTruth::locate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Location {
    /// The link of the robot's collision shape nearest the body.
    pub link: String,
    /// The body point (index into the model's control points) whose ball lies nearest the
    /// site, and how far the site lies outside that ball \[m\]; `None` when the robot has no
    /// body point.
    pub nearest: Option<(usize, f64)>,
}

/// Recomputes the ground truth at other configurations and times.
pub struct GroundTruth<'w> {
    world: &'w World,
    kin: KinematicsData,
    scene: Vec<Solid>,
    gt: Vec<f64>,
    zero: Vec<f64>,
}

impl<'w> GroundTruth<'w> {
    /// For the robot and the bodies of `world`.
    pub fn new(world: &'w World) -> GroundTruth<'w> {
        GroundTruth {
            kin: KinematicsData::new(&world.model),
            scene: Vec::new(),
            gt: vec![f64::INFINITY; 1 + world.obstacles.len()],
            zero: vec![0.0; world.model.dof()],
            world,
        }
    }

    /// The clearances ([`World::ground_truth`] order: person, then every obstacle) with the
    /// robot at `q` and the world at time `t`.
    pub fn at(&mut self, q: &[f64], t: f64) -> &[f64] {
        if !self.place(q, t) {
            self.gt.fill(f64::NAN);
            return &self.gt;
        }
        self.world.ground_truth(&self.kin, &self.scene, &mut self.gt);
        &self.gt
    }

    /// The robot at `q` and the world at `t` in `kin` and `scene`; false when `q` is not a
    /// configuration of the robot.
    fn place(&mut self, q: &[f64], t: f64) -> bool {
        if forward_kinematics(&self.world.model, &mut self.kin, q, &self.zero).is_err() {
            return false;
        }
        self.world.scene(t, &mut self.scene);
        true
    }

    /// Where the robot at `q` comes nearest ground-truth column `column` at time `t`, and the
    /// body point (any control point but `ee`) whose ball lies nearest that site; `None` when
    /// the column measures nothing or `q` is not a configuration.
    pub fn locate(
        &mut self,
        q: &[f64],
        t: f64,
        column: usize,
        ee: Option<usize>,
    ) -> Option<Location> {
        if !self.place(q, t) {
            return None;
        }
        let model = &self.world.model;
        let site = self.world.nearest_site(&self.kin, &self.scene, column)?;
        let nearest = self
            .kin
            .control_points()
            .iter()
            .zip(&model.control_points)
            .enumerate()
            .filter(|&(i, _)| Some(i) != ee)
            .map(|(i, (k, c))| (i, (site.on_robot - k.p_world).norm() - c.radius))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        Some(Location { link: model.collision[site.shape].link.clone(), nearest })
    }
}

/// The contacts and near contacts of a run (`threshold`: the near-contact clearance; `ee_point`:
/// the name of the end-effector point, which [`Event::perceived_m`] leaves out), in cycle order,
/// the person before the obstacles.
pub fn events(world: &World, record: &Record, threshold: f64, ee_point: &str) -> Vec<Event> {
    let n = record.n;
    let ee = record.control_points.iter().position(|c| c == ee_point);
    // The person (gt[0]), then the obstacles that are not part of a person.
    let bodies: Vec<usize> = std::iter::once(0)
        .chain(world.obstacles.iter().enumerate().filter(|(_, o)| !o.human).map(|(j, _)| j + 1))
        .collect();
    let mut truth = GroundTruth::new(world);
    let mut out = Vec::new();
    for (k, row) in record.rows.iter().enumerate() {
        let now = record.gt_row(k);
        if !bodies.iter().any(|&b| now[b] < threshold) {
            continue;
        }
        let moved = (k > 0).then(|| truth.at(&row.diag.q[..n], record.rows[k - 1].diag.t).to_vec());
        let perceived = row.diag.d_min[..row.diag.n_points]
            .iter()
            .enumerate()
            .filter(|&(i, d)| Some(i) != ee && d.is_finite())
            .map(|(_, &d)| d)
            .reduce(f64::min);
        let fresh = |d: f64| d.is_finite().then_some(d);
        for &b in &bodies {
            let d = now[b];
            if d.is_nan() || d >= threshold {
                continue;
            }
            let (link, nearest) = match truth.locate(&row.diag.q[..n], row.diag.t, b, ee) {
                Some(at) => (at.link, at.nearest),
                None => (String::new(), None),
            };
            let before = if k > 0 { record.gt_row(k - 1)[b] } else { f64::INFINITY };
            let (cause, approach) = match &moved {
                Some(moved) => {
                    let reduced = moved[b] < before - RESOLUTION_M;
                    let cause = if reduced { Cause::Robot } else { Cause::Person };
                    (cause, (before - moved[b]) / record.period)
                }
                // The first cycle: the robot has not moved yet.
                None => (Cause::Person, 0.0),
            };
            out.push(Event {
                t: row.diag.t,
                body: record.gt_names[b].clone(),
                clearance_m: d,
                contact: d <= 0.0,
                onset: d <= 0.0 && before > 0.0,
                cause,
                robot_approach_mps: approach,
                perceived_m: perceived,
                link,
                point: nearest.map_or(String::new(), |(i, _)| record.control_points[i].clone()),
                point_gap_m: nearest.map(|(_, gap)| gap),
                point_perceived_m: nearest.and_then(|(i, _)| fresh(row.diag.d_min[i])),
            });
        }
    }
    out
}
