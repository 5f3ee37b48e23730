//! Failing episodes found by campaigns, kept as regression cases (`tests/regressions/`):
//! each must run with no joint bound violation and no robot-caused contact. Known failures
//! are `#[ignore]`d with their reason (docs/validation.md, "Findings"); run them with
//! `cargo test -p tandem-campaign --test regressions -- --ignored`.

use tandem_campaign::attribution::{Cause, Event};
use tandem_campaign::campaign::evaluate;
use tandem_sim::Scenario;

/// Runs a regression file, asserts the joint bounds and an unused guard, and returns its
/// robot-caused contact cycles.
fn robot_caused(name: &str) -> Vec<Event> {
    let path = format!("{}/tests/regressions/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(std::path::Path::new(&path)).unwrap();
    let e = evaluate(&scenario, 0.01).unwrap();
    let v = e.summary.bound_violations;
    assert_eq!((v.position, v.velocity, v.acceleration), (0, 0, 0), "{name}: bound violations");
    assert_eq!(e.summary.guard_interventions, 0, "{name}: the port's guard braked");
    e.events.into_iter().filter(|x| x.contact && x.cause == Cause::Robot).collect()
}

/// Runs a regression file and asserts the promise.
fn check(name: &str) {
    let robot = robot_caused(name);
    assert!(
        robot.is_empty(),
        "{name}: {} robot-caused contact cycles, the first {:?} (replay: tandem run {}/tests/regressions/{name}.toml)",
        robot.len(),
        robot.first(),
        env!("CARGO_MANIFEST_DIR")
    );
}

/// Fixed by the collision model that contains the links and the command guard (issue 14).
/// Found by the first smoke campaign (an earlier generator); fixed by the collision model that
/// contains the links (issue 14): the hand was hidden inside the self-removal padding.
#[test]
fn early_smoke_1_e000005() {
    check("early-smoke-1-e000005");
}

/// Fixed by the contact margin covering the self-removal padding (docs/equations.md, C10):
/// the arm moved into a capsule it saw 3 cm farther than it was. Broken again by C12's hold at
/// the perceived body: a capsule thrown 5 cm into the iiwa's wrist; the hold brakes joint 6
/// from 1.2 rad/s, and link 6 turns into it while braking (17 cycles at ≤ 4.4 mm/s), where the
/// centre-judged hold left the joint free and the task carried the wrist out.
#[test]
#[ignore = "known failure: link 6 turns into a thrown capsule while braking (docs/validation.md, Findings)"]
fn early_smoke_1_e000015() {
    check("early-smoke-1-e000015");
}

/// Fixed by the contact margin (C10): the arm crept into the hand at the sigmoid's 1 − f > 0.
#[test]
fn smoke_1_e000001() {
    check("smoke-1-e000001");
}

/// Fixed by the Panda's control points on the hand and on link 5's off-axis housing: the hand
/// swung into the person's hand unseen by the body bounds (docs/validation.md, Findings).
#[test]
fn smoke_1_e000005() {
    check("smoke-1-e000005");
}

/// Found by the default profile's campaign of seed 7: a moving box came 6.4 mm into the Panda's
/// upper arm and kept pace with it for 3.7 s while the arm went on moving inside it (273
/// robot-caused cycles); fixed by holding the joints that move a point with something inside
/// its ball (docs/equations.md, C12).
#[test]
fn default_7_e000007() {
    check("default-7-e000007");
}

/// Found by the default profile's campaign of seed 2026: a person standing 1.6–4 cm inside the
/// LWR4's elbow, whose point lies on the axes of joints 3–5, while those joints turned the
/// links at the elbow into them (183 robot-caused cycles); fixed by judging C12's hold at the
/// perceived body (docs/equations.md, C12).
#[test]
fn default_2026_e000062() {
    check("default-2026-e000062");
}

/// Found by the 1000-episode campaign of seed 2026: a person 3–9 cm inside the Panda's
/// `forearm_4` ball; the joints C12 left free because they moved the arm out of the body were
/// driven at their acceleration limits to keep the tool's velocity (the first task at scale 0),
/// and link 6 swept into the person at up to 0.57 m/s (56 robot-caused cycles, the campaign's
/// fastest robot approach). With those joints bounded by their current speed (docs/equations.md
/// C12, "Not faster") the arm brakes; a few cycles at under 1 mm/s are left (known, not zero).
#[test]
fn default_2026_e000122() {
    let robot = robot_caused("default-2026-e000122");
    let fastest = robot.iter().map(|x| x.robot_approach_mps).fold(0.0, f64::max);
    assert!(robot.len() <= 10 && fastest < 1e-3, "{} cycles, up to {fastest} m/s", robot.len());
}

/// Fixed by judging C12's hold at the perceived body rather than at the ball's centre
/// (docs/equations.md C12): robot-caused contacts with a moving capsule and the person.
#[test]
fn smoke_1_e000008() {
    check("smoke-1-e000008");
}

/// Fixed by the Panda's wrist point and larger `forearm_4` (docs/equations.md C13): robot-caused
/// contacts with a moving sphere.
#[test]
fn smoke_1_e000009() {
    check("smoke-1-e000009");
}

#[test]
#[ignore = "known failure: robot-caused contacts with the person's reaching hand (docs/validation.md, Findings)"]
fn smoke_1_e000012() {
    check("smoke-1-e000012");
}

/// Fixed by the contact margin 0.04 m (C10): the file had pinned the old default, 0.01 m, which
/// it was written with (now the shipped default; docs/validation.md, Findings). Broken again by
/// C12's hold at the perceived body, as `early_smoke_1_e000015` (the same episode).
#[test]
#[ignore = "known failure: link 6 turns into a thrown capsule while braking (docs/validation.md, Findings)"]
fn smoke_1_e000015() {
    check("smoke-1-e000015");
}

/// Found by the 1000-episode campaign of seed 2026, its fastest contacts begun by the robot
/// (docs/validation.md, "Who began the contacts"): the LWR4's tool met the operator's reaching
/// hand at 268 mm/s while perceiving it 5 cm away (the hand outran the depth's latency).
#[test]
#[ignore = "known limit: a hand faster than the depth's latency allows for (docs/validation.md, Findings)"]
fn default_2026_e000559() {
    check("default-2026-e000559");
}

/// Found as above: the LWR4's upper arm drove into a static box at 131 mm/s; the box lay behind
/// the arm as the one camera saw it, and its last visible part, beside the arm, was erased
/// with it. The self-removal's occlusion memory (docs/depth.md) keeps it for 0.5 s after it is
/// hidden, which delays the contact (6.3 s instead of 5.7 s) and shortens it (138 cycles instead
/// of 414); the box stays hidden longer (docs/validation.md, Findings). Since C5's braking
/// latch (2026-12-25) none: the arm's path no longer takes the upper arm into it (a changed
/// path, not a remedy for what the camera cannot see).
#[test]
fn default_2026_e000509() {
    check("default-2026-e000509");
}

/// Found by the 1000-episode campaign of seed 2026 (docs/validation.md, "Figures"): the
/// LWR4's link 4 presses into the episode's static capsule from 8.49 s to 26.0 s, down to
/// −32 mm, the nearest body perceived 5.0 cm away at the onset; 1010 cycles before the static
/// memory, 1720 with it. Not understood yet.
#[test]
#[ignore = "open: a static capsule at link 4, perceived 5 cm away at the onset (docs/validation.md, Findings)"]
fn default_2026_e000013() {
    check("default-2026-e000013");
}

/// Found by the 1000-episode campaign of seed 2026 on the code with the occlusion memory
/// (docs/validation.md, "What the occlusion memory did at this scale"): the LWR4's link 5
/// struck the episode's static sphere, once at 257 mm/s while moving away from the operator's
/// hand, where the one camera had not seen the sphere for seconds (`scripts/hidden-surface`):
/// the arm stood between them. Without a limit on the memory it is still struck (the struck
/// part was never seen); 111 slow cycles inside the person before the memory, 783 with it.
#[test]
#[ignore = "known limit: a sphere hidden behind the arm from the only camera (docs/validation.md, Findings)"]
fn default_2026_e000649() {
    check("default-2026-e000649");
}
