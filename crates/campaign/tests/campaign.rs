//! A small campaign (CI): 16 short episodes of the smoke profile, J = 2, with no bound
//! violation and no robot-caused contact outside the known failures; the first 4 episodes from
//! J = 1 in two shards, merged, give the same per-episode table, events and faults byte for byte.

use std::path::{Path, PathBuf};

use tandem_campaign::campaign::{self, Progress};
use tandem_campaign::{Plan, Profile, Shard};

/// The smoke episodes of seed 1 with robot-caused contacts: known failures of the controller
/// (tests/regressions/smoke-1-<id>.toml, docs/validation.md "Findings").
const KNOWN_ROBOT_CAUSED: &[&str] = &["e000012", "e000015"];

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tandem-campaign-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn plan(episodes: usize, shard: Option<Shard>) -> Plan {
    Plan { profile: Profile::resolve("smoke").unwrap(), seed: 1, episodes, shard }
}

/// The lines of a table with index < `count`, without the columns from `deadline_misses` on
/// (wall-clock figures), or whole for tables without them.
fn deterministic(path: &Path, count: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let cols: Vec<&str> = header.split(',').collect();
    let cut = cols.iter().position(|c| *c == "deadline_misses").unwrap_or(cols.len());
    let index_col = cols.iter().position(|c| *c == "index").unwrap();
    let mut out = cols[..cut].join(",") + "\n";
    for l in lines {
        // No quoted commas in these tables' first columns up to the cut (ids, names, numbers).
        let cells: Vec<&str> = l.split(',').collect();
        if cells[index_col].parse::<usize>().unwrap() < count {
            out += &(cells[..cut.min(cells.len())].join(",") + "\n");
        }
    }
    out
}

#[test]
fn a_small_campaign_is_safe_and_the_same_for_any_jobs_and_shards() {
    let whole = dir("whole");
    let mut seen = 0;
    let c = campaign::run(&plan(16, None), 2, &whole, &mut |p: &Progress| seen = p.done).unwrap();
    assert_eq!(seen, 16);
    c.write(&whole).unwrap();
    let t = c.totals();
    // Every episode runs to its end without a joint bound violation.
    let bad: Vec<String> = c
        .episodes
        .iter()
        .filter(|r| !r.completed || r.bound_violations > 0)
        .map(|r| {
            format!(
                "{} ({:?}): {} violations — tandem run {}",
                r.id,
                r.failure,
                r.bound_violations,
                whole.join(&r.scenario).display()
            )
        })
        .collect();
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!((t.episodes, t.completed, t.bound_violations), (16, 16, 0));
    // The controller's own commands never needed the port's guard.
    assert_eq!(t.guard_interventions, 0);
    // No robot-caused contact but in the known failures, kept in tests/regressions/ (their
    // `#[ignore]`d tests say why): a new one fails here, and so does a fixed one (then remove
    // it from this list and un-ignore its regression test).
    let robot_caused: Vec<&str> = c
        .episodes
        .iter()
        .filter(|r| r.contacts.contacts_robot_caused > 0)
        .map(|r| r.id.as_str())
        .collect();
    assert_eq!(robot_caused, KNOWN_ROBOT_CAUSED, "episodes with robot-caused contacts");
    // A contact the robot began is one of its robot-caused cycles; every contact has one onset.
    for r in &c.episodes {
        let k = &r.contacts;
        assert!(k.contact_onsets_robot_caused <= k.contacts_robot_caused, "{}", r.id);
        assert!(
            k.contact_onsets_robot_caused + k.contact_onsets_person_caused
                <= k.contacts_robot_caused + k.contacts_person_caused,
            "{}",
            r.id
        );
        let any = k.contacts_robot_caused + k.contacts_person_caused > 0;
        assert_eq!(any, k.contact_onsets_robot_caused + k.contact_onsets_person_caused > 0);
    }
    assert!(t.simulated_s >= 16.0 * 4.0);
    // Every injected fault reached its documented reaction and safe state in time.
    assert!(t.faults_judged > 0, "no fault judged");
    assert_eq!(t.faults_late, 0, "faults late to their safe state (faults.csv)");
    for f in ["campaign.json", "episodes.csv", "events.csv", "faults.csv", "report.md"] {
        assert!(whole.join(f).exists(), "{f}");
    }
    // The same report as a page: its totals table and its plots.
    let page = std::fs::read_to_string(whole.join("report.html")).unwrap();
    assert!(page.contains("<td>joint bound violations (joint-cycles)</td>"), "report.html");
    assert!(page.contains("<img src=\"min_clearance.png\""), "report.html");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("campaign.json")).unwrap())
            .unwrap();
    for key in ["format", "seed", "profile", "totals", "episodes"] {
        assert!(json.get(key).is_some(), "{key}");
    }
    for key in [
        "episodes",
        "completed",
        "failed_to_run",
        "bound_violations",
        "guard_interventions",
        "solver_fallbacks",
        "contacts_robot_caused",
        "contacts_person_caused",
        "near_contacts_robot_caused",
        "near_contacts_person_caused",
        "contact_onsets_robot_caused",
        "contact_onsets_person_caused",
        "min_clearance_human_m",
        "min_clearance_obstacles_m",
        "deadline_misses",
        "simulated_s",
        "wall_s",
    ] {
        assert!(json["totals"].get(key).is_some(), "totals.{key}");
    }
    let first = &json["episodes"][0];
    for key in [
        "id",
        "robot",
        "cameras",
        "bound_violations",
        "contacts_robot_caused",
        "min_clearance_human_m",
        "scenario",
    ] {
        assert!(first.get(key).is_some(), "episodes[0].{key}");
    }
    // Every episode's file is there and is the scenario that ran.
    for r in &c.episodes {
        tandem_sim::Scenario::load(&whole.join(&r.scenario)).unwrap();
    }

    // The first 4 episodes again: J = 1, two shards, merged.
    let (a, b, merged) = (dir("shard1"), dir("shard2"), dir("merged"));
    for (k, d) in [(1, &a), (2, &b)] {
        let s = campaign::run(&plan(4, Some(Shard { k, m: 2 })), 1, d, &mut |_| {}).unwrap();
        assert_eq!(s.episodes.len(), 2);
        s.write(d).unwrap();
    }
    let m = campaign::merge(&merged, &[&a, &b]).unwrap();
    m.write(&merged).unwrap();
    for table in ["episodes.csv", "events.csv", "faults.csv"] {
        assert_eq!(
            deterministic(&merged.join(table), 4),
            deterministic(&whole.join(table), 4),
            "{table}"
        );
    }
    for r in &m.episodes {
        assert_eq!(
            std::fs::read(merged.join(&r.scenario)).unwrap(),
            std::fs::read(whole.join(&r.scenario)).unwrap()
        );
    }
    // A shard twice is refused.
    assert!(campaign::merge(&dir("twice"), &[&a, &a]).is_err());
    // So is a shard whose episodes ran another controller configuration.
    let r = &m.episodes[1];
    let file = b.join(&r.scenario);
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("\ncontact_margin = 0.04\n"), "{}", r.scenario);
    std::fs::write(&file, text.replace("\ncontact_margin = 0.04\n", "\ncontact_margin = 0.1\n"))
        .unwrap();
    let e = campaign::merge(&dir("mixed"), &[&a, &b]).unwrap_err().to_string();
    assert!(e.contains("[controller] differs"), "{e}");
    // An episode file that is no scenario is refused by name, not copied.
    let broken = a.join(&m.episodes[0].scenario);
    let kept = std::fs::read_to_string(&broken).unwrap();
    std::fs::write(&broken, "format = 1\n[controller\n").unwrap();
    let e = campaign::merge(&dir("mixed"), &[&a, &b]).unwrap_err().to_string();
    assert!(e.contains(&m.episodes[0].scenario.replace("episodes/", "")), "{e}");
    std::fs::write(&broken, kept).unwrap();
    // With every file so, the merge is one campaign of that configuration, and says so.
    for r in &m.episodes {
        let file = if r.index % 2 == 0 { a.join(&r.scenario) } else { b.join(&r.scenario) };
        let text = std::fs::read_to_string(&file).unwrap();
        std::fs::write(
            &file,
            text.replace("\ncontact_margin = 0.04\n", "\ncontact_margin = 0.1\n"),
        )
        .unwrap();
    }
    let m2 = campaign::merge(&dir("mixed"), &[&a, &b]).unwrap();
    assert_eq!(m2.controller.contact_margin, 0.1);
    let report = tandem_campaign::report::markdown(&m2, &[]);
    assert!(report.contains("Controller: `contact_margin` = 0.1 (shipped 0.04)."), "{report}");
    assert!(
        tandem_campaign::report::markdown(&m, &[]).contains("Controller: the shipped parameters.")
    );
    for d in [whole, a, b, merged, dir("mixed")] {
        let _ = std::fs::remove_dir_all(d);
    }
}
