//! The `state` snapshot (docs/interface.md, "state"): everything the page draws, built once per
//! publication from the controller's [`Diagnostics`] and the session's [`View`], and sent
//! unchanged to every page. Numbers that are not finite (no clearance: ∞; no depth: NaN) are
//! sent as `null`.

use nalgebra::Vector3;
use serde::Serialize;
use tandem_control::columns::{COLUMNS, Value};
use tandem_control::{ControllerParams, Diagnostics, tasks};
use tandem_depth::DistanceParams;
use tandem_model::{KinematicsData, MAX_DOF, RobotModel, forward_kinematics};

use crate::calibration::Calibration;
use crate::protocol::PROTOCOL_VERSION;
use crate::session::View;

/// A solid as the page draws it (world frame, metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WireSolid {
    /// Points within `r` of the segment `a`–`b`.
    Capsule {
        /// One end.
        a: [f64; 3],
        /// The other end.
        b: [f64; 3],
        /// Radius.
        r: f64,
    },
    /// An oriented box.
    Box {
        /// Centre.
        center: [f64; 3],
        /// Rotation box → world, row-major.
        rotation: [f64; 9],
        /// Half extents.
        half: [f64; 3],
    },
}

/// Everything one snapshot is built from.
pub struct Inputs<'a> {
    /// `"simulation"` or `"live"`.
    pub kind: &'static str,
    /// The controller's latest cycle.
    pub diag: &'a Diagnostics,
    /// Its parameters.
    pub params: &'a ControllerParams,
    /// What the session adds.
    pub view: &'a View,
    /// The headset calibration in use.
    pub calibration: &'a Calibration,
    /// Calibration points taken.
    pub calibration_points: usize,
    /// The fitted calibration's RMS residual (m).
    pub calibration_rms: Option<f64>,
    /// `"xr"` while a page streams the head pose, else `"session"`.
    pub head_source: &'static str,
    /// Why the session stopped, if it did.
    pub session_error: Option<&'a str>,
}

/// How far ahead the planned path looks (s), and its samples.
const PLAN_HORIZON_S: f64 = 1.0;
const PLAN_SAMPLES: usize = 20;
/// Samples of the drawn circle path.
const CIRCLE_SAMPLES: usize = 48;

/// Builds snapshots; owns the kinematics buffers it needs.
pub struct StateBuilder {
    model: RobotModel,
    kin: KinematicsData,
    seq: u64,
}

fn fin(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// A control point's ball (its clearance, risk and nearest point are the record's `d_min`,
/// `risk` and `nearest`, in the same order).
#[derive(Serialize)]
struct ControlPointOut {
    p: [f64; 3],
    r: f64,
}

/// The controller's record of the cycle, every column of [`COLUMNS`] under its name: numbers
/// that are not finite as `null`, vectors as `[x, y, z]` (`null` when there is none),
/// per-joint and per-point values as arrays.
struct RecordOut<'a>(&'a Diagnostics);

impl Serialize for RecordOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite()).then(|| v3(v));
        let mut m = s.serialize_map(Some(COLUMNS.len()))?;
        for c in &COLUMNS {
            match (c.read)(self.0) {
                Value::Number(x) => m.serialize_entry(c.name, &fin(x))?,
                Value::Count(k) => m.serialize_entry(c.name, &k)?,
                Value::Label(l) => m.serialize_entry(c.name, l)?,
                Value::Vector(v) => m.serialize_entry(c.name, &finite(&v))?,
                Value::Joints(xs) | Value::Points(xs) => {
                    let xs: Vec<Option<f64>> = xs.iter().map(|x| fin(*x)).collect();
                    m.serialize_entry(c.name, &xs)?
                }
                Value::PointVectors(vs) => {
                    let vs: Vec<Option<[f64; 3]>> = vs.iter().map(|v| v.as_ref().map(v3)).collect();
                    m.serialize_entry(c.name, &vs)?
                }
            }
        }
        m.end()
    }
}

#[derive(Serialize)]
struct State<'a> {
    r#type: &'static str,
    version: u32,
    seq: u64,
    session: &'static str,
    #[serde(flatten)]
    record: RecordOut<'a>,
    theta_d_deg: f64,
    conditions: Vec<&'static str>,
    warnings: Vec<&'static str>,
    head_source: &'static str,
    line_of_sight: Option<[f64; 3]>,
    robot: Vec<WireSolid>,
    operator: &'a [WireSolid],
    obstacles: &'a [WireSolid],
    depth_points: Vec<f64>,
    control_points: Vec<ControlPointOut>,
    sphere: Sphere,
    circle: Vec<[f64; 3]>,
    planned: Vec<[f64; 3]>,
    deadline_misses: u64,
    robot_link: Option<&'a crate::session::RobotLink>,
    calibration: CalibrationOut,
    session_error: Option<&'a str>,
}

#[derive(Serialize)]
struct Sphere {
    center: [f64; 3],
    radius: f64,
}

#[derive(Serialize)]
struct CalibrationOut {
    rotation: [f64; 9],
    translation: [f64; 3],
    points: usize,
    rms_m: Option<f64>,
}

impl StateBuilder {
    /// A builder for `model`.
    pub fn new(model: RobotModel) -> StateBuilder {
        StateBuilder { kin: KinematicsData::new(&model), model, seq: 0 }
    }

    /// The robot's collision capsules at `q` (world frame).
    fn capsules(&mut self, q: &[f64]) -> (Vec<WireSolid>, Vector3<f64>) {
        let zero = [0.0; MAX_DOF];
        if forward_kinematics(&self.model, &mut self.kin, q, &zero[..q.len()]).is_err() {
            return (Vec::new(), Vector3::zeros());
        }
        let capsules = (0..self.model.collision.len())
            .map(|i| {
                let (a, b, r) = self.kin.collision_world(&self.model, i).segment();
                WireSolid::Capsule { a: v3(&a.coords), b: v3(&b.coords), r }
            })
            .collect();
        (capsules, self.kin.shoulder(&self.model))
    }

    /// The end effector over the next second if the joints kept their velocities: where the
    /// robot is heading (the paper's suggested augmented object).
    fn planned(&mut self, q: &[f64], qd: &[f64], ee_point: &str) -> Vec<[f64; 3]> {
        let zero = [0.0; MAX_DOF];
        let ee = self.model.control_points.iter().position(|c| c.name == ee_point);
        let n = q.len();
        let mut qs = [0.0; MAX_DOF];
        (0..=PLAN_SAMPLES)
            .filter_map(|k| {
                let tau = PLAN_HORIZON_S * k as f64 / PLAN_SAMPLES as f64;
                for j in 0..n {
                    qs[j] = q[j] + qd[j] * tau;
                }
                forward_kinematics(&self.model, &mut self.kin, &qs[..n], &zero[..n]).ok()?;
                Some(v3(&match ee {
                    Some(i) => self.kin.control_points()[i].p_world,
                    None => self.kin.ee().point.p_world,
                }))
            })
            .collect()
    }

    /// The `state` message.
    pub fn build(&mut self, inp: &Inputs<'_>) -> String {
        let d = inp.diag;
        let p = inp.params;
        let n = d.n.min(MAX_DOF);
        let (robot, shoulder) = self.capsules(&d.q[..n]);
        let planned = self.planned(&d.q[..n], &d.qd[..n], &p.ee_point);
        let sphere = Sphere { center: v3(&shoulder), radius: p.sphere_radius };
        // The circle (3)–(4) around the follow target, in the plane orthogonal to the line of
        // sight (any orthonormal basis of it draws the same circle).
        let circle = match (d.head_used, d.head_raw) {
            (Some(p_s), Some((_, z))) if z.norm() > 0.0 => {
                let z = z.normalize();
                let x = if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
                let x = (x - z * z.dot(&x)).normalize();
                let r_s = nalgebra::Matrix3::from_columns(&[x, z.cross(&x), z]);
                (0..=CIRCLE_SAMPLES)
                    .map(|k| {
                        let s = std::f64::consts::TAU * k as f64 / CIRCLE_SAMPLES as f64;
                        let c = tasks::circle_target(
                            &p_s,
                            &r_s,
                            p.d,
                            p.circle_radius,
                            s,
                            (&shoulder, p.sphere_radius),
                        );
                        v3(&c)
                    })
                    .collect()
            }
            _ => Vec::new(),
        };
        let model = &self.model;
        let control_points = (0..d.n_points.min(model.control_points.len()))
            .map(|i| ControlPointOut {
                p: v3(&d.control_point[i]),
                r: model.control_points[i].radius,
            })
            .collect();
        let mut depth_points = Vec::with_capacity(inp.view.depth_points.len() * 4);
        // The bulk of a snapshot: millimetres and percent of risk are enough to draw them.
        let round = |x: f64, unit: f64| (x / unit).round() * unit;
        for (pt, risk) in &inp.view.depth_points {
            depth_points.extend(pt.iter().map(|x| round(*x, 1e-3)));
            depth_points.push(round(*risk, 1e-2));
        }
        let mut warnings = Vec::new();
        if d.status.contains(tandem_control::StepStatus::HEAD_LOST)
            || d.status.contains(tandem_control::StepStatus::HEAD_HOLDING)
        {
            warnings.push("stale_tracker");
        }
        if d.status.contains(tandem_control::StepStatus::DEPTH_STALE)
            || d.status.contains(tandem_control::StepStatus::DEPTH_REJECTED)
        {
            warnings.push("stale_camera");
        }
        if inp.view.deadline_misses > 0 {
            warnings.push("deadline_misses");
        }
        if inp.view.robot_link.as_ref().is_some_and(|l| !l.ok) {
            warnings.push("robot_link");
        }
        if inp.session_error.is_some() {
            warnings.push("session_stopped");
        }
        self.seq += 1;
        let c = inp.calibration;
        let state = State {
            r#type: "state",
            version: PROTOCOL_VERSION,
            seq: self.seq,
            session: inp.kind,
            record: RecordOut(d),
            theta_d_deg: p.theta_d_deg,
            conditions: d.status.names().collect(),
            warnings,
            head_source: inp.head_source,
            line_of_sight: d.head_raw.map(|(_, z)| v3(&z)),
            robot,
            operator: &inp.view.operator,
            obstacles: &inp.view.obstacles,
            depth_points,
            control_points,
            sphere,
            circle,
            planned,
            deadline_misses: inp.view.deadline_misses,
            robot_link: inp.view.robot_link.as_ref(),
            calibration: CalibrationOut {
                rotation: std::array::from_fn(|k| c.rotation[(k / 3, k % 3)]),
                translation: v3(&c.translation),
                points: inp.calibration_points,
                rms_m: inp.calibration_rms,
            },
            session_error: inp.session_error,
        };
        // serde_json writes non-finite floats as null, so serialisation cannot fail here.
        serde_json::to_string(&state).unwrap_or_default()
    }
}

/// The risk (21) of each point by its clearance to the nearest control point's sphere.
pub fn depth_risk(
    points: impl Iterator<Item = Vector3<f64>>,
    diag: &Diagnostics,
    model: &RobotModel,
    params: &ControllerParams,
    out: &mut Vec<([f64; 3], f64)>,
) {
    let risk = DistanceParams { rho: params.rho, alpha: params.alpha, ..DistanceParams::default() };
    let m = diag.n_points.min(model.control_points.len());
    for p in points {
        let clearance = (0..m)
            .map(|i| (p - diag.control_point[i]).norm() - model.control_points[i].radius)
            .fold(f64::INFINITY, f64::min);
        out.push((v3(&p), risk.risk(clearance)));
    }
}

#[cfg(test)]
mod tests {
    use tandem_control::{Controller, Perception, StepInput};

    use super::*;

    fn stepped() -> (RobotModel, ControllerParams, Diagnostics) {
        let model = RobotModel::builtin("lwr4").unwrap();
        let params = ControllerParams::default();
        let mut c = Controller::new(model.clone(), params.clone(), Perception::Disabled).unwrap();
        let q = [0.0, -0.35, 0.0, 1.57, 0.0, -0.7, 0.0];
        let head = tandem_control::HeadSample {
            t: 0.0,
            position: Vector3::new(1.3, 0.0, 0.9),
            rotation: crate::calibration::Calibration::standing_at(Vector3::zeros())
                .head_sample(0.0, [0.0; 3], [0.0, 0.0, 0.0, 1.0])
                .rotation,
            valid: true,
        };
        c.step(&StepInput { t: 0.0, q: &q, qd: &[0.0; 7], head: Some(&head), depth: None })
            .unwrap();
        (model, params, *c.diagnostics())
    }

    #[test]
    fn snapshot_carries_the_robot_and_the_augmented_objects() {
        let (model, params, diag) = stepped();
        let view = View::default();
        let cal = Calibration::standing_at(Vector3::new(1.3, 0.0, -0.8));
        let mut b = StateBuilder::new(model.clone());
        let json = b.build(&Inputs {
            kind: "simulation",
            diag: &diag,
            params: &params,
            view: &view,
            calibration: &cal,
            calibration_points: 0,
            calibration_rms: None,
            head_source: "session",
            session_error: None,
        });
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(v["type"], "state");
        assert_eq!(v["robot"].as_array().unwrap().len(), model.collision.len());
        assert_eq!(v["q"].as_array().unwrap().len(), 7);
        // The planned path starts at the end effector (zero velocity: it stays there).
        let ee = &v["ee_position"];
        for p in v["planned"].as_array().unwrap() {
            for k in 0..3 {
                assert!((p[k].as_f64().unwrap() - ee[k].as_f64().unwrap()).abs() < 1e-9);
            }
        }
        // The circle: radius r around the follow target, inside the task limit sphere.
        let circle = v["circle"].as_array().unwrap();
        assert_eq!(circle.len(), CIRCLE_SAMPLES + 1);
        let centre = diag.head_used.unwrap() + diag.head_raw.unwrap().1.normalize() * params.d;
        let vec = |p: &serde_json::Value| {
            Vector3::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap())
        };
        let c = vec(&v["sphere"]["center"]);
        // This pose's circle lies inside the sphere, so no sample is pulled onto it: every one
        // is at radius r from the centre, in the plane orthogonal to the line of sight.
        let z = diag.head_raw.unwrap().1.normalize();
        for (k, p) in circle.iter().enumerate() {
            let p = vec(p);
            assert!((p - c).norm() < params.sphere_radius - 1e-3, "sample {k} near the sphere");
            assert!(((p - centre).norm() - params.circle_radius).abs() < 1e-9, "sample {k}");
            assert!((p - centre).dot(&z).abs() < 1e-9, "sample {k} off the plane");
        }
        // The samples go once around: the first and last coincide, the others are distinct.
        assert!((vec(&circle[0]) - vec(&circle[CIRCLE_SAMPLES])).norm() < 1e-9);
        for k in 1..CIRCLE_SAMPLES {
            assert!((vec(&circle[k]) - vec(&circle[k - 1])).norm() > 1e-3, "sample {k}");
        }
        // No depth: clearances are null, never a non-JSON number.
        assert!(v["d_min"][0].is_null());
        assert!(v["min_clearance"].is_null());
        assert_eq!(v["head_status"], "tracking");
    }

    #[test]
    fn depth_points_risk_follows_equation_21() {
        let (model, params, diag) = stepped();
        let c0 = diag.control_point[0];
        let r0 = model.control_points[0].radius;
        let mut out = Vec::new();
        let far = c0 + Vector3::new(0.0, 0.0, 10.0);
        let touching = c0 + Vector3::new(r0, 0.0, 0.0);
        depth_risk([far, touching].into_iter(), &diag, &model, &params, &mut out);
        assert_eq!(out[0].1, 0.0);
        // f(0) = 1 / (1 + e^{−α}).
        let clearance = (0..diag.n_points)
            .map(|i| (touching - diag.control_point[i]).norm() - model.control_points[i].radius)
            .fold(f64::INFINITY, f64::min);
        let expected = 1.0 / (1.0 + ((clearance * 2.0 / params.rho - 1.0) * params.alpha).exp());
        assert!((out[1].1 - expected).abs() < 1e-12);
        assert!(out[1].1 > 0.9);
    }
}
