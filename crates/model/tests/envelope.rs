//! The built-in robots' collision geometry contains their real links: points sampled on every
//! documented link housing (`data/link-envelopes.toml`, written from the published sources and
//! independent of `robots/*/*.toml`) lie inside the model's capsules and spheres at random
//! configurations; the model is not much larger than the housings; and every arm control
//! point's radius covers the housing around it.

use std::collections::BTreeSet;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde::Deserialize;
use tandem_model::{KinematicsData, PointLocation, RobotModel, forward_kinematics};

const ENVELOPES: &str = include_str!("../data/link-envelopes.toml");

/// How far (m) a point of the model may lie from the documented housings (the margin of the
/// shipped capsules is 5 mm; a capsule closing a flat-ended cylinder sticks out further).
const TIGHTNESS_M: f64 = 0.025;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    robot: Vec<RobotEnvelope>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotEnvelope {
    name: String,
    frame: Coordinates,
    part: Vec<Part>,
}

#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum Coordinates {
    /// The base frame with every joint at 0.
    Zero,
    /// The part's own link frame.
    Link,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Part {
    link: String,
    sphere: Option<SphereSpec>,
    capsule: Option<SegmentSpec>,
    cylinder: Option<SegmentSpec>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct SphereSpec {
    center: [f64; 3],
    radius: f64,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct SegmentSpec {
    a: [f64; 3],
    b: [f64; 3],
    radius: f64,
}

/// A primitive around the segment `a`–`b`: rounded ends (sphere, capsule) or flat (cylinder).
#[derive(Clone, Copy, Debug)]
struct Solid {
    a: Point3<f64>,
    b: Point3<f64>,
    radius: f64,
    flat: bool,
}

impl Solid {
    fn moved(&self, pose: &Isometry3<f64>) -> Solid {
        Solid { a: pose * self.a, b: pose * self.b, ..*self }
    }

    fn axis(&self) -> (Vector3<f64>, f64) {
        let d = self.b - self.a;
        let len = d.norm();
        (if len > 1e-12 { d / len } else { Vector3::z() }, len)
    }

    /// Distance from `p` to the solid's axis segment.
    fn axis_distance(&self, p: &Point3<f64>) -> f64 {
        segment_distance(p, &self.a, &self.b)
    }

    /// Distance from `p` to the solid (0 inside).
    fn distance(&self, p: &Point3<f64>) -> f64 {
        if !self.flat {
            return (self.axis_distance(p) - self.radius).max(0.0);
        }
        let (u, len) = self.axis();
        let t = (p - self.a).dot(&u);
        let radial = ((p - self.a) - u * t).norm() - self.radius;
        let axial = if t < 0.0 { -t } else { (t - len).max(0.0) };
        (axial.powi(2) + radial.max(0.0).powi(2)).sqrt()
    }

    /// Points on the surface: rings along the axis, the end caps (hemispheres or discs).
    fn surface(&self) -> Vec<Point3<f64>> {
        let (u, _) = self.axis();
        let v = Unit::new_normalize(u.cross(&if u.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        }))
        .into_inner();
        let w = u.cross(&v);
        let (rings, around) = (12, 24);
        let mut out = Vec::new();
        for j in 0..around {
            let phi = std::f64::consts::TAU * j as f64 / around as f64;
            let radial = v * phi.cos() + w * phi.sin();
            for i in 0..=rings {
                let t = i as f64 / rings as f64;
                out.push(self.a + (self.b - self.a) * t + radial * self.radius);
            }
            for k in 1..6 {
                if self.flat {
                    let rho = self.radius * k as f64 / 6.0;
                    out.push(self.a + radial * rho);
                    out.push(self.b + radial * rho);
                } else {
                    let theta = std::f64::consts::FRAC_PI_2 * k as f64 / 6.0;
                    let (s, c) = theta.sin_cos();
                    out.push(self.a + (radial * c - u * s) * self.radius);
                    out.push(self.b + (radial * c + u * s) * self.radius);
                }
            }
        }
        let pole = if self.flat { 0.0 } else { self.radius };
        out.push(self.a - u * pole);
        out.push(self.b + u * pole);
        out
    }
}

fn segment_distance(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// A documented part: its link, and the solid in the coordinates its robot's table uses.
struct Housing {
    link: String,
    solid: Solid,
}

fn envelopes() -> Vec<(RobotEnvelope, Vec<Housing>)> {
    let file: File = toml::from_str(ENVELOPES).expect("data/link-envelopes.toml parses");
    file.robot
        .into_iter()
        .map(|r| {
            let housings = r
                .part
                .iter()
                .map(|p| {
                    let solid = match (p.sphere, p.capsule, p.cylinder) {
                        (Some(s), None, None) => Solid {
                            a: s.center.into(),
                            b: s.center.into(),
                            radius: s.radius,
                            flat: false,
                        },
                        (None, Some(c), None) => {
                            Solid { a: c.a.into(), b: c.b.into(), radius: c.radius, flat: false }
                        }
                        (None, None, Some(c)) => {
                            Solid { a: c.a.into(), b: c.b.into(), radius: c.radius, flat: true }
                        }
                        _ => panic!("{}: part of `{}` needs exactly one shape", r.name, p.link),
                    };
                    Housing { link: p.link.clone(), solid }
                })
                .collect();
            (r, housings)
        })
        .collect()
}

/// World pose of a link's frame.
fn link_pose(model: &RobotModel, data: &KinematicsData, link: &str) -> Isometry3<f64> {
    let f = &model.frames[model.frame_id(link).unwrap_or_else(|| panic!("no link `{link}`"))];
    data.body_pose(f.body) * f.placement
}

/// A deterministic generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// q = 0 and 12 random configurations within the position limits.
fn configurations(model: &RobotModel) -> Vec<Vec<f64>> {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut out = vec![vec![0.0; model.dof()]];
    for _ in 0..12 {
        out.push(
            model
                .joints
                .iter()
                .map(|j| j.limits.lower + (j.limits.upper - j.limits.lower) * rng.next())
                .collect(),
        );
    }
    out
}

fn kinematics(model: &RobotModel, q: &[f64]) -> KinematicsData {
    let mut data = KinematicsData::new(model);
    forward_kinematics(model, &mut data, q, &vec![0.0; q.len()]).unwrap();
    data
}

/// The documented housings in the world at the configuration of `data`.
fn housings_world(
    model: &RobotModel,
    frame: Coordinates,
    housings: &[Housing],
    zero: &KinematicsData,
    data: &KinematicsData,
) -> Vec<(String, Solid)> {
    housings
        .iter()
        .map(|h| {
            let mut pose = link_pose(model, data, &h.link);
            if frame == Coordinates::Zero {
                pose *= link_pose(model, zero, &h.link).inverse();
            }
            (h.link.clone(), h.solid.moved(&pose))
        })
        .collect()
}

/// The model's collision shapes in the world, with the link each is declared on.
fn model_world(model: &RobotModel, data: &KinematicsData) -> Vec<(String, usize, Solid)> {
    (0..model.collision.len())
        .map(|i| {
            let (a, b, radius) = data.collision_world(model, i).segment();
            (
                model.collision[i].link.clone(),
                model.collision[i].body,
                Solid { a, b, radius, flat: false },
            )
        })
        .collect()
}

/// Every point on every documented housing is inside the model at every configuration.
#[test]
fn the_collision_geometry_contains_every_documented_link_housing() {
    for (env, housings) in envelopes() {
        let model = RobotModel::builtin(&env.name).unwrap();
        let zero = kinematics(&model, &vec![0.0; model.dof()]);
        for q in configurations(&model) {
            let data = kinematics(&model, &q);
            let shapes = model_world(&model, &data);
            for (link, solid) in housings_world(&model, env.frame, &housings, &zero, &data) {
                let (worst, at) = solid
                    .surface()
                    .into_iter()
                    .map(|p| {
                        let d = shapes
                            .iter()
                            .map(|(_, _, s)| s.axis_distance(&p) - s.radius)
                            .fold(f64::INFINITY, f64::min);
                        (d, p)
                    })
                    .fold(
                        (f64::NEG_INFINITY, Point3::origin()),
                        |m, x| if x.0 > m.0 { x } else { m },
                    );
                assert!(
                    worst <= 1e-9,
                    "{}: the housing of `{link}` sticks out of the collision geometry by {:.4} m at \
                     {:?} (q = {q:?})",
                    env.name,
                    worst,
                    at.coords.as_slice()
                );
            }
        }
    }
}

/// The model is not much more than the housings: every point on a moving link's shapes is
/// within 2.5 cm of a documented housing (at q = 0; base and tool have no documented housing).
#[test]
fn the_collision_geometry_is_not_much_larger_than_the_housings() {
    for (env, housings) in envelopes() {
        let model = RobotModel::builtin(&env.name).unwrap();
        let zero = kinematics(&model, &vec![0.0; model.dof()]);
        let documented: BTreeSet<&str> = housings.iter().map(|h| h.link.as_str()).collect();
        let world = housings_world(&model, env.frame, &housings, &zero, &zero);
        for (link, body, shape) in model_world(&model, &zero) {
            if body == 0 || !documented.contains(link.as_str()) {
                continue;
            }
            for p in shape.surface() {
                let d = world.iter().map(|(_, s)| s.distance(&p)).fold(f64::INFINITY, f64::min);
                assert!(
                    d <= TIGHTNESS_M,
                    "{}: a shape of `{link}` reaches {d:.4} m beyond the documented housings at {:?}",
                    env.name,
                    p.coords.as_slice()
                );
            }
        }
    }
}

/// A control point's radius covers the housing around it: for every documented part on the
/// bodies the point moves with (the two joints' bodies and the ones between them; the point's
/// own body) that contains the point, radius ≥ distance to the part's axis + the part's radius.
#[test]
fn every_control_point_covers_the_housing_it_sits_in() {
    for (env, housings) in envelopes() {
        let model = RobotModel::builtin(&env.name).unwrap();
        let zero = kinematics(&model, &vec![0.0; model.dof()]);
        let body_of = |link: &str| model.frames[model.frame_id(link).unwrap()].body;
        let mut inside = vec![0usize; model.control_points.len()];
        for q in configurations(&model) {
            let data = kinematics(&model, &q);
            let world = housings_world(&model, env.frame, &housings, &zero, &data);
            for (k, (cp, at)) in model.control_points.iter().zip(data.control_points()).enumerate()
            {
                let bodies = match cp.location {
                    PointLocation::BetweenJoints { from, to, .. } => from..=to + 1,
                    PointLocation::OnBody { body, .. } => body..=body,
                };
                let c = Point3::from(at.p_world);
                for (link, solid) in &world {
                    let d = solid.axis_distance(&c);
                    if !bodies.contains(&body_of(link)) || d > solid.radius {
                        continue;
                    }
                    inside[k] += 1;
                    assert!(
                        cp.radius >= d + solid.radius - 1e-9,
                        "{}: control point `{}` (radius {}) does not cover `{link}` ({:.4} m needed, q = {q:?})",
                        env.name,
                        cp.name,
                        cp.radius,
                        d + solid.radius
                    );
                }
            }
        }
        // Every body point sits in a documented part at some configuration (a point off its
        // link would otherwise never be checked). Not the tool tip (no housing), and not yet
        // the Panda's forearm_1 and forearm_3: on the straight line between the joint-4 and
        // joint-6 origins, which the link's kinked capsules leave (an open finding,
        // docs/robot-description.md).
        let open = ["panda/forearm_1", "panda/forearm_3"];
        for (cp, &n) in model.control_points.iter().zip(&inside) {
            let id = format!("{}/{}", env.name, cp.name);
            if cp.name == "tool_tip" || open.contains(&id.as_str()) {
                assert!(
                    n == 0 || cp.name == "tool_tip",
                    "{id} is covered now: take it off the open list"
                );
                continue;
            }
            assert!(n > 0, "{id} lies in no documented housing at any tested configuration");
        }
    }
}

/// How far (m) each moving collision shape's surface gets outside every body point's ball at
/// the tested configurations, per robot and link (the shapes after the shoulder joint, as the
/// ground truth measures against obstacles; the tool tip is the end-effector point, I10).
fn coverage_gaps(model: &RobotModel) -> Vec<(String, f64)> {
    let mut out: Vec<(String, f64)> = Vec::new();
    for q in configurations(model) {
        let data = kinematics(model, &q);
        for (link, body, solid) in model_world(model, &data) {
            if body <= model.shoulder_joint {
                continue;
            }
            let worst = solid
                .surface()
                .iter()
                .map(|p| {
                    model
                        .control_points
                        .iter()
                        .zip(data.control_points())
                        .filter(|(cp, _)| cp.name != "tool_tip")
                        .map(|(cp, at)| (p.coords - at.p_world).norm() - cp.radius)
                        .fold(f64::INFINITY, f64::min)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            match out.iter_mut().find(|(l, _)| *l == link) {
                Some((_, w)) => *w = w.max(worst),
                None => out.push((link, worst)),
            }
        }
    }
    out
}

/// How far (m) a moving shape's surface may lie outside every body point's ball: the balls
/// along a link leave up to this between them (the Panda's links 5 and 7: 2.1 cm), which the
/// neighbouring points perceive that much later than their own surface (docs/robot-description.md,
/// "Coverage"). Wider is a hole: a part of the arm that no body bound stands for.
const BETWEEN_BALLS_M: f64 = 0.025;

/// The body points' balls cover the arm that moves: on every collision shape after the
/// shoulder joint (its cylinder and its end caps), no surface point lies more than
/// [`BETWEEN_BALLS_M`] outside every ball, at the zero pose and 12 random configurations. Not
/// the tool (the flange capsules that carry it: the end-effector point's repulsion (16) and
/// the pointing task own it) and not yet the open findings, the three arms' shoulder housings
/// on link 2 (9.9, 10.4 and 7.9 cm; turned about axes that pass through them;
/// docs/robot-description.md). It fails on the Panda's points before C13's wrist point and
/// larger `forearm_4` (link 6: 5.6 cm, link 7: more than 8 cm).
#[test]
fn the_body_points_cover_the_moving_arm() {
    let tool = ["lwr4/lwr4_flange", "iiwa14/iiwa14_flange"];
    let open = ["lwr4/lwr4_link_2", "iiwa14/iiwa14_link_2", "panda/panda_link_2"];
    for name in ["lwr4", "iiwa14", "panda"] {
        let model = RobotModel::builtin(name).unwrap();
        for (link, gap) in coverage_gaps(&model) {
            let id = format!("{name}/{link}");
            if tool.contains(&id.as_str()) {
                continue;
            }
            if open.contains(&id.as_str()) {
                assert!(gap > BETWEEN_BALLS_M, "{id} is covered now: take it off the open list");
                continue;
            }
            assert!(gap <= BETWEEN_BALLS_M, "{id}: {gap:.4} m of its surface outside every ball");
        }
    }
}
