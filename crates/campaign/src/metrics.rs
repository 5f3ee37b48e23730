//! The figures of one episode (docs/validation.md): bound violations, clearances, contacts by
//! cause, the time each fault took to reach its documented safe behaviour, settled error.

use serde::{Deserialize, Serialize};
use tandem_control::{Mode, StepStatus};
use tandem_sim::scenario::{FaultKind, FaultSpec, Scenario};
use tandem_sim::{Record, Summary};

use crate::attribution::{Cause, Event};

/// Joint speed under which the robot counts as at rest \[rad/s\].
pub const REST_RAD_S: f64 = 1e-3;

/// The outcome of one injected fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultOutcome {
    /// The fault's kind (scenario name).
    pub kind: String,
    /// Start \[s\].
    pub start_s: f64,
    /// End \[s\].
    pub end_s: f64,
    /// The camera (camera faults).
    pub camera: Option<usize>,
    /// From the start to the first cycle showing the fault's status bit \[s\].
    pub reaction_s: Option<f64>,
    /// The documented bound on `reaction_s` \[s\].
    pub reaction_limit_s: f64,
    /// From the start to the safe state: monitored stop at rest (camera faults), head lost
    /// and the effective mode stop (tracker faults) \[s\].
    pub safe_s: Option<f64>,
    /// The documented bound on `safe_s` \[s\].
    pub safe_limit_s: f64,
    /// The fault lasted long enough for its reaction (and safe state) to be due within it.
    pub judged: bool,
    /// Judged, and the reaction or the safe state came late or not at all.
    pub late: bool,
}

fn kind_name(kind: FaultKind) -> &'static str {
    match kind {
        FaultKind::TrackerDropout => "tracker_dropout",
        FaultKind::NanPose => "nan_pose",
        FaultKind::FrozenCamera => "frozen_camera",
        FaultKind::WrongSizeFrame => "wrong_size_frame",
    }
}

/// The fault outcomes of a run. The bounds are the controller's documented rules
/// (docs/controller.md, "Degraded inputs") plus the sensors' delivery and two cycles: a
/// frozen camera is stale after `depth_max_age`, a wrong-size frame rejected when the first
/// one arrives (a frame period + latency); a tracker dropout is holding after `head_max_age`, a
/// NaN pose when the first one arrives (under a dropout that began first: when the dropout's
/// rule or its end brings it, whichever is sooner); the monitored stop is at rest after the longest
/// braking at the acceleration limits, the head lost when the newest valid pose (from before
/// the fault) is `head_max_age + head_grace` old.
pub fn fault_outcomes(scenario: &Scenario, record: &Record, braking_s: f64) -> Vec<FaultOutcome> {
    let p = &scenario.controller;
    let period = record.period;
    let slack = 2.0 * period;
    let n = record.n;
    scenario
        .fault
        .iter()
        .map(|f: &FaultSpec| {
            let camera_fault =
                matches!(f.kind, FaultKind::FrozenCamera | FaultKind::WrongSizeFrame);
            let (bits, reaction_limit) = match f.kind {
                FaultKind::FrozenCamera => {
                    (StepStatus::DEPTH_STALE.bits(), p.depth_max_age + slack)
                }
                FaultKind::WrongSizeFrame => {
                    let c = &scenario.camera[f.camera];
                    (
                        StepStatus::DEPTH_REJECTED.bits() | StepStatus::DEPTH_STALE.bits(),
                        1.0 / c.rate_hz + c.latency_s + slack,
                    )
                }
                FaultKind::TrackerDropout => (
                    StepStatus::HEAD_HOLDING.bits() | StepStatus::HEAD_LOST.bits(),
                    p.head_max_age + slack,
                ),
                FaultKind::NanPose => {
                    let delivery = 1.0 / scenario.tracker.rate_hz + scenario.tracker.latency_s;
                    // A dropout under way when the NaN poses start delivers nothing (the
                    // tracker sends no pose at all): the NaN arrives when it ends, unless the
                    // dropout's own rule (holding after head_max_age) comes first.
                    let masked = scenario
                        .fault
                        .iter()
                        .filter(|d| d.kind == FaultKind::TrackerDropout)
                        .filter(|d| d.start_s <= f.start_s && d.end_s > f.start_s)
                        .map(|d| (d.start_s + p.head_max_age).min(d.end_s + delivery) - f.start_s)
                        .fold(delivery, f64::max);
                    (StepStatus::HEAD_HOLDING.bits() | StepStatus::HEAD_LOST.bits(), masked + slack)
                }
            };
            // The head is lost once the newest valid pose — from before the fault — is older
            // than `head_max_age + head_grace`, whether the tracker went silent or sends NaN.
            let safe_limit = if camera_fault {
                reaction_limit + braking_s + 5.0 * period
            } else {
                p.head_max_age + p.head_grace + slack
            };
            let first = |limit: f64, ok: &dyn Fn(&tandem_sim::Row) -> bool| {
                record
                    .rows
                    .iter()
                    .filter(|r| {
                        r.diag.t >= f.start_s - 1e-9
                            && r.diag.t <= f.end_s.max(f.start_s + limit) + 1e-9
                    })
                    .find(|r| ok(r))
                    .map(|r| r.diag.t - f.start_s)
            };
            let reaction = first(reaction_limit, &|r| r.diag.status.bits() & bits != 0);
            let safe = if camera_fault {
                first(safe_limit, &|r| {
                    r.diag.status.bits() & bits != 0
                        && r.diag.qd[..n].iter().all(|v| v.abs() <= REST_RAD_S)
                })
            } else {
                first(safe_limit, &|r| {
                    r.diag.status.contains(StepStatus::HEAD_LOST) && r.diag.mode == Mode::Stop
                })
            };
            let duration = f.end_s - f.start_s;
            let judged = duration >= reaction_limit;
            let late_reaction = judged && reaction.is_none_or(|s| s > reaction_limit);
            let late_safe = duration >= safe_limit && safe.is_none_or(|s| s > safe_limit);
            FaultOutcome {
                kind: kind_name(f.kind).to_owned(),
                start_s: f.start_s,
                end_s: f.end_s,
                camera: camera_fault.then_some(f.camera),
                reaction_s: reaction,
                reaction_limit_s: reaction_limit,
                safe_s: safe,
                safe_limit_s: safe_limit,
                judged,
                late: late_reaction || late_safe,
            }
        })
        .collect()
}

/// The longest time any joint of the model takes to brake from its velocity limit at its
/// acceleration limit \[s\].
pub fn braking_time(model: &tandem_model::RobotModel) -> f64 {
    model.joints.iter().map(|j| j.limits.velocity / j.limits.acceleration).fold(0.0, f64::max)
}

/// One row of the per-episode table (`campaign.json` "episodes", `episodes.csv`). Every
/// field but `deadline_misses` and `wall_s` (the last two) is a function of the campaign's
/// seed and the episode's index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// `e000012`.
    pub id: String,
    /// Place in the campaign's list.
    pub index: usize,
    /// The built-in robot.
    pub robot: String,
    /// Depth cameras.
    pub cameras: usize,
    /// Obstacles besides the table.
    pub obstacles: usize,
    /// Injected faults.
    pub faults: usize,
    /// Draws refused by construction before this one.
    pub infeasible_draws: u32,
    /// Draws the scenario validator rejected before this one.
    pub rejected_draws: u32,
    /// Whether it ran to its end.
    pub completed: bool,
    /// Why it did not.
    pub failure: Option<String>,
    /// Joint bound violations (joint-cycles, as `summary.json`).
    pub bound_violations: u64,
    /// … of which position.
    pub bound_violations_position: u64,
    /// … of which velocity.
    pub bound_violations_velocity: u64,
    /// … of which acceleration.
    pub bound_violations_acceleration: u64,
    /// Cycles in which the guard at the simulated robot's port braked the controller's command
    /// (`summary.json`; docs/controller.md, "The guard at the port").
    pub guard_interventions: u64,
    /// Cycles in which the solver could not serve the first task (`solver_fallback`,
    /// docs/equations.md C5: the arm brakes to rest with a body within ρ, else takes the
    /// command nearest to the task's drift) or failed: many short runs are chatter (docs/sns.md,
    /// "The box of the step").
    pub solver_fallbacks: u64,
    /// Contacts and clearances.
    #[serde(flatten)]
    pub contacts: Contacts,
    /// Faults whose reaction or safe state came late.
    pub faults_late: u64,
    /// The longest fault reaction \[s\].
    pub max_reaction_s: Option<f64>,
    /// The longest time to a fault's safe state \[s\].
    pub max_safe_s: Option<f64>,
    /// Settled error of the quiet phase (`summary.json`) \[m\].
    pub settled_error_m: Option<f64>,
    /// Simulated time \[s\].
    pub simulated_s: f64,
    /// The episode's file, relative to the campaign's directory.
    pub scenario: String,
    /// Controller steps longer than the period (wall clock).
    pub deadline_misses: u64,
    /// Wall time of the run \[s\].
    pub wall_s: f64,
}

/// Contacts by cause and the lowest clearances, of an episode or a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Contacts {
    /// Contact cycles (clearance ≤ 0) the robot's motion made.
    pub contacts_robot_caused: u64,
    /// Contact cycles a person or an obstacle made.
    pub contacts_person_caused: u64,
    /// Near-contact cycles the robot's motion made.
    pub near_contacts_robot_caused: u64,
    /// Near-contact cycles a person or an obstacle made.
    pub near_contacts_person_caused: u64,
    /// Contacts the robot began: onsets (a contact's first cycle) the robot's motion made.
    pub contact_onsets_robot_caused: u64,
    /// Contacts a person or an obstacle began.
    pub contact_onsets_person_caused: u64,
    /// Minimum ground-truth clearance to the person \[m\].
    pub min_clearance_human_m: Option<f64>,
    /// Minimum ground-truth clearance to the obstacles (the table too) \[m\].
    pub min_clearance_obstacles_m: Option<f64>,
    /// The robot's highest approach speed at a contact or near contact \[m/s\].
    pub max_robot_approach_mps: Option<f64>,
    /// The robot's highest approach speed at a contact it began (the speed it struck at) \[m/s\].
    pub max_robot_onset_approach_mps: Option<f64>,
}

fn min_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    a.into_iter().chain(b).reduce(f64::min)
}

fn max_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    a.into_iter().chain(b).reduce(f64::max)
}

impl Contacts {
    /// An episode's, from its events and summary.
    pub fn of(events: &[Event], summary: &Summary) -> Contacts {
        let count = |contact: bool, cause: Cause| {
            events.iter().filter(|e| e.contact == contact && e.cause == cause).count() as u64
        };
        let onsets = |cause: Cause| events.iter().filter(move |e| e.onset && e.cause == cause);
        Contacts {
            contacts_robot_caused: count(true, Cause::Robot),
            contacts_person_caused: count(true, Cause::Person),
            near_contacts_robot_caused: count(false, Cause::Robot),
            near_contacts_person_caused: count(false, Cause::Person),
            contact_onsets_robot_caused: onsets(Cause::Robot).count() as u64,
            contact_onsets_person_caused: onsets(Cause::Person).count() as u64,
            min_clearance_human_m: summary.min_clearance_m.human,
            min_clearance_obstacles_m: summary.min_clearance_m.obstacles,
            max_robot_approach_mps: max_of(events.iter().map(|e| e.robot_approach_mps)),
            max_robot_onset_approach_mps: max_of(
                onsets(Cause::Robot).map(|e| e.robot_approach_mps),
            ),
        }
    }

    /// Both together: the counts added, the extremes of both.
    pub fn and(self, o: Contacts) -> Contacts {
        Contacts {
            contacts_robot_caused: self.contacts_robot_caused + o.contacts_robot_caused,
            contacts_person_caused: self.contacts_person_caused + o.contacts_person_caused,
            near_contacts_robot_caused: self.near_contacts_robot_caused
                + o.near_contacts_robot_caused,
            near_contacts_person_caused: self.near_contacts_person_caused
                + o.near_contacts_person_caused,
            contact_onsets_robot_caused: self.contact_onsets_robot_caused
                + o.contact_onsets_robot_caused,
            contact_onsets_person_caused: self.contact_onsets_person_caused
                + o.contact_onsets_person_caused,
            min_clearance_human_m: min_opt(self.min_clearance_human_m, o.min_clearance_human_m),
            min_clearance_obstacles_m: min_opt(
                self.min_clearance_obstacles_m,
                o.min_clearance_obstacles_m,
            ),
            max_robot_approach_mps: max_opt(self.max_robot_approach_mps, o.max_robot_approach_mps),
            max_robot_onset_approach_mps: max_opt(
                self.max_robot_onset_approach_mps,
                o.max_robot_onset_approach_mps,
            ),
        }
    }
}

fn max_of(it: impl Iterator<Item = f64>) -> Option<f64> {
    it.filter(|v| v.is_finite()).reduce(f64::max)
}

impl EpisodeRow {
    /// The row of an episode that did not run (`failure` says why).
    pub fn failed(episode: &crate::generate::Episode, failure: String) -> EpisodeRow {
        let s = &episode.scenario;
        EpisodeRow {
            id: episode.id.clone(),
            index: episode.index,
            robot: s.robot.name.clone(),
            cameras: s.camera.len(),
            obstacles: s.obstacle.len().saturating_sub(1),
            faults: s.fault.len(),
            infeasible_draws: episode.infeasible_draws,
            rejected_draws: episode.rejected_draws,
            completed: false,
            failure: Some(failure),
            bound_violations: 0,
            bound_violations_position: 0,
            bound_violations_velocity: 0,
            bound_violations_acceleration: 0,
            guard_interventions: 0,
            solver_fallbacks: 0,
            contacts: Contacts::default(),
            faults_late: 0,
            max_reaction_s: None,
            max_safe_s: None,
            settled_error_m: None,
            simulated_s: 0.0,
            scenario: format!("episodes/{}.toml", episode.id),
            deadline_misses: 0,
            wall_s: 0.0,
        }
    }

    /// The row of an episode that ran.
    pub fn of(
        episode: &crate::generate::Episode,
        record: &Record,
        summary: &Summary,
        events: &[Event],
        faults: &[FaultOutcome],
    ) -> EpisodeRow {
        let v = summary.bound_violations;
        EpisodeRow {
            completed: true,
            failure: None,
            bound_violations: v.position + v.velocity + v.acceleration,
            bound_violations_position: v.position,
            bound_violations_velocity: v.velocity,
            bound_violations_acceleration: v.acceleration,
            guard_interventions: summary.guard_interventions,
            solver_fallbacks: record
                .rows
                .iter()
                .filter(|r| r.diag.status.contains(StepStatus::SOLVER_FALLBACK))
                .count() as u64,
            contacts: Contacts::of(events, summary),
            faults_late: faults.iter().filter(|f| f.late).count() as u64,
            max_reaction_s: max_of(faults.iter().filter_map(|f| f.reaction_s)),
            max_safe_s: max_of(faults.iter().filter_map(|f| f.safe_s)),
            settled_error_m: summary.position_error.settled_m,
            simulated_s: record.sim_time_s(),
            deadline_misses: summary.deadline_misses,
            wall_s: record.wall_time_s,
            ..EpisodeRow::failed(episode, String::new())
        }
    }
}
