//! The attribution rule on constructed cases (robot into a static box: robot-caused, deeper
//! and deeper; a box thrown at a robot at rest: person-caused; an arm moving inside a contact
//! without reducing the clearance: not the cause; a robot deepening a contact a box began: a
//! contact the box began), and the recomputed ground truth against the simulator's own.

use tandem_campaign::attribution::{Cause, Event, GroundTruth, RESOLUTION_M, events};
use tandem_campaign::metrics::Contacts;
use tandem_control::Diagnostics;
use tandem_model::{KinematicsData, forward_kinematics};
use tandem_sim::geometry::Solid;
use tandem_sim::world::{BODY_PARTS, shape_solid};
use tandem_sim::{Record, Row, Scenario, World};

const PERIOD: f64 = 0.005;

/// An LWR4 at the paper's start, no camera, the operator far away, and `obstacle` (a TOML
/// `[[obstacle]]` table).
fn scenario(obstacle: &str) -> Scenario {
    let text = format!(
        r#"format = 1
name = "attribution"
duration_s = 2.0
[robot]
name = "lwr4"
q0_deg = [0.0, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0]
[tracker]
sensor_position = [3.0, 2.0, 0.9]
[[operator.keyframe]]
t = 0.0
position = [3.0, 3.0]
look_at = [0.4, 0.0, 0.5]
{obstacle}
"#
    );
    Scenario::from_toml_str(&text, "attribution.toml").unwrap()
}

fn q0() -> Vec<f64> {
    [0.0f64, -20.0, 0.0, 90.0, 0.0, -40.0, 0.0].iter().map(|d| d.to_radians()).collect()
}

/// The midpoint of the moving link farthest from the base's axis, with the robot at `q`.
fn far_link_point(world: &World, q: &[f64]) -> [f64; 3] {
    let model = &world.model;
    let mut kin = KinematicsData::new(model);
    forward_kinematics(model, &mut kin, q, &vec![0.0; q.len()]).unwrap();
    let p = world
        .moving_shapes
        .iter()
        .map(|&i| {
            let (a, b, _) = kin.collision_world(model, i).segment();
            (a.coords + b.coords) * 0.5
        })
        .max_by(|a, b| a.xy().norm().total_cmp(&b.xy().norm()))
        .unwrap();
    [p.x, p.y, p.z]
}

/// A record of the robot following `q(t)` (no controller), with the ground truth as the
/// simulator records it.
fn record(scenario: &Scenario, world: &World, steps: usize, q: impl Fn(f64) -> Vec<f64>) -> Record {
    let model = &world.model;
    let n = model.dof();
    let mut rec = Record::new(scenario, world, steps, steps as f64 * PERIOD);
    let mut truth = GroundTruth::new(world);
    for k in 0..steps {
        let t = k as f64 * PERIOD;
        let mut row = Row::new(&Diagnostics { n, ..Diagnostics::default() });
        row.diag.t = t;
        let qt = q(t);
        row.diag.q[..n].copy_from_slice(&qt);
        let gt = truth.at(&qt, t).to_vec();
        rec.gt_row_mut(k).copy_from_slice(&gt);
        rec.push(row);
    }
    rec
}

/// A 10 cm box named `name` centred where the far link is with joint 1 at 45° (moved by the
/// TOML `path` array `path`, empty: static), its scenario and world.
fn box_at_45(name: &str, path: &str) -> (Scenario, World) {
    let probe = scenario("");
    let world = World::new(&probe).unwrap();
    let mut q45 = q0();
    q45[0] = 45f64.to_radians();
    let c = far_link_point(&world, &q45);
    let s = scenario(&format!(
        "[[obstacle]]\nname = \"{name}\"\nbox = {{ center = [{}, {}, {}], half_extents = [0.05, 0.05, 0.05] }}\npath = [{path}]\n",
        c[0], c[1], c[2]
    ));
    let world = World::new(&s).unwrap();
    (s, world)
}

/// The robot driven into a static box: the box sits where the far link is with joint 1 at 45°;
/// joint 1 turns from 0 to 45°.
fn driven_into_a_box() -> (World, Record) {
    let (s, world) = box_at_45("box", "");
    let steps = 300;
    let rec = record(&s, &world, steps, |t| {
        let mut q = q0();
        q[0] = 45f64.to_radians() * (t / ((steps - 1) as f64 * PERIOD));
        q
    });
    (world, rec)
}

#[test]
fn a_robot_driven_into_a_static_box_is_robot_caused() {
    let (world, rec) = driven_into_a_box();
    let ev = events(&world, &rec, 0.01, "tool_tip");
    assert!(ev.iter().any(|e| e.contact), "no contact: {ev:?}");
    assert!(ev.iter().any(|e| !e.contact), "no near contact before the contact");
    for e in &ev {
        assert_eq!(e.body, "box");
        assert_eq!(e.cause, Cause::Robot, "{e:?}");
        assert!(e.robot_approach_mps > -RESOLUTION_M / PERIOD, "{e:?}");
    }
    // The robot's own motion closes the gap (≈ the link's speed along it), and inside the box
    // it goes on deepening the overlap, which the signed clearance resolves.
    assert!(ev.iter().all(|e| e.robot_approach_mps > RESOLUTION_M / PERIOD), "{ev:?}");
    let deepest = ev.iter().map(|e| e.clearance_m).fold(f64::INFINITY, f64::min);
    // At the box's centre the axis is 0.05 m below every face: deeper than the radius alone.
    assert!(deepest < -0.05, "the link's axis ends at the box's centre: {deepest} m");
    // Nothing before the arm came within the threshold: the first event's clearance is < 1 cm
    // and the cycle before it was clear.
    let first = (ev[0].t / PERIOD).round() as usize;
    assert!(rec.gt_row(first - 1)[1] >= 0.01);
    // One contact, begun by the robot at its first contact cycle, at the link's speed.
    let onsets: Vec<&Event> = ev.iter().filter(|e| e.onset).collect();
    let first_contact = ev.iter().find(|e| e.contact).unwrap();
    assert_eq!(onsets, [first_contact]);
    let c = Contacts::of(&ev, &tandem_sim::Summary::of(&rec));
    assert_eq!((c.contact_onsets_robot_caused, c.contact_onsets_person_caused), (1, 0));
    assert_eq!(c.max_robot_onset_approach_mps, Some(first_contact.robot_approach_mps));
    assert!(first_contact.robot_approach_mps > 0.01, "{first_contact:?}");
}

#[test]
fn a_box_thrown_at_a_robot_at_rest_is_person_caused() {
    let probe = scenario("");
    let world = World::new(&probe).unwrap();
    let c = far_link_point(&world, &q0());
    // From 1 m above the link down onto it in 0.5 s, held there.
    let s = scenario(&format!(
        "[[obstacle]]\nname = \"thrown\"\nbox = {{ center = [{}, {}, {}], half_extents = [0.05, 0.05, 0.05] }}\npath = [ {{ t = 0.5, offset = [0.0, 0.0, 1.0] }}, {{ t = 1.0, offset = [0.0, 0.0, 0.0] }} ]\n",
        c[0], c[1], c[2]
    ));
    let world = World::new(&s).unwrap();
    let rec = record(&s, &world, 300, |_| q0());
    let ev = events(&world, &rec, 0.01, "tool_tip");
    assert!(ev.iter().filter(|e| e.contact).count() > 10, "{ev:?}");
    for e in &ev {
        assert_eq!(e.body, "thrown");
        assert_eq!(e.cause, Cause::Person, "{e:?}");
        assert_eq!(e.robot_approach_mps, 0.0);
    }
    // The same with the arm "at rest" the way a controller's rounding leaves it: every joint
    // alternating by 10⁻¹² rad, which changes no clearance by more than RESOLUTION_M.
    let jitter = record(&s, &world, 300, |t| {
        let sign = if ((t / PERIOD).round() as usize).is_multiple_of(2) { 1.0 } else { -1.0 };
        q0().iter().map(|q| q + sign * 1e-12).collect()
    });
    let ev = events(&world, &jitter, 0.01, "tool_tip");
    assert!(ev.iter().filter(|e| e.contact).count() > 10, "{ev:?}");
    assert!(ev.iter().all(|e| e.cause == Cause::Person), "{ev:?}");
    // One contact, which the box began.
    let c = Contacts::of(&ev, &tandem_sim::Summary::of(&jitter));
    assert_eq!((c.contact_onsets_robot_caused, c.contact_onsets_person_caused), (0, 1));
    assert_eq!(c.max_robot_onset_approach_mps, None);
}

/// A box thrown onto an arm at rest, which then turns deeper into it: the cycles of the turn
/// are robot-caused, the contact is the box's (its onset is person-caused).
#[test]
fn a_robot_deepening_a_contact_a_box_began_did_not_begin_it() {
    // From 1 m above the link's place at 45° down onto it by t = 1 s, held there; the arm at
    // 40° until 1.2 s, then turning to 45° by 1.5 s.
    let (s, world) = box_at_45(
        "thrown",
        "{ t = 0.5, offset = [0.0, 0.0, 1.0] }, { t = 1.0, offset = [0.0, 0.0, 0.0] }",
    );
    let rec = record(&s, &world, 300, |t| {
        let mut q = q0();
        q[0] = (40.0 + 5.0 * ((t - 1.2) / 0.3).clamp(0.0, 1.0)).to_radians();
        q
    });
    let ev = events(&world, &rec, 0.01, "tool_tip");
    let robot = ev.iter().filter(|e| e.contact && e.cause == Cause::Robot).count();
    assert!(robot > 10, "the turn deepens the contact: {ev:?}");
    assert!(
        ev.iter()
            .filter(|e| e.contact)
            .all(|e| e.t < 1.2 + PERIOD / 2.0 || e.cause == Cause::Robot)
    );
    let onsets: Vec<&Event> = ev.iter().filter(|e| e.onset).collect();
    assert_eq!(onsets.len(), 1, "one contact: {onsets:?}");
    assert!(onsets[0].t <= 1.0 && onsets[0].cause == Cause::Person, "{:?}", onsets[0]);
    let totals = Contacts::of(&ev, &tandem_sim::Summary::of(&rec));
    assert_eq!(totals.contacts_robot_caused, robot as u64);
    assert_eq!((totals.contact_onsets_robot_caused, totals.contact_onsets_person_caused), (0, 1));
}

/// A robot that moves in contact without reducing the clearance — here turning about its base
/// axis inside a sphere centred on that axis, which leaves every distance as it is — is not the
/// cause: the rule is "the robot's motion reduced the clearance", not "the robot moved".
#[test]
fn an_arm_turning_inside_a_sphere_on_its_axis_is_not_the_cause() {
    let probe = scenario("");
    let world = World::new(&probe).unwrap();
    let model = &world.model;
    let mut kin = KinematicsData::new(model);
    forward_kinematics(model, &mut kin, &q0(), &vec![0.0; q0().len()]).unwrap();
    let o = kin.shoulder(model);
    assert!(o.xy().norm() < 1e-12, "the LWR4's shoulder is on its base axis: {o:?}");
    let s = scenario(&format!(
        "[[obstacle]]\nname = \"ball\"\nsphere = {{ center = [0.0, 0.0, {}], radius = 0.12 }}\n",
        o.z
    ));
    let world = World::new(&s).unwrap();
    let rec = record(&s, &world, 300, |t| {
        let mut q = q0();
        q[0] = 0.5 * t;
        q
    });
    let ev = events(&world, &rec, 0.01, "tool_tip");
    assert!(ev.iter().filter(|e| e.contact).count() == 300, "in contact throughout: {ev:?}");
    // One contact, there from the run's first cycle.
    assert!(ev[0].onset && ev.iter().filter(|e| e.onset).count() == 1, "{:?}", &ev[..2]);
    for e in &ev {
        assert_eq!(e.cause, Cause::Person, "{e:?}");
        assert!(e.robot_approach_mps.abs() < RESOLUTION_M / PERIOD, "{e:?}");
    }
}

#[test]
fn the_recomputed_ground_truth_is_the_simulators() {
    // A shipped scenario's first second, run by the simulator: recomputing every cycle's
    // clearances from the recorded configuration and time gives the recorded values.
    let s = Scenario::resolve("boxed-in").unwrap();
    let options = tandem_sim::RunOptions { duration_s: Some(1.0), ..Default::default() };
    let rec = tandem_sim::run(&s, &options).unwrap();
    let world = World::new(&s).unwrap();
    let mut truth = GroundTruth::new(&world);
    let n = rec.n;
    for (k, row) in rec.rows.iter().enumerate() {
        assert_eq!(truth.at(&row.diag.q[..n], row.diag.t), rec.gt_row(k), "cycle {k}");
    }
}

/// The ground truth against an elementary computation: a sphere of radius 0.05 m placed
/// 0.35 m above the far link's midpoint; its clearance is the distance
/// from its centre to the nearest capsule axis (a sphere's: its centre), less both radii, over
/// every moving shape.
#[test]
fn a_spheres_clearance_is_its_distance_to_the_nearest_capsule_axis_less_the_radii() {
    let probe = scenario("");
    let world = World::new(&probe).unwrap();
    let q = q0();
    let model = &world.model;
    let mut kin = KinematicsData::new(model);
    forward_kinematics(model, &mut kin, &q, &vec![0.0; q.len()]).unwrap();
    let c = far_link_point(&world, &q);
    // Straight up from the link's midpoint.
    let centre = nalgebra::Point3::new(c[0], c[1], c[2] + 0.35);
    let s = scenario(&format!(
        "[[obstacle]]\nname = \"ball\"\nsphere = {{ center = [{}, {}, {}], radius = 0.05 }}\n",
        centre.x, centre.y, centre.z
    ));
    let world = World::new(&s).unwrap();
    let expected = world
        .moving_shapes
        .iter()
        .map(|&i| {
            let (a, b, r) = kin.collision_world(model, i).segment();
            let ab = b - a;
            let l2 = ab.norm_squared();
            let t = if l2 > 0.0 { ((centre - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (centre - (a + ab * t)).norm() - r - 0.05
        })
        .fold(f64::INFINITY, f64::min);
    let mut truth = GroundTruth::new(&world);
    let gt = truth.at(&q, 0.0);
    assert!(expected > 0.0 && expected < 0.35, "{expected}");
    assert!((gt[1] - expected).abs() < 1e-12, "ground truth {} m, elementary {expected} m", gt[1]);
}

/// Each event carries what the controller perceived: the smallest `d_min` over the body points,
/// without the end-effector point (I10); none when nothing was within ρ (∞) or the depth was
/// not fresh (NaN).
#[test]
fn an_event_carries_the_body_points_smallest_perceived_clearance() {
    let (world, mut rec) = driven_into_a_box();
    let np = rec.control_points.len();
    let tip = rec.control_points.iter().position(|c| c == "tool_tip").unwrap();
    let (a, b) = (tip.saturating_sub(2), tip.saturating_sub(1));
    for (k, row) in rec.rows.iter_mut().enumerate() {
        row.diag.n_points = np;
        let d = &mut row.diag.d_min[..np];
        match k % 3 {
            0 => d.fill(f64::INFINITY),
            1 => {
                d.fill(f64::INFINITY);
                d[a] = 0.07;
                d[b] = 0.05;
            }
            _ => d.fill(f64::NAN),
        }
        // The tool tip perceives something nearer still: not a body point.
        d[tip] = 0.001;
    }
    let cycle = |t: f64| (t / PERIOD).round() as usize;
    let ev = events(&world, &rec, 0.01, "tool_tip");
    assert!(ev.len() > 10, "{ev:?}");
    for e in &ev {
        let want = (cycle(e.t) % 3 == 1).then_some(0.05);
        assert_eq!(e.perceived_m, want, "{e:?}");
    }
    // With another point named as the end-effector point, the tool tip counts.
    let other = rec.control_points[b].clone();
    for e in events(&world, &rec, 0.01, &other) {
        assert_eq!(e.perceived_m, Some(0.001), "{e:?}");
    }
}

/// Each event says where on the arm: the link whose collision shape is nearest the body (that
/// shape's separation is the event's clearance), the body point whose ball lies nearest the
/// shape's closest point, how far outside that ball, and what that point perceived (its own
/// `d_min`, none for ∞) — checked against a search over every shape and every point.
#[test]
fn an_event_says_where_on_the_arm_and_what_the_point_there_perceived() {
    let (world, mut rec) = driven_into_a_box();
    let np = rec.control_points.len();
    let tip = rec.control_points.iter().position(|c| c == "tool_tip").unwrap();
    for row in rec.rows.iter_mut() {
        row.diag.n_points = np;
        for (i, d) in row.diag.d_min[..np].iter_mut().enumerate() {
            *d = if i % 4 == 1 { f64::INFINITY } else { 0.01 * i as f64 };
        }
    }
    let ev = events(&world, &rec, 0.01, "tool_tip");
    assert!(ev.iter().any(|e| e.contact), "{ev:?}");
    let model = &world.model;
    let n = model.dof();
    let mut kin = KinematicsData::new(model);
    let mut scene = Vec::new();
    let mut inside = 0;
    for e in &ev {
        let k = (e.t / PERIOD).round() as usize;
        forward_kinematics(model, &mut kin, &rec.rows[k].diag.q[..n], &vec![0.0; n]).unwrap();
        world.scene(e.t, &mut scene);
        let the_box = &scene[BODY_PARTS];
        let (shape, sep) = world
            .moving_shapes
            .iter()
            .map(|&i| (i, shape_solid(&kin.collision_world(model, i)).separation(the_box)))
            .min_by(|a, b| a.1.distance.total_cmp(&b.1.distance))
            .unwrap();
        assert_eq!(e.link, model.collision[shape].link, "{e:?}");
        assert!((sep.distance - e.clearance_m).abs() < 1e-12, "{e:?}");
        let mut best = (usize::MAX, f64::INFINITY);
        for i in (0..np).filter(|&i| i != tip) {
            let gap = (sep.on_first - kin.control_points()[i].p_world).norm()
                - model.control_points[i].radius;
            if gap < best.1 {
                best = (i, gap);
            }
        }
        assert_eq!(e.point, rec.control_points[best.0], "{e:?}");
        assert!((e.point_gap_m.unwrap() - best.1).abs() < 1e-12, "{e:?}");
        let want = (best.0 % 4 != 1).then_some(0.01 * best.0 as f64);
        assert_eq!(e.point_perceived_m, want, "{e:?}");
        inside += usize::from(best.1 <= 0.0);
    }
    // The box sits on the far link's midpoint, which a body point's ball covers.
    assert!(inside > 0, "{ev:?}");
    // The end-effector point is never the one that stands for a site: named as such, the point
    // reported most often is left out.
    let most = ev
        .iter()
        .map(|e| e.point.clone())
        .max_by_key(|p| ev.iter().filter(|e| e.point == *p).count());
    let most = most.unwrap();
    for e in events(&world, &rec, 0.01, &most) {
        assert_ne!(e.point, most, "{e:?}");
    }
}

/// Where the robot comes nearest a column is where its clearance is: the site's distance is the
/// ground truth of that column at every tested configuration — the person's counting the body's
/// parts and the `human` obstacles, an obstacle's only itself — and a column past the last
/// obstacle has none.
#[test]
fn the_nearest_site_is_where_the_ground_truth_is() {
    let probe = scenario("");
    let world = World::new(&probe).unwrap();
    let c = far_link_point(&world, &q0());
    let s = scenario(&format!(
        "[[obstacle]]\nname = \"ball\"\nsphere = {{ center = [{}, {}, {}], radius = 0.05 }}\n\
         [[obstacle]]\nname = \"hand\"\nhuman = true\nsphere = {{ center = [{}, {}, {}], radius = 0.04 }}\n",
        c[0],
        c[1],
        c[2] + 0.3,
        c[0] + 0.25,
        c[1],
        c[2]
    ));
    let world = World::new(&s).unwrap();
    let model = &world.model;
    let n = model.dof();
    let mut truth = GroundTruth::new(&world);
    let mut kin = KinematicsData::new(model);
    let mut scene = Vec::new();
    let mut hand_nearer = 0;
    for k in 0..12 {
        let mut q = q0();
        q[0] = (k as f64 * 7.0 - 40.0).to_radians();
        q[3] = (60.0 + k as f64 * 4.0).to_radians();
        let gt = truth.at(&q, 0.0).to_vec();
        forward_kinematics(model, &mut kin, &q, &vec![0.0; n]).unwrap();
        world.scene(0.0, &mut scene);
        for (column, want) in gt.iter().enumerate() {
            let site = world.nearest_site(&kin, &scene, column).unwrap();
            assert!((site.distance - want).abs() < 1e-12, "column {column}: {site:?}, {want}");
            // The site is on the shape it names: that shape's own separation from the column's
            // bodies is the distance.
            let on = shape_solid(&kin.collision_world(model, site.shape));
            let bodies: Vec<&Solid> = match column {
                0 => scene[..BODY_PARTS].iter().chain([&scene[BODY_PARTS + 1]]).collect(),
                j => vec![&scene[BODY_PARTS + j - 1]],
            };
            let d = bodies.iter().map(|b| on.separation(b).distance).fold(f64::INFINITY, f64::min);
            assert!((d - site.distance).abs() < 1e-12, "column {column}: {site:?}, {d}");
        }
        // The person's column counts the human obstacle: it is the hand's clearance whenever
        // the hand is nearer than the operator, who stands 3 m away.
        if gt[2] < 1.0 {
            assert_eq!(gt[0], gt[2], "q = {q:?}");
            hand_nearer += 1;
        }
        assert!(world.nearest_site(&kin, &scene, gt.len()).is_none());
    }
    assert!(hand_nearer > 0);
}
