//! Episode generation: a function of (seed, index), valid files, and the profile's coverage.

use std::collections::BTreeSet;

use tandem_campaign::Profile;
use tandem_campaign::generate::episode;
use tandem_control::Mode;
use tandem_sim::Scenario;
use tandem_sim::scenario::HandSpec;

#[test]
fn an_episode_is_a_function_of_seed_and_index_and_replays_from_its_file() {
    let p = Profile::resolve("default").unwrap();
    let a = episode(&p, 7, 3).unwrap();
    assert_eq!(a.toml, episode(&p, 7, 3).unwrap().toml);
    assert_ne!(a.toml, episode(&p, 7, 4).unwrap().toml);
    assert_ne!(a.toml, episode(&p, 8, 3).unwrap().toml);
    let back = Scenario::from_toml_str(&a.toml, "e.toml").unwrap();
    assert_eq!(back.to_toml().unwrap(), a.scenario.to_toml().unwrap());
    assert_eq!(a.id, "e000003");
}

/// A profile's `[controller]` table reaches every episode's file and changes nothing drawn.
#[test]
fn the_profiles_controller_table_is_the_episodes_controller() {
    let default = Profile::resolve("default").unwrap();
    let text = tandem_campaign::profile::BUILTIN[0].1;
    let p =
        Profile::from_toml_str(&format!("{text}\n[controller]\ncontact_margin = 0.1\n"), "p.toml")
            .unwrap();
    for index in 0..4 {
        let (a, b) = (episode(&default, 7, index).unwrap(), episode(&p, 7, index).unwrap());
        assert_eq!(a.scenario.controller.contact_margin, 0.04);
        assert_eq!(b.scenario.controller.contact_margin, 0.1);
        assert!(a.toml.contains("\ncontact_margin = 0.04\n"));
        assert_eq!(a.toml.replace("\ncontact_margin = 0.04\n", "\ncontact_margin = 0.1\n"), b.toml);
    }
}

#[test]
fn the_default_profile_covers_what_it_promises() {
    let p = Profile::resolve("default").unwrap();
    let (mut robots, mut cameras, mut faults, mut shapes) =
        (BTreeSet::new(), BTreeSet::new(), BTreeSet::new(), BTreeSet::new());
    let (mut moving, mut two_hands, mut bursts, mut overlaps, mut quiet) = (0, 0, 0, 0, 0);
    let (mut circle, mut stop, mut theta) = (0, 0, 0);
    let mut redrawn = 0;
    let n = 150;
    for i in 0..n {
        let e = episode(&p, 1, i).unwrap();
        redrawn += e.infeasible_draws + e.rejected_draws;
        let s = &e.scenario;
        assert!((30.0..=45.0).contains(&s.duration_s));
        robots.insert(s.robot.name.clone());
        cameras.insert(s.camera.len());
        for f in &s.fault {
            faults.insert(format!("{:?}", f.kind));
        }
        overlaps += s.fault.windows(2).filter(|w| w[1].start_s < w[0].end_s).count();
        for o in &s.obstacle[1..] {
            shapes.insert(if o.cuboid.is_some() {
                "box"
            } else if o.capsule.is_some() {
                "capsule"
            } else {
                "sphere"
            });
            moving += usize::from(!o.path.is_empty());
        }
        two_hands += s
            .operator
            .keyframe
            .iter()
            .filter(|k| {
                matches!(k.right_hand, Some(HandSpec::Point(_)))
                    && matches!(k.left_hand, Some(HandSpec::Point(_)))
            })
            .count();
        bursts += s.mode_change.windows(2).filter(|w| w[1].t - w[0].t <= 0.5).count();
        circle += s.mode_change.iter().filter(|m| m.mode == Some(Mode::Circle)).count();
        stop += s.mode_change.iter().filter(|m| m.mode == Some(Mode::Stop)).count();
        theta += s.mode_change.iter().filter(|m| m.theta_d_deg.is_some()).count();
        let last_key = s.operator.keyframe.last().unwrap().t;
        quiet += usize::from(s.duration_s - last_key >= 16.0);
    }
    assert_eq!(robots.len(), 3, "{robots:?}");
    assert_eq!(cameras, BTreeSet::from([1, 2, 3]));
    assert_eq!(faults.len(), 4, "{faults:?}");
    assert_eq!(shapes.len(), 3, "{shapes:?}");
    for (what, count) in [
        ("moving obstacles", moving),
        ("two-hand reaches", two_hands),
        ("menu bursts", bursts),
        ("overlapping faults", overlaps),
        ("quiet tails", quiet),
        ("circle", circle),
        ("stop", stop),
        ("θ_d changes", theta),
    ] {
        assert!(count >= 5, "{what}: {count} in {n} episodes");
    }
    // Redraws happen, and stay rare.
    assert!(redrawn < 3 * n as u32, "{redrawn} redraws for {n} episodes");
}
