//! The immutable description of a simulated world, built once from a scenario: the robot model,
//! the operator, the obstacles (static or moving on a path) and the floor. [`World::scene`]
//! writes the solids at a time into a reused buffer.

use nalgebra::{Matrix3, Rotation3, Vector3};
use tandem_model::{KinematicsData, RobotModel, Shape};

use crate::geometry::{Separation, Solid};
use crate::operator::{HeadPose, Operator, PARTS};
use crate::scenario::{ObstacleSpec, Scenario, Waypoint};

/// Number of solids of the operator's body.
pub const BODY_PARTS: usize = PARTS.len();

/// One obstacle.
#[derive(Debug, Clone)]
pub struct Obstacle {
    /// Name.
    pub name: String,
    /// The shape at offset zero.
    pub solid: Solid,
    /// Translation waypoints.
    pub path: Vec<Waypoint>,
    /// Counted as a person.
    pub human: bool,
}

impl Obstacle {
    fn from_spec(o: &ObstacleSpec) -> Obstacle {
        let solid = if let Some(b) = o.cuboid {
            Solid::Cuboid {
                center: Vector3::from(b.center),
                rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), b.yaw_deg.to_radians())
                    .matrix(),
                half: Vector3::from(b.half_extents),
            }
        } else if let Some(c) = o.capsule {
            Solid::Capsule { a: Vector3::from(c.a), b: Vector3::from(c.b), radius: c.radius }
        } else {
            let s = o.sphere.expect("validated: exactly one shape");
            Solid::sphere(Vector3::from(s.center), s.radius)
        };
        Obstacle { name: o.name.clone(), solid, path: o.path.clone(), human: o.human }
    }

    /// The translation at `t` (linear between waypoints, held outside them).
    pub fn offset(&self, t: f64) -> Vector3<f64> {
        let p = &self.path;
        match p.len() {
            0 => Vector3::zeros(),
            _ => {
                let k = p.partition_point(|w| w.t <= t);
                if k == 0 {
                    Vector3::from(p[0].offset)
                } else if k == p.len() {
                    Vector3::from(p[k - 1].offset)
                } else {
                    let (a, b) = (&p[k - 1], &p[k]);
                    let s = (t - a.t) / (b.t - a.t);
                    Vector3::from(a.offset) * (1.0 - s) + Vector3::from(b.offset) * s
                }
            }
        }
    }

    /// Whether it moves at `t`.
    pub fn moving(&self, t: f64) -> bool {
        self.path.windows(2).any(|w| t > w[0].t && t < w[1].t && w[0].offset != w[1].offset)
    }

    /// The solid at `t`.
    pub fn at(&self, t: f64) -> Solid {
        let d = self.offset(t);
        match self.solid {
            Solid::Capsule { a, b, radius } => Solid::Capsule { a: a + d, b: b + d, radius },
            Solid::Cuboid { center, rotation, half } => {
                Solid::Cuboid { center: center + d, rotation, half }
            }
        }
    }
}

/// The world.
#[derive(Debug, Clone)]
pub struct World {
    /// The robot.
    pub model: RobotModel,
    /// The operator.
    pub operator: Operator,
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Floor height \[m\].
    pub floor_z: f64,
    /// Collision shapes of the robot distal to the shoulder joint (the base and the column that
    /// turns about axis 1 stand on the table and never move toward anything): the ones ground
    /// truth measures against obstacles.
    pub moving_shapes: Vec<usize>,
}

/// Where the robot comes nearest a body ([`World::nearest_site`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSite {
    /// The robot's collision shape (index into `RobotModel::collision`).
    pub shape: usize,
    /// The ground-truth clearance there \[m\].
    pub distance: f64,
    /// The closest point on the shape \[m, world\].
    pub on_robot: Vector3<f64>,
}

/// The floor as a thin box (rendered, not counted as an obstacle).
fn floor(z: f64) -> Solid {
    Solid::Cuboid {
        center: Vector3::new(0.0, 0.0, z - 0.05),
        rotation: Matrix3::identity(),
        half: Vector3::new(8.0, 8.0, 0.05),
    }
}

/// A robot collision shape as a solid.
pub fn shape_solid(s: &Shape) -> Solid {
    let (a, b, radius) = s.segment();
    Solid::Capsule { a: a.coords, b: b.coords, radius }
}

impl World {
    /// The world of a validated scenario.
    pub fn new(scenario: &Scenario) -> Result<World, crate::SimError> {
        let model = RobotModel::builtin(&scenario.robot.name)
            .map_err(|e| crate::SimError::Scenario(format!("robot.name: {e}")))?;
        // Body j + 1 follows joint j of the chain: bodies up to the shoulder joint's index are
        // moved by the joints before the shoulder only.
        let moving_shapes = (0..model.collision.len())
            .filter(|&i| model.collision[i].body > model.shoulder_joint)
            .collect();
        Ok(World {
            operator: Operator::new(&scenario.operator),
            obstacles: scenario.obstacle.iter().map(Obstacle::from_spec).collect(),
            floor_z: scenario.world.floor_z,
            moving_shapes,
            model,
        })
    }

    /// Solids at `t`: the body's parts ([`PARTS`] order), then the obstacles, then the floor.
    pub fn scene(&self, t: f64, out: &mut Vec<Solid>) {
        out.clear();
        let (state, _) = self.operator.state(t, self.floor_z);
        let mut body = [Solid::sphere(Vector3::zeros(), 0.0); BODY_PARTS];
        self.operator.body().solids(&state, self.floor_z, &mut body);
        out.extend_from_slice(&body);
        out.extend(self.obstacles.iter().map(|o| o.at(t)));
        out.push(floor(self.floor_z));
    }

    /// The solids that never move: the static obstacles and the floor.
    pub fn static_solids(&self) -> Vec<Solid> {
        let mut out: Vec<Solid> =
            self.obstacles.iter().filter(|o| o.path.is_empty()).map(|o| o.solid).collect();
        out.push(floor(self.floor_z));
        out
    }

    /// The solids that may move, at `t`: the body's parts and the moving obstacles.
    pub fn dynamic_scene(&self, t: f64, out: &mut Vec<Solid>) {
        self.scene(t, out);
        out.truncate(BODY_PARTS + self.obstacles.len());
        let mut k = BODY_PARTS;
        for o in &self.obstacles {
            if !o.path.is_empty() {
                out[k] = o.at(t);
                k += 1;
            }
        }
        out.truncate(k);
    }

    /// The headset's true pose at `t`.
    pub fn head(&self, t: f64) -> HeadPose {
        let (state, _) = self.operator.state(t, self.floor_z);
        self.operator.body().head_pose(&state, self.floor_z)
    }

    /// Every pair that ground truth measures, given to `visit` as (robot collision shape,
    /// column, separation): column 0 for the body's parts, `1 + j` for obstacle `j` (against the
    /// shapes distal to the shoulder joint only).
    fn each_separation(
        &self,
        kin: &KinematicsData,
        scene: &[Solid],
        mut visit: impl FnMut(usize, usize, &Separation),
    ) {
        for i in 0..self.model.collision.len() {
            let rs = shape_solid(&kin.collision_world(&self.model, i));
            for s in &scene[..BODY_PARTS] {
                visit(i, 0, &rs.separation(s));
            }
            if !self.moving_shapes.contains(&i) {
                continue;
            }
            for j in 0..self.obstacles.len() {
                visit(i, j + 1, &rs.separation(&scene[BODY_PARTS + j]));
            }
        }
    }

    /// Whether ground-truth column `column` ([`World::ground_truth`] order) counts pair column
    /// `pair` of [`World::each_separation`]: the person's counts the body's parts and the
    /// `human` obstacles.
    fn counts(&self, column: usize, pair: usize) -> bool {
        pair == column || (column == 0 && pair > 0 && self.obstacles[pair - 1].human)
    }

    /// Ground truth of the robot (its collision shapes in `kin`) against `scene` (a
    /// [`World::scene`]): `gt[0]` the person (every shape against every body part and the
    /// `human` obstacles), `gt[1 + j]` obstacle `j` (the shapes distal to the shoulder joint);
    /// returns `(person, other obstacles)` \[m\]. `gt` holds `1 + obstacles` values.
    pub fn ground_truth(
        &self,
        kin: &KinematicsData,
        scene: &[Solid],
        gt: &mut [f64],
    ) -> (f64, f64) {
        let (mut human, mut obstacles) = (f64::INFINITY, f64::INFINITY);
        gt.fill(f64::INFINITY);
        self.each_separation(kin, scene, |_, pair, s| {
            let d = s.distance;
            if pair > 0 {
                gt[pair] = gt[pair].min(d);
            }
            if self.counts(0, pair) {
                human = human.min(d);
            } else {
                obstacles = obstacles.min(d);
            }
        });
        gt[0] = human;
        (human, obstacles)
    }

    /// Where the robot comes nearest ground-truth column `column` ([`World::ground_truth`]
    /// order) in `scene`: the collision shape and the closest point on it (its axis point when
    /// overlapping); `None` when the column measures nothing or is out of range.
    pub fn nearest_site(
        &self,
        kin: &KinematicsData,
        scene: &[Solid],
        column: usize,
    ) -> Option<ContactSite> {
        if column > self.obstacles.len() {
            return None;
        }
        let mut best: Option<ContactSite> = None;
        self.each_separation(kin, scene, |shape, pair, s| {
            if self.counts(column, pair) && best.as_ref().is_none_or(|b| s.distance < b.distance) {
                best = Some(ContactSite { shape, distance: s.distance, on_robot: s.on_first });
            }
        });
        best
    }

    /// Whether the operator or an obstacle moves at `t`.
    pub fn moving(&self, t: f64) -> bool {
        self.operator.moving(t) || self.obstacles.iter().any(|o| o.moving(t))
    }
}
