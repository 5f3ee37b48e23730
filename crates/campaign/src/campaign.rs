//! A campaign: the plan (profile, seed, episode count, shard), the parallel run, the totals
//! and worst episodes, the files of `DIR/` and the merge of shard outputs.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use tandem_sim::{RunOptions, Summary};

use crate::attribution::{Cause, Event};
use crate::generate::{Episode, episode};
use crate::metrics::{Contacts, EpisodeRow, FaultOutcome, braking_time, fault_outcomes};
use crate::profile::Profile;
use crate::table::TableError;
use crate::{CampaignError, report, table};

/// The `campaign.json` format this build writes.
pub const FORMAT: u32 = 1;
/// Episodes listed per measure among the worst.
pub const WORST: usize = 5;

/// The K-th of M disjoint slices of a campaign's episodes: every index `i` with
/// `i mod M = K − 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1-based slice.
    pub k: usize,
    /// Slices.
    pub m: usize,
}

impl Shard {
    /// Parses `K/M`.
    pub fn parse(text: &str) -> Result<Shard, CampaignError> {
        let bad = || CampaignError::Shard(text.to_owned());
        let (k, m) = text.split_once('/').ok_or_else(bad)?;
        let (k, m): (usize, usize) =
            (k.trim().parse().map_err(|_| bad())?, m.trim().parse().map_err(|_| bad())?);
        if k == 0 || k > m {
            return Err(bad());
        }
        Ok(Shard { k, m })
    }

    /// Whether episode `index` is in this slice.
    pub fn contains(&self, index: usize) -> bool {
        index % self.m == self.k - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.m)
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The distribution.
    pub profile: Profile,
    /// The campaign's seed.
    pub seed: u64,
    /// Episodes of the whole campaign.
    pub episodes: usize,
    /// The slice to run (`None`: all).
    pub shard: Option<Shard>,
}

impl Plan {
    /// The indices this plan runs, in order.
    pub fn indices(&self) -> Vec<usize> {
        (0..self.episodes).filter(|&i| self.shard.is_none_or(|s| s.contains(i))).collect()
    }
}

/// A row of `events.csv`: one contact or near-contact cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRow {
    /// The episode.
    pub episode: String,
    /// Its index.
    pub index: usize,
    /// The event.
    #[serde(flatten)]
    pub event: Event,
}

/// A row of `faults.csv`: one injected fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRow {
    /// The episode.
    pub episode: String,
    /// Its index.
    pub index: usize,
    /// The outcome.
    #[serde(flatten)]
    pub fault: FaultOutcome,
}

/// One episode run: its row, events, faults and file.
#[derive(Debug, Clone)]
pub struct EpisodeRun {
    /// The per-episode figures.
    pub row: EpisodeRow,
    /// Its contacts and near contacts.
    pub events: Vec<EventRow>,
    /// Its faults.
    pub faults: Vec<FaultRow>,
    /// Its scenario file.
    pub toml: String,
}

/// A scenario run through the simulator's code path of `tandem run` (no MCAP, no plots), with
/// its summary, contact events and fault outcomes.
pub struct Evaluation {
    /// The run.
    pub record: tandem_sim::Record,
    /// Its summary (`summary.json`).
    pub summary: Summary,
    /// Its contacts and near contacts.
    pub events: Vec<Event>,
    /// Its faults.
    pub faults: Vec<FaultOutcome>,
}

/// Runs `scenario` and evaluates it (`near_contact_m`: the near-contact threshold).
pub fn evaluate(
    scenario: &tandem_sim::Scenario,
    near_contact_m: f64,
) -> Result<Evaluation, tandem_sim::SimError> {
    let options = RunOptions { keep_frame_every: 0, ..RunOptions::default() };
    let record = tandem_sim::run(scenario, &options)?;
    let world = tandem_sim::World::new(scenario)?;
    let summary = Summary::of(&record);
    let events =
        crate::attribution::events(&world, &record, near_contact_m, &scenario.controller.ee_point);
    let faults = fault_outcomes(scenario, &record, braking_time(&world.model));
    Ok(Evaluation { record, summary, events, faults })
}

/// Generates and runs episode `index` ([`evaluate`]). A run that fails is a row with its
/// failure.
pub fn run_episode(
    profile: &Profile,
    seed: u64,
    index: usize,
) -> Result<EpisodeRun, CampaignError> {
    let ep: Episode = episode(profile, seed, index)?;
    let e = match evaluate(&ep.scenario, profile.near_contact_m) {
        Ok(e) => e,
        Err(err) => {
            let row = EpisodeRow::failed(&ep, err.to_string());
            return Ok(EpisodeRun { row, events: vec![], faults: vec![], toml: ep.toml });
        }
    };
    let row = EpisodeRow::of(&ep, &e.record, &e.summary, &e.events, &e.faults);
    let id = &ep.id;
    Ok(EpisodeRun {
        row,
        events: e
            .events
            .into_iter()
            .map(|event| EventRow { episode: id.clone(), index, event })
            .collect(),
        faults: e
            .faults
            .into_iter()
            .map(|fault| FaultRow { episode: id.clone(), index, fault })
            .collect(),
        toml: ep.toml,
    })
}

/// Where a running campaign is.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Episodes done.
    pub done: usize,
    /// Episodes to run.
    pub total: usize,
    /// Simulated time so far \[s\].
    pub simulated_s: f64,
    /// Wall time so far \[s\].
    pub elapsed_s: f64,
}

/// A campaign's results (a whole one, a shard, or merged shards).
#[derive(Debug, Clone)]
pub struct Campaign {
    /// Profile name.
    pub profile: String,
    /// Profile version.
    pub profile_version: u32,
    /// The seed.
    pub seed: u64,
    /// Episodes of the whole campaign.
    pub episodes_total: usize,
    /// The near-contact threshold \[m\].
    pub near_contact_m: f64,
    /// The slice these results are (`None`: all).
    pub shard: Option<Shard>,
    /// Wall time of the run (merged: the sum over the shards) \[s\].
    pub wall_s: f64,
    /// Per episode, by index.
    pub episodes: Vec<EpisodeRow>,
    /// Contacts and near contacts, by episode.
    pub events: Vec<EventRow>,
    /// Faults, by episode.
    pub faults: Vec<FaultRow>,
    /// The controller's parameters every episode ran with (the profile's `[controller]`).
    pub controller: tandem_control::ControllerParams,
}

/// Runs `plan` on `jobs` threads, writing each episode's scenario file into
/// `DIR/episodes/` as it is generated; `progress` is called after every episode.
pub fn run(
    plan: &Plan,
    jobs: usize,
    dir: &Path,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Campaign, CampaignError> {
    let episodes_dir = dir.join("episodes");
    std::fs::create_dir_all(&episodes_dir).map_err(|e| CampaignError::io(&episodes_dir, e))?;
    let indices = plan.indices();
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let started = Instant::now();
    let mut slots: Vec<Option<Result<EpisodeRun, CampaignError>>> = Vec::new();
    slots.resize_with(indices.len(), || None);
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel();
        for _ in 0..jobs.clamp(1, indices.len().max(1)) {
            let (tx, next, failed, indices) = (tx.clone(), &next, &failed, &indices);
            let profile = &plan.profile;
            s.spawn(move || {
                while !failed.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&index) = indices.get(i) else { break };
                    let run = run_episode(profile, plan.seed, index);
                    if run.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    if tx.send((i, run)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let (mut done, mut simulated) = (0, 0.0);
        for (i, run) in rx {
            if let Ok(r) = &run {
                let path = episodes_dir.join(format!("{}.toml", r.row.id));
                if let Err(e) = std::fs::write(&path, &r.toml) {
                    failed.store(true, Ordering::Relaxed);
                    slots[i] = Some(Err(CampaignError::io(&path, e)));
                    continue;
                }
                simulated += r.row.simulated_s;
            }
            slots[i] = Some(run);
            done += 1;
            progress(&Progress {
                done,
                total: indices.len(),
                simulated_s: simulated,
                elapsed_s: started.elapsed().as_secs_f64(),
            });
        }
    });
    let mut campaign = Campaign {
        profile: plan.profile.name.clone(),
        profile_version: plan.profile.version,
        seed: plan.seed,
        episodes_total: plan.episodes,
        near_contact_m: plan.profile.near_contact_m,
        shard: plan.shard,
        wall_s: started.elapsed().as_secs_f64(),
        episodes: Vec::with_capacity(indices.len()),
        events: Vec::new(),
        faults: Vec::new(),
        controller: plan.profile.controller.clone(),
    };
    let mut missing = false;
    for slot in slots {
        match slot {
            Some(Ok(run)) => {
                campaign.episodes.push(run.row);
                campaign.events.extend(run.events);
                campaign.faults.extend(run.faults);
            }
            Some(Err(e)) => return Err(e),
            None => missing = true,
        }
    }
    if missing {
        return Err(CampaignError::Generate("an episode did not run".into()));
    }
    Ok(campaign)
}

/// The totals of `campaign.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Totals {
    /// Episodes in these results.
    pub episodes: usize,
    /// … that ran to their end.
    pub completed: usize,
    /// … that did not.
    pub failed_to_run: usize,
    /// Joint bound violations (joint-cycles).
    pub bound_violations: u64,
    /// Cycles in which the port's guard braked the controller's command.
    pub guard_interventions: u64,
    /// Cycles in which the solver could not serve the first task (C5: braking, or the
    /// command nearest to its drift while nothing is near), or failed.
    pub solver_fallbacks: u64,
    /// Contacts and clearances.
    #[serde(flatten)]
    pub contacts: Contacts,
    /// Injected faults.
    pub faults: usize,
    /// … long enough to be judged.
    pub faults_judged: usize,
    /// … whose reaction or safe state came late.
    pub faults_late: u64,
    /// Controller steps longer than the period (wall clock).
    pub deadline_misses: u64,
    /// Draws refused by construction.
    pub infeasible_draws: u64,
    /// Draws the scenario validator rejected.
    pub rejected_draws: u64,
    /// Simulated time \[s\].
    pub simulated_s: f64,
    /// Wall time (merged shards: the sum) \[s\].
    pub wall_s: f64,
    /// `simulated_s / wall_s`.
    pub realtime_factor: f64,
}

/// A measure the worst episodes are listed by.
pub struct Measure {
    /// Key in `campaign.json` "worst" and the report.
    pub key: &'static str,
    /// What it is.
    pub title: &'static str,
    /// The value of an episode (`None`: not ranked).
    pub value: fn(&EpisodeRow) -> Option<f64>,
    /// Lowest first (else highest first).
    pub lowest: bool,
}

/// The measures of the worst-episode lists.
pub const MEASURES: &[Measure] = &[
    Measure {
        key: "min_clearance_human_m",
        title: "lowest clearance to the person",
        value: |r| r.contacts.min_clearance_human_m,
        lowest: true,
    },
    Measure {
        key: "min_clearance_obstacles_m",
        title: "lowest clearance to an obstacle",
        value: |r| r.contacts.min_clearance_obstacles_m,
        lowest: true,
    },
    Measure {
        key: "contacts_robot_caused",
        title: "robot-caused contacts",
        value: |r| nonzero(r.contacts.contacts_robot_caused),
        lowest: false,
    },
    Measure {
        key: "contact_onsets_robot_caused",
        title: "contacts begun by the robot",
        value: |r| nonzero(r.contacts.contact_onsets_robot_caused),
        lowest: false,
    },
    Measure {
        key: "near_contacts_robot_caused",
        title: "robot-caused near contacts",
        value: |r| nonzero(r.contacts.near_contacts_robot_caused),
        lowest: false,
    },
    Measure {
        key: "contacts_person_caused",
        title: "person-caused contacts",
        value: |r| nonzero(r.contacts.contacts_person_caused),
        lowest: false,
    },
    Measure {
        key: "solver_fallbacks",
        title: "cycles the solver fell back (C5)",
        value: |r| nonzero(r.solver_fallbacks),
        lowest: false,
    },
    Measure {
        key: "bound_violations",
        title: "joint bound violations",
        value: |r| nonzero(r.bound_violations),
        lowest: false,
    },
    Measure {
        key: "max_robot_approach_mps",
        title: "fastest robot approach at a (near) contact",
        value: |r| r.contacts.max_robot_approach_mps,
        lowest: false,
    },
    Measure {
        key: "faults_late",
        title: "faults late to their safe state",
        value: |r| nonzero(r.faults_late),
        lowest: false,
    },
    Measure {
        key: "max_safe_s",
        title: "longest time to a fault's safe state",
        value: |r| r.max_safe_s,
        lowest: false,
    },
    Measure {
        key: "settled_error_m",
        title: "largest settled error",
        value: |r| r.settled_error_m,
        lowest: false,
    },
    Measure {
        key: "failed_to_run",
        title: "episodes that failed to run",
        value: |r| (!r.completed).then_some(1.0),
        lowest: false,
    },
];

fn nonzero(n: u64) -> Option<f64> {
    (n > 0).then_some(n as f64)
}

impl Campaign {
    /// The totals.
    pub fn totals(&self) -> Totals {
        let e = &self.episodes;
        let sum = |f: fn(&EpisodeRow) -> u64| e.iter().map(f).sum::<u64>();
        let simulated: f64 = e.iter().map(|r| r.simulated_s).sum();
        Totals {
            episodes: e.len(),
            completed: e.iter().filter(|r| r.completed).count(),
            failed_to_run: e.iter().filter(|r| !r.completed).count(),
            bound_violations: sum(|r| r.bound_violations),
            guard_interventions: sum(|r| r.guard_interventions),
            solver_fallbacks: sum(|r| r.solver_fallbacks),
            contacts: e.iter().map(|r| r.contacts).fold(Contacts::default(), Contacts::and),
            faults: self.faults.len(),
            faults_judged: self.faults.iter().filter(|f| f.fault.judged).count(),
            faults_late: sum(|r| r.faults_late),
            deadline_misses: sum(|r| r.deadline_misses),
            infeasible_draws: sum(|r| u64::from(r.infeasible_draws)),
            rejected_draws: sum(|r| u64::from(r.rejected_draws)),
            simulated_s: simulated,
            wall_s: self.wall_s,
            realtime_factor: if self.wall_s > 0.0 { simulated / self.wall_s } else { 0.0 },
        }
    }

    /// The worst episodes by `m` (ties by index), at most [`WORST`].
    pub fn worst(&self, m: &Measure) -> Vec<(&EpisodeRow, f64)> {
        let mut ranked: Vec<(&EpisodeRow, f64)> =
            self.episodes.iter().filter_map(|r| (m.value)(r).map(|v| (r, v))).collect();
        ranked.sort_by(|a, b| {
            let by = if m.lowest { a.1.total_cmp(&b.1) } else { b.1.total_cmp(&a.1) };
            by.then(a.0.index.cmp(&b.0.index))
        });
        ranked.truncate(WORST);
        ranked
    }

    /// Writes `campaign.json`, `episodes.csv`, `events.csv`, `faults.csv`, `report.md` and
    /// the plots into `dir` (the episodes' files are written by [`run`] and [`merge`]).
    pub fn write(&self, dir: &Path) -> Result<Vec<String>, CampaignError> {
        std::fs::create_dir_all(dir).map_err(|e| CampaignError::io(dir, e))?;
        let put = |name: &str, text: String| {
            let path = dir.join(name);
            std::fs::write(&path, text).map_err(|e| CampaignError::io(&path, e))
        };
        let worst: serde_json::Map<String, serde_json::Value> = MEASURES
            .iter()
            .map(|m| (m.key.to_owned(), self.worst(m).iter().map(|(r, _)| r.id.clone()).collect()))
            .collect();
        let json = CampaignJson {
            format: FORMAT,
            seed: self.seed,
            episodes_total: self.episodes_total,
            profile: &self.profile,
            profile_version: self.profile_version,
            near_contact_m: self.near_contact_m,
            shard: self.shard.map(|s| s.to_string()),
            totals: self.totals(),
            worst,
            episodes: &self.episodes,
        };
        let text = serde_json::to_string_pretty(&json).map_err(|e| CampaignError::io(dir, e))?;
        put("campaign.json", text + "\n")?;
        let table_err = |name: &str| {
            let path = dir.join(name).display().to_string();
            move |source: TableError| CampaignError::Table { path, source }
        };
        if let Some(first) = self.episodes.first() {
            put(
                "episodes.csv",
                table::write(&self.episodes, first).map_err(table_err("episodes.csv"))?,
            )?;
        }
        put("events.csv", table_or_header(&self.events, table_err("events.csv"))?)?;
        put("faults.csv", table_or_header(&self.faults, table_err("faults.csv"))?)?;
        let mut files: Vec<String> = ["campaign.json", "episodes.csv", "events.csv", "faults.csv"]
            .map(String::from)
            .to_vec();
        let plots = match report::plots(self, dir) {
            Ok(p) => p,
            Err(e) => {
                tracing::warn!("plots skipped: {e}");
                Vec::new()
            }
        };
        files.extend(plots.iter().flat_map(|(_, s)| [format!("{s}.png"), format!("{s}.svg")]));
        let markdown = report::markdown(self, &plots);
        put("report.html", report::html(&markdown))?;
        put("report.md", markdown)?;
        files.extend(["report.md".into(), "report.html".into()]);
        Ok(files)
    }
}

/// A table, or its header alone when there are no rows (from an empty example row).
fn table_or_header<T: Serialize + Default>(
    rows: &[T],
    err: impl FnOnce(TableError) -> CampaignError,
) -> Result<String, CampaignError> {
    match rows.first() {
        Some(first) => table::write(rows, first).map_err(err),
        None => table::write::<T>(&[], &T::default()).map_err(err),
    }
}

impl Default for EventRow {
    fn default() -> Self {
        EventRow {
            episode: String::new(),
            index: 0,
            event: Event {
                t: 0.0,
                body: String::new(),
                clearance_m: 0.0,
                contact: false,
                onset: false,
                cause: Cause::Person,
                robot_approach_mps: 0.0,
                perceived_m: None,
                link: String::new(),
                point: String::new(),
                point_gap_m: None,
                point_perceived_m: None,
            },
        }
    }
}

impl Default for FaultRow {
    fn default() -> Self {
        FaultRow {
            episode: String::new(),
            index: 0,
            fault: FaultOutcome {
                kind: String::new(),
                start_s: 0.0,
                end_s: 0.0,
                camera: None,
                reaction_s: None,
                reaction_limit_s: 0.0,
                safe_s: None,
                safe_limit_s: 0.0,
                judged: false,
                late: false,
            },
        }
    }
}

/// `campaign.json`.
#[derive(Serialize)]
struct CampaignJson<'a> {
    format: u32,
    seed: u64,
    episodes_total: usize,
    profile: &'a str,
    profile_version: u32,
    near_contact_m: f64,
    shard: Option<String>,
    totals: Totals,
    worst: serde_json::Map<String, serde_json::Value>,
    episodes: &'a [EpisodeRow],
}

/// What `merge` reads back of a shard's `campaign.json`.
#[derive(Deserialize)]
struct ShardJson {
    format: u32,
    seed: u64,
    episodes_total: usize,
    profile: String,
    profile_version: u32,
    near_contact_m: f64,
    totals: ShardTotals,
}

#[derive(Deserialize)]
struct ShardTotals {
    wall_s: f64,
}

fn read_text(path: &Path) -> Result<String, CampaignError> {
    std::fs::read_to_string(path).map_err(|e| CampaignError::io(path, e))
}

fn read_table<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, CampaignError> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    table::read(&read_text(path)?)
        .map_err(|source| CampaignError::Table { path: path.display().to_string(), source })
}

/// Joins the outputs of shards of one campaign (same seed, profile and episode count, no
/// episode twice, every episode present, every episode's file with the same `[controller]`)
/// into the outputs of one run in `out`.
pub fn merge(out: &Path, dirs: &[&Path]) -> Result<Campaign, CampaignError> {
    let mut merged: Option<Campaign> = None;
    let mut sources = Vec::new();
    for dir in dirs {
        let path = dir.join("campaign.json");
        let meta: ShardJson = serde_json::from_str(&read_text(&path)?)
            .map_err(|e| CampaignError::Json { path: path.display().to_string(), source: e })?;
        if meta.format != FORMAT {
            return Err(CampaignError::Merge(format!(
                "{}: format {}",
                path.display(),
                meta.format
            )));
        }
        let episodes: Vec<EpisodeRow> = read_table(&dir.join("episodes.csv"))?;
        let events: Vec<EventRow> = read_table(&dir.join("events.csv"))?;
        let faults: Vec<FaultRow> = read_table(&dir.join("faults.csv"))?;
        sources.extend(episodes.iter().map(|r| (r.index, dir.join(&r.scenario))));
        match &mut merged {
            None => {
                merged = Some(Campaign {
                    profile: meta.profile,
                    profile_version: meta.profile_version,
                    seed: meta.seed,
                    episodes_total: meta.episodes_total,
                    near_contact_m: meta.near_contact_m,
                    shard: None,
                    wall_s: meta.totals.wall_s,
                    episodes,
                    events,
                    faults,
                    controller: Default::default(),
                })
            }
            Some(c) => {
                let same = c.seed == meta.seed
                    && c.profile == meta.profile
                    && c.profile_version == meta.profile_version
                    && c.episodes_total == meta.episodes_total;
                if !same {
                    return Err(CampaignError::Merge(format!(
                        "{} is another campaign (seed {}, profile {} v{}, {} episodes; expected seed {}, profile {} v{}, {} episodes)",
                        dir.display(),
                        meta.seed,
                        meta.profile,
                        meta.profile_version,
                        meta.episodes_total,
                        c.seed,
                        c.profile,
                        c.profile_version,
                        c.episodes_total
                    )));
                }
                c.wall_s += meta.totals.wall_s;
                c.episodes.extend(episodes);
                c.events.extend(events);
                c.faults.extend(faults);
            }
        }
    }
    let mut c = merged.ok_or_else(|| CampaignError::Merge("no shard directories".into()))?;
    c.episodes.sort_by_key(|r| r.index);
    c.events.sort_by_key(|r| r.index);
    c.faults.sort_by_key(|r| r.index);
    let indices: Vec<usize> = c.episodes.iter().map(|r| r.index).collect();
    if let Some(w) = indices.windows(2).find(|w| w[0] == w[1]) {
        return Err(CampaignError::Merge(format!("episode {} is in two shards", w[0])));
    }
    if indices.len() != c.episodes_total || indices.iter().enumerate().any(|(i, &x)| i != x) {
        let missing = (0..c.episodes_total).find(|i| indices.binary_search(i).is_err());
        return Err(CampaignError::Merge(format!(
            "{} of {} episodes (first missing: {missing:?})",
            indices.len(),
            c.episodes_total
        )));
    }
    // One configuration: a profile's `[controller]` table is not in its name or version, so
    // the episodes' own files are compared (shards run with different tables are refused).
    let mut controller: Option<(usize, tandem_control::ControllerParams)> = None;
    for (index, src) in &sources {
        let scenario = tandem_sim::Scenario::load(src)
            .map_err(|e| CampaignError::Merge(format!("{}: {e}", src.display())))?;
        match &controller {
            None => controller = Some((*index, scenario.controller)),
            Some((first, params)) if *params != scenario.controller => {
                return Err(CampaignError::Merge(format!(
                    "{}: its [controller] differs from episode {first}'s (shards run with different controller tables)",
                    src.display()
                )));
            }
            Some(_) => {}
        }
    }
    if let Some((_, params)) = controller {
        c.controller = params;
    }
    let episodes_dir = out.join("episodes");
    std::fs::create_dir_all(&episodes_dir).map_err(|e| CampaignError::io(&episodes_dir, e))?;
    for (index, src) in sources {
        let dst = out.join(&c.episodes[index].scenario);
        if src != dst {
            std::fs::copy(&src, &dst).map_err(|e| CampaignError::io(&src, e))?;
        }
    }
    Ok(c)
}
