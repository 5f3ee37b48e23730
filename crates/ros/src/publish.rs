//! The messages Tandem publishes, built from the controller's command and its per-cycle
//! [`Diagnostics`]: joint commands for ros2_control, the diagnostics array (with caller-added
//! statuses, [`StatusSource`]), the target, the clearances and RViz markers.

use nalgebra::{Point3, UnitQuaternion, Vector3 as NVector3};
use tandem_control::columns::{self, key_values};
use tandem_control::runtime::RuntimeStats;
use tandem_control::{Diagnostics, StepOutput};
use tandem_model::{KinematicsData, RobotModel, Shape, forward_kinematics};

use crate::msg::{
    ColorRgba, DiagnosticArray, DiagnosticStatus, Duration, Float64MultiArray, Header,
    JointTrajectory, JointTrajectoryPoint, KeyValue, Marker, MarkerArray, MultiArrayDimension,
    MultiArrayLayout, Point, PointStamped, Pose, Quaternion,
};

/// Level of a diagnostic status (`diagnostic_msgs/DiagnosticStatus.level`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// OK.
    Ok = 0,
    /// WARN.
    Warn = 1,
    /// ERROR.
    Error = 2,
    /// STALE.
    Stale = 3,
}

/// One named status with key/value entries, added by the caller to every diagnostics array
/// (e.g. an FRI link's quality, latency, jitter and misses).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraStatus {
    /// Status name (shown as such by `rqt_robot_monitor`), e.g. `"tandem: fri link"`.
    pub name: String,
    /// Level.
    pub level: Level,
    /// One-line summary.
    pub message: String,
    /// Key/value entries.
    pub values: Vec<(String, String)>,
}

/// A source of extra diagnostics, asked once per published diagnostics array (on the
/// publishing thread, at `publish.status_rate`). Closures `FnMut() -> ExtraStatus + Send`
/// are sources.
pub trait StatusSource: Send {
    /// The status now.
    fn status(&mut self) -> ExtraStatus;
}

impl<F: FnMut() -> ExtraStatus + Send> StatusSource for F {
    fn status(&mut self) -> ExtraStatus {
        self()
    }
}

/// An FRI link's live status, `tandem: fri link`: ERROR while no measurement arrives, WARN
/// when it degraded since the last report ([`tandem_fri::LinkStats::degraded_since`]), OK
/// otherwise; the figures of [`tandem_fri::LinkStats::key_values`].
pub struct FriLinkStatus {
    handle: tandem_fri::RunnerHandle,
    last: tandem_fri::LinkStats,
}

impl FriLinkStatus {
    /// The status of the link behind `handle`.
    pub fn new(handle: tandem_fri::RunnerHandle) -> Self {
        FriLinkStatus { handle, last: tandem_fri::LinkStats::default() }
    }
}

impl StatusSource for FriLinkStatus {
    fn status(&mut self) -> ExtraStatus {
        let s = self.handle.stats();
        let level = if s.phase == tandem_fri::LinkPhase::Waiting {
            Level::Error
        } else if s.degraded_since(&self.last) {
            Level::Warn
        } else {
            Level::Ok
        };
        self.last = s;
        ExtraStatus {
            name: "tandem: fri link".into(),
            level,
            message: s.status_line(),
            values: s.key_values(),
        }
    }
}

/// The robot port's live status, `tandem: robot port` (docs/ros2.md, "The robot port"): WARN
/// when the command guard braked, the arm did not follow its commands or joint states went
/// stale since the last report, OK otherwise; the counters and the latest breach.
pub struct RobotPortStatus {
    counters: std::sync::Arc<tandem_control::PortCounters>,
    last: [u64; 4],
}

impl RobotPortStatus {
    /// The status of the port behind `counters`.
    pub fn new(counters: std::sync::Arc<tandem_control::PortCounters>) -> Self {
        RobotPortStatus { counters, last: [0; 4] }
    }
}

impl StatusSource for RobotPortStatus {
    fn status(&mut self) -> ExtraStatus {
        use std::sync::atomic::Ordering::Relaxed;
        let c = &self.counters;
        let now = [
            c.guard_interventions.load(Relaxed),
            c.tracking_faults.load(Relaxed),
            c.stale_states.load(Relaxed),
            c.commands_dropped.load(Relaxed),
        ];
        let worse = now.iter().zip(&self.last).any(|(a, b)| a > b);
        self.last = now;
        let breach = c
            .last_breach()
            .map_or_else(|| "-".to_owned(), |(j, k)| format!("joint {} {}", j + 1, k.name()));
        let values = [
            ("commands", c.commands.load(Relaxed).to_string()),
            ("guard_interventions", now[0].to_string()),
            ("last_breach", breach.clone()),
            ("tracking_faults", now[1].to_string()),
            ("stale_joint_state_cycles", now[2].to_string()),
            ("resyncs", c.resyncs.load(Relaxed).to_string()),
            ("commands_dropped", c.commands_dropped.load(Relaxed).to_string()),
        ];
        ExtraStatus {
            name: "tandem: robot port".into(),
            level: if worse { Level::Warn } else { Level::Ok },
            message: format!(
                "guard braked {} (last: {breach}), tracking faults {}, stale cycles {}",
                now[0], now[1], now[2]
            ),
            values: values.into_iter().map(|(k, v)| (k.to_owned(), v)).collect(),
        }
    }
}

/// The joint position command for a forward position controller (`data` = `q`, model order).
pub fn position_command(out: &StepOutput) -> Float64MultiArray {
    Float64MultiArray { layout: MultiArrayLayout::default(), data: out.q().to_vec() }
}

/// A one-point trajectory for a JointTrajectoryController: reach `q` with velocity `q̇` and
/// acceleration `q̈` `time_from_start` after arrival (stamp 0 = start on arrival).
pub fn trajectory_command(
    out: &StepOutput,
    joint_names: &[String],
    time_from_start: f64,
) -> JointTrajectory {
    let ns = (time_from_start * 1e9).round() as u64;
    JointTrajectory {
        header: Header::default(),
        joint_names: joint_names.to_vec(),
        points: vec![JointTrajectoryPoint {
            positions: out.q().to_vec(),
            velocities: out.qd().to_vec(),
            accelerations: out.qdd().to_vec(),
            effort: vec![],
            time_from_start: Duration {
                sec: (ns / 1_000_000_000) as i32,
                nanosec: (ns % 1_000_000_000) as u32,
            },
        }],
    }
}

fn point(v: &NVector3<f64>) -> Point {
    Point { x: v.x, y: v.y, z: v.z }
}

/// The target `p_eed` in the world frame.
pub fn target(d: &Diagnostics, header: Header) -> PointStamped {
    PointStamped { header, point: point(&d.target) }
}

/// The clearance of each control point (m; model order; +∞ when nothing is within ρ, NaN
/// without fresh depth).
pub fn clearances(d: &Diagnostics) -> Float64MultiArray {
    let n = d.n_points;
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: "control_points".into(),
                size: n as u32,
                stride: n as u32,
            }],
            data_offset: 0,
        },
        data: d.d_min[..n].to_vec(),
    }
}

/// Counters of one input topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputCount {
    /// Messages taken.
    pub received: u64,
    /// Messages rejected.
    pub rejected: u64,
}

fn kv(key: impl Into<String>, value: impl ToString) -> KeyValue {
    KeyValue { key: key.into(), value: value.to_string() }
}

/// The controller's status: level, the names of the step's conditions, and its figures.
pub fn controller_status(d: &Diagnostics, control_points: &[String]) -> DiagnosticStatus {
    let mut values = Vec::with_capacity(64);
    key_values(d, control_points, |key, value| values.push(KeyValue { key, value }));
    DiagnosticStatus {
        level: columns::level(d.status),
        name: "tandem: controller".into(),
        message: columns::message(d.status),
        hardware_id: String::new(),
        values,
    }
}

/// The diagnostics array: the controller's status, the input counters (with the last
/// rejection), the loop's timing, then every caller source's status.
pub fn diagnostic_array(
    header: Header,
    d: &Diagnostics,
    control_points: &[String],
    inputs: &[(&str, InputCount)],
    last_rejection: &str,
    stats: &RuntimeStats,
    extra: &mut [Box<dyn StatusSource>],
) -> DiagnosticArray {
    use std::sync::atomic::Ordering::Relaxed;
    let rejected: u64 = inputs.iter().map(|(_, c)| c.rejected).sum();
    let mut input_values = Vec::with_capacity(2 * inputs.len() + 1);
    for (name, c) in inputs {
        input_values.push(kv(format!("{name}.received"), c.received));
        input_values.push(kv(format!("{name}.rejected"), c.rejected));
    }
    input_values.push(kv("last_rejection", last_rejection));
    let cycles = stats.cycles.load(Relaxed);
    let misses = stats.deadline_misses.load(Relaxed);
    let mean_us = stats.total_step_ns.load(Relaxed) as f64 / cycles.max(1) as f64 * 1e-3;
    let mut status = vec![
        controller_status(d, control_points),
        DiagnosticStatus {
            level: if rejected > 0 { Level::Warn } else { Level::Ok } as u8,
            name: "tandem: ros inputs".into(),
            message: format!("{rejected} rejected"),
            hardware_id: String::new(),
            values: input_values,
        },
        DiagnosticStatus {
            level: if misses > 0 { Level::Warn } else { Level::Ok } as u8,
            name: "tandem: runtime".into(),
            message: format!("{misses} deadline misses in {cycles} cycles"),
            hardware_id: String::new(),
            values: vec![
                kv("cycles", cycles),
                kv("deadline_misses", misses),
                kv("skipped", stats.skipped.load(Relaxed)),
                kv("max_step_us", format!("{:.1}", stats.max_step_ns.load(Relaxed) as f64 * 1e-3)),
                kv("mean_step_us", format!("{mean_us:.1}")),
            ],
        },
    ];
    status.extend(extra.iter_mut().map(|source| extra_status(source.status())));
    DiagnosticArray { header, status }
}

/// A caller's status as a `diagnostic_msgs/DiagnosticStatus`.
pub fn extra_status(s: ExtraStatus) -> DiagnosticStatus {
    DiagnosticStatus {
        level: s.level as u8,
        name: s.name,
        message: s.message,
        hardware_id: String::new(),
        values: s.values.into_iter().map(|(key, value)| KeyValue { key, value }).collect(),
    }
}

/// Green (risk 0) to red (risk 1).
fn risk_colour(f: f64) -> ColorRgba {
    let f = if f.is_finite() { f.clamp(0.0, 1.0) as f32 } else { 1.0 };
    ColorRgba { r: f, g: 1.0 - f, b: 0.0, a: 1.0 }
}

fn marker(header: &Header, ns: &str, id: i32, kind: i32, colour: ColorRgba) -> Marker {
    Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        r#type: kind,
        action: Marker::ADD,
        color: colour,
        ..Marker::default()
    }
}

/// The orientation that turns the z axis onto `dir`.
fn z_onto(dir: &NVector3<f64>) -> Quaternion {
    let q = UnitQuaternion::rotation_between(&NVector3::z(), dir).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&NVector3::x_axis(), std::f64::consts::PI)
    });
    Quaternion { x: q.i, y: q.j, z: q.k, w: q.w }
}

/// RViz markers of what the operator view shows: the robot's collision capsules at the
/// configuration `d.q` (`robot`), the control points coloured by risk (`control_points`),
/// segments to their nearest obstacle points (`nearest`), the end-effector repulsion
/// (`repulsion`, 1 s of it) and the target (`target`). The first marker clears the previous
/// array (`DELETEALL`).
pub fn markers(
    header: &Header,
    d: &Diagnostics,
    model: &RobotModel,
    kin: &mut KinematicsData,
) -> MarkerArray {
    let mut out = vec![Marker {
        action: Marker::DELETEALL,
        ..marker(header, "", 0, 0, ColorRgba::default())
    }];
    let n = model.dof();
    let grey = ColorRgba { r: 0.7, g: 0.7, b: 0.75, a: 0.6 };
    if forward_kinematics(model, kin, &d.q[..n], &d.qd[..n]).is_ok() {
        for i in 0..model.collision.len() {
            let id = 2 * i as i32;
            let (a, b, radius) = match kin.collision_world(model, i) {
                Shape::Sphere { center, radius } => (center, center, radius),
                Shape::Capsule { a, b, radius } => (a, b, radius),
            };
            let axis = b - a;
            if axis.norm() > 1e-9 {
                let mid = Point3::from((a.coords + b.coords) / 2.0);
                let mut cyl = marker(header, "robot", id, Marker::CYLINDER, grey);
                cyl.pose = Pose { position: point(&mid.coords), orientation: z_onto(&axis) };
                cyl.scale = Point { x: 2.0 * radius, y: 2.0 * radius, z: axis.norm() };
                out.push(cyl);
            }
            let mut ends = marker(header, "robot", id + 1, Marker::SPHERE_LIST, grey);
            ends.scale = Point { x: 2.0 * radius, y: 2.0 * radius, z: 2.0 * radius };
            ends.points = vec![point(&a.coords), point(&b.coords)];
            out.push(ends);
        }
    }
    let k = d.n_points;
    let mut cps = marker(header, "control_points", 0, Marker::SPHERE_LIST, risk_colour(0.0));
    cps.scale = Point { x: 0.04, y: 0.04, z: 0.04 };
    cps.points = d.control_point[..k].iter().map(point).collect();
    cps.colors = d.risk[..k].iter().map(|&f| risk_colour(f)).collect();
    out.push(cps);
    let mut near = marker(
        header,
        "nearest",
        0,
        Marker::LINE_LIST,
        ColorRgba { r: 1.0, g: 0.5, b: 0.0, a: 1.0 },
    );
    near.scale.x = 0.005;
    for (cp, p) in d.control_point[..k].iter().zip(&d.nearest[..k]) {
        if let Some(p) = p {
            near.points.push(point(cp));
            near.points.push(point(p));
        }
    }
    out.push(near);
    let mut arrow =
        marker(header, "repulsion", 0, Marker::ARROW, ColorRgba { r: 1.0, g: 0.0, b: 1.0, a: 1.0 });
    arrow.scale = Point { x: 0.01, y: 0.02, z: 0.02 };
    arrow.points = vec![point(&d.ee_position), point(&(d.ee_position + d.ee_repulsion))];
    if d.ee_repulsion.norm() > 1e-6 {
        out.push(arrow);
    }
    let mut target =
        marker(header, "target", 0, Marker::SPHERE, ColorRgba { r: 0.1, g: 0.4, b: 1.0, a: 1.0 });
    target.pose.position = point(&d.target);
    target.scale = Point { x: 0.05, y: 0.05, z: 0.05 };
    out.push(target);
    MarkerArray { markers: out }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_control::{Mode, StepStatus};

    fn diag() -> (RobotModel, Diagnostics) {
        let model = RobotModel::builtin("lwr4").unwrap();
        let mut d = Diagnostics {
            n: model.dof(),
            n_points: model.control_points.len(),
            ..Diagnostics::default()
        };
        d.q[1] = 0.5;
        d.target = NVector3::new(0.4, 0.1, 0.6);
        d.risk[0] = 0.8;
        d.nearest[0] = Some(NVector3::new(1.0, 0.0, 0.0));
        d.d_min[1] = 0.25;
        d.ee_repulsion = NVector3::new(0.0, 0.1, 0.0);
        d.mode = Mode::Follow;
        d.status = StepStatus::HEAD_HOLDING;
        (model, d)
    }

    #[test]
    fn commands_carry_the_step_output() {
        let out = StepOutput {
            q: [1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 0.0, 9.0],
            qd: [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0, 9.0],
            qdd: [-1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 9.0],
            n: 3,
        };
        assert_eq!(position_command(&out).data, vec![1.0, 2.0, 3.0]);
        let names: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let t = trajectory_command(&out, &names, 1.25);
        assert_eq!(t.joint_names, names);
        assert_eq!(t.header.stamp, Default::default());
        let p = &t.points[0];
        assert_eq!(p.positions, vec![1.0, 2.0, 3.0]);
        assert_eq!(p.velocities, vec![0.1, 0.2, 0.3]);
        assert_eq!(p.accelerations, vec![-1.0, 0.0, 1.0]);
        assert_eq!(p.time_from_start, Duration { sec: 1, nanosec: 250_000_000 });
    }

    #[test]
    fn diagnostics_name_conditions_and_carry_extra_statuses() {
        let (model, d) = diag();
        let names: Vec<String> = model.control_points.iter().map(|c| c.name.clone()).collect();
        let stats = RuntimeStats::default();
        stats.cycles.store(10, std::sync::atomic::Ordering::Relaxed);
        stats.deadline_misses.store(1, std::sync::atomic::Ordering::Relaxed);
        let mut calls = 0;
        let fri = move || {
            calls += 1;
            ExtraStatus {
                name: "tandem: fri link".into(),
                level: Level::Warn,
                message: "quality fair".into(),
                values: vec![("calls".into(), calls.to_string())],
            }
        };
        let mut extra: Vec<Box<dyn StatusSource>> = vec![Box::new(fri)];
        let inputs = [("head", InputCount { received: 5, rejected: 2 })];
        let a = diagnostic_array(
            Header::default(),
            &d,
            &names,
            &inputs,
            "nan pose",
            &stats,
            &mut extra,
        );
        let b = diagnostic_array(
            Header::default(),
            &d,
            &names,
            &inputs,
            "nan pose",
            &stats,
            &mut extra,
        );
        let c = &a.status[0];
        assert_eq!((c.level, c.message.as_str()), (Level::Warn as u8, "head_holding"));
        let get = |s: &DiagnosticStatus, k: &str| {
            s.values.iter().find(|v| v.key == k).map(|v| v.value.clone())
        };
        assert_eq!(get(c, "mode").as_deref(), Some("follow"));
        assert_eq!(get(c, &format!("d_min.{}", names[1])).as_deref(), Some("0.25"));
        assert_eq!(get(c, &format!("risk.{}", names[0])).as_deref(), Some("0.8"));
        assert_eq!(get(&a.status[1], "head.rejected").as_deref(), Some("2"));
        assert_eq!(get(&a.status[1], "last_rejection").as_deref(), Some("nan pose"));
        assert_eq!(get(&a.status[2], "deadline_misses").as_deref(), Some("1"));
        assert_eq!(a.status[3].name, "tandem: fri link");
        assert_eq!(get(&b.status[3], "calls").as_deref(), Some("2"));
        let mut bad = d;
        bad.status |= StepStatus::SOLVER_FALLBACK;
        assert_eq!(controller_status(&bad, &names).level, Level::Error as u8);
        assert_eq!(
            controller_status(&Diagnostics { status: StepStatus::empty(), ..d }, &names).level,
            0
        );
    }

    #[test]
    fn markers_show_capsules_points_and_target() {
        let (model, mut d) = diag();
        // Control points at distinct places, so that every coordinate of every point counts.
        for i in 0..d.n_points {
            let k = i as f64;
            d.control_point[i] = NVector3::new(0.1 + 0.01 * k, -0.2 - 0.02 * k, 0.3 + 0.03 * k);
        }
        d.ee_position = NVector3::new(0.5, -0.1, 0.7);
        let close = |p: &Point, v: &NVector3<f64>| {
            (p.x - v.x).abs() < 1e-12 && (p.y - v.y).abs() < 1e-12 && (p.z - v.z).abs() < 1e-12
        };
        let mut kin = KinematicsData::new(&model);
        let m = markers(
            &Header { frame_id: "world".into(), ..Header::default() },
            &d,
            &model,
            &mut kin,
        );
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        let robot: Vec<&Marker> = m.markers.iter().filter(|m| m.ns == "robot").collect();
        assert!(robot.len() >= model.collision.len());
        // Every capsule's end spheres lie where forward kinematics puts the shape.
        forward_kinematics(&model, &mut kin, &d.q[..model.dof()], &[0.0; 7]).unwrap();
        for i in 0..model.collision.len() {
            let (a, b, r) = kin.collision_world(&model, i).segment();
            let ends = robot.iter().find(|m| m.id == 2 * i as i32 + 1).unwrap();
            assert_eq!(ends.points.len(), 2, "capsule {i}");
            assert!(close(&ends.points[0], &a.coords), "capsule {i}: {:?} vs {a}", ends.points);
            assert!(close(&ends.points[1], &b.coords), "capsule {i}: {:?} vs {b}", ends.points);
            let s = ends.scale;
            assert!([s.x, s.y, s.z].iter().all(|x| (x - 2.0 * r).abs() < 1e-12), "{s:?}");
        }
        // A cylinder's axis (its z after the orientation) runs from a to b.
        for cyl in robot.iter().filter(|m| m.r#type == Marker::CYLINDER) {
            let o = cyl.pose.orientation;
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o.w, o.x, o.y, o.z));
            let i = (cyl.id / 2) as usize;
            let (a, b, _) = kin.collision_world(&model, i).segment();
            let axis = (b - a).normalize();
            assert!((q * NVector3::z() - axis).norm() < 1e-9);
            assert!((cyl.scale.z - (b - a).norm()).abs() < 1e-12);
        }
        let cps = m.markers.iter().find(|m| m.ns == "control_points").unwrap();
        assert_eq!(cps.points.len(), d.n_points);
        for (i, p) in cps.points.iter().enumerate() {
            assert!(close(p, &d.control_point[i]), "control point {i}: {p:?}");
        }
        assert_eq!(cps.colors.len(), d.n_points);
        for (i, c) in cps.colors.iter().enumerate() {
            assert_eq!(*c, risk_colour(d.risk[i]), "control point {i}");
        }
        assert!(cps.colors[0].r > cps.colors[1].r);
        // One segment, from the only control point with a nearest point to that point.
        let near = m.markers.iter().find(|m| m.ns == "nearest").unwrap();
        assert_eq!(near.points.len(), 2);
        assert!(close(&near.points[0], &d.control_point[0]), "{:?}", near.points);
        assert!(close(&near.points[1], &NVector3::new(1.0, 0.0, 0.0)), "{:?}", near.points);
        let target = m.markers.iter().find(|m| m.ns == "target").unwrap();
        assert_eq!(target.pose.position, Point { x: 0.4, y: 0.1, z: 0.6 });
        let arrow = m.markers.iter().find(|m| m.ns == "repulsion").unwrap();
        assert_eq!(arrow.points.len(), 2);
        assert!(close(&arrow.points[0], &d.ee_position));
        assert!(close(&arrow.points[1], &(d.ee_position + d.ee_repulsion)), "{:?}", arrow.points);
        assert_eq!(clearances(&d).data[1], 0.25);
        assert_eq!(clearances(&d).data.len(), d.n_points);
    }
}
