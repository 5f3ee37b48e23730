//! The one table of a cycle's recorded quantities: each column's name, unit and meaning, and how
//! it is read from the [`Diagnostics`]. The simulator's CSV and MCAP, the ROS node's
//! `/diagnostics` and the web snapshot take their names from here (docs/scenarios.md,
//! "Outputs", lists the table; the simulator adds its ground-truth columns).

use nalgebra::Vector3;

use crate::diagnostics::{Diagnostics, StepStatus};

/// One column's value in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value<'a> {
    /// A number (NaN: none this cycle).
    Number(f64),
    /// A count or a set of bits.
    Count(u64),
    /// A world-frame vector (NaN components: none this cycle).
    Vector(Vector3<f64>),
    /// One number per joint.
    Joints(&'a [f64]),
    /// One number per control point.
    Points(&'a [f64]),
    /// One world-frame vector per control point (None: none this cycle).
    PointVectors(&'a [Option<Vector3<f64>>]),
    /// A name (a mode, a state).
    Label(&'static str),
}

/// One quantity of the record.
#[derive(Debug, Clone, Copy)]
pub struct Column {
    /// The quantity's one name (CSV column stem, diagnostics key, snapshot key).
    pub name: &'static str,
    /// SI unit (`1`: dimensionless; empty for counts and names).
    pub unit: &'static str,
    /// What it is, with the equation number of docs/equations.md where there is one.
    pub doc: &'static str,
    /// Reads it from a cycle's diagnostics.
    pub read: for<'a> fn(&'a Diagnostics) -> Value<'a>,
}

/// A vector that does not exist this cycle (as recorded).
pub const NAN3: Vector3<f64> = Vector3::new(f64::NAN, f64::NAN, f64::NAN);

fn or_nan(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// The columns, in recording order.
pub const COLUMNS: [Column; 34] = [
    Column { name: "t", unit: "s", doc: "controller time", read: |d| Value::Number(d.t) },
    Column {
        name: "mode",
        unit: "",
        doc: "the mode in effect (stop while the head is lost)",
        read: |d| Value::Label(d.mode.as_str()),
    },
    Column {
        name: "requested_mode",
        unit: "",
        doc: "the mode the operator chose",
        read: |d| Value::Label(d.requested_mode.as_str()),
    },
    Column {
        name: "status",
        unit: "",
        doc: "the step's conditions as bits (docs/controller.md, \"Status bits\")",
        read: |d| Value::Count(u64::from(d.status.bits())),
    },
    Column {
        name: "head_status",
        unit: "",
        doc: "the head input's state: tracking, holding or lost",
        read: |d| Value::Label(d.head_status.as_str()),
    },
    Column {
        name: "head_rejection",
        unit: "",
        doc: "why the latest head sample was not used (none: it was)",
        read: |d| Value::Label(d.head_rejection.map_or("none", |r| r.as_str())),
    },
    Column {
        name: "head_raw",
        unit: "m",
        doc: "the last accepted head position (raw tracker sample)",
        read: |d| Value::Vector(d.head_raw.map_or(NAN3, |h| h.0)),
    },
    Column {
        name: "head_used",
        unit: "m",
        doc: "the head point the task is built from, after the task limit check (p̄_s)",
        read: |d| Value::Vector(d.head_used.unwrap_or(NAN3)),
    },
    Column {
        name: "target",
        unit: "m",
        doc: "the target p_eed",
        read: |d| Value::Vector(d.target),
    },
    Column {
        name: "ee_position",
        unit: "m",
        doc: "the end-effector position p_ee",
        read: |d| Value::Vector(d.ee_position),
    },
    Column {
        name: "position_error",
        unit: "m",
        doc: "p_eed − p_ee",
        read: |d| Value::Vector(d.position_error),
    },
    Column {
        name: "position_error_norm",
        unit: "m",
        doc: "|p_eed − p_ee|",
        read: |d| Value::Number(d.position_error.norm()),
    },
    Column {
        name: "theta",
        unit: "rad",
        doc: "the pointing angle θ (NaN without a head reference)",
        read: |d| Value::Number(or_nan(d.theta)),
    },
    Column { name: "theta_d", unit: "rad", doc: "θ_d", read: |d| Value::Number(d.theta_d) },
    Column {
        name: "pointing_error",
        unit: "1",
        doc: "e_rp = cos θ_d − cos θ (8)",
        read: |d| Value::Number(or_nan(d.pointing_error)),
    },
    Column {
        name: "pointing_excess",
        unit: "rad",
        doc: "how far the pointing is outside the relaxed cone, max(0, θ − θ_d)",
        read: |d| Value::Number(or_nan(d.pointing_excess())),
    },
    Column {
        name: "speed",
        unit: "m/s",
        doc: "the task speed v_k (19)",
        read: |d| Value::Number(d.speed),
    },
    Column {
        name: "ee_reaction",
        unit: "m/s",
        doc: "the end-effector reaction magnitude v(p_ee) (13)",
        read: |d| Value::Number(d.ee_reaction),
    },
    Column {
        name: "ee_repulsion",
        unit: "m/s",
        doc: "the end-effector repulsion velocity v(p_ee) ū_mean of (10)/(13)",
        read: |d| Value::Vector(d.ee_repulsion),
    },
    Column {
        name: "min_clearance",
        unit: "m",
        doc: "the smallest clearance of any control point (inf: nothing within ρ)",
        read: |d| Value::Number(d.min_clearance),
    },
    Column {
        name: "ssm_protective_distance",
        unit: "m",
        doc: "ISO/TS 15066 protective separation distance at the tool's speed",
        read: |d| Value::Number(d.ssm_protective_distance),
    },
    Column {
        name: "ssm_margin",
        unit: "m",
        doc: "min_clearance − ssm_protective_distance (negative: SSM would stop)",
        read: |d| Value::Number(d.ssm_margin),
    },
    Column {
        name: "ssm_speed_limit",
        unit: "m/s",
        doc: "the SSM speed limit at the current clearance",
        read: |d| Value::Number(d.ssm_speed_limit),
    },
    Column {
        name: "d_min",
        unit: "m",
        doc: "each control point's depth-space clearance D_min (inf: nothing within ρ, NaN: no fresh depth)",
        read: |d| Value::Points(&d.d_min[..d.n_points]),
    },
    Column {
        name: "risk",
        unit: "1",
        doc: "each control point's risk f (21)",
        read: |d| Value::Points(&d.risk[..d.n_points]),
    },
    Column {
        name: "nearest",
        unit: "m",
        doc: "each control point's nearest obstacle point",
        read: |d| Value::PointVectors(&d.nearest[..d.n_points]),
    },
    Column {
        name: "scale",
        unit: "1",
        doc: "each joint's bound scaling 1 − f (23)",
        read: |d| Value::Joints(&d.scale[..d.n]),
    },
    Column { name: "q", unit: "rad", doc: "joint positions", read: |d| Value::Joints(&d.q[..d.n]) },
    Column {
        name: "qd",
        unit: "rad/s",
        doc: "joint velocities",
        read: |d| Value::Joints(&d.qd[..d.n]),
    },
    Column {
        name: "qdd",
        unit: "rad/s²",
        doc: "the commanded joint accelerations",
        read: |d| Value::Joints(&d.qdd[..d.n]),
    },
    Column {
        name: "s1",
        unit: "1",
        doc: "SNS scale of the position task",
        read: |d| Value::Number(d.s1),
    },
    Column {
        name: "s2",
        unit: "1",
        doc: "SNS scale of the pointing objective",
        read: |d| Value::Number(d.s2),
    },
    Column {
        name: "saturated",
        unit: "",
        doc: "the number of saturated joints",
        read: |d| Value::Count(d.saturated as u64),
    },
    Column {
        name: "sns_status",
        unit: "",
        doc: "the solver's status (none: not run)",
        read: |d| Value::Label(d.sns_status.map_or("none", |s| s.as_str())),
    },
];

/// The conditions that make a cycle an error (the others are warnings).
const ERRORS: [StepStatus; 3] =
    [StepStatus::BAD_ROBOT_STATE, StepStatus::SOLVER_FALLBACK, StepStatus::DEPTH_REJECTED];

/// A cycle's severity, as `diagnostic_msgs/DiagnosticStatus` numbers it: 0 no condition, 2 an
/// error (bad robot state, solver fallback, depth rejected), 1 any other condition.
pub fn level(status: StepStatus) -> u8 {
    if status.is_empty() {
        0
    } else if ERRORS.iter().any(|&c| status.contains(c)) {
        2
    } else {
        1
    }
}

/// `ok`, or the names of the set conditions, comma-separated.
pub fn message(status: StepStatus) -> String {
    let names: Vec<&str> = status.names().collect();
    if names.is_empty() { "ok".to_owned() } else { names.join(", ") }
}

/// The column named `name`.
pub fn column(name: &str) -> Option<&'static Column> {
    COLUMNS.iter().find(|c| c.name == name)
}

/// The record as key–value text, as a `diagnostic_msgs/KeyValue` list carries it: numbers in
/// Rust's shortest round-trip form (`inf`, `NaN`), vectors and per-joint values comma-joined,
/// per-point values one key each, `name.point` (`d_min.tool_tip`).
pub fn key_values(d: &Diagnostics, points: &[String], mut put: impl FnMut(String, String)) {
    use std::fmt::Write;
    let join = |xs: &mut dyn Iterator<Item = f64>| {
        let mut s = String::new();
        for (i, x) in xs.enumerate() {
            let _ = write!(s, "{}{x}", if i > 0 { "," } else { "" });
        }
        s
    };
    for c in &COLUMNS {
        match (c.read)(d) {
            Value::Number(x) => put(c.name.into(), x.to_string()),
            Value::Count(k) => put(c.name.into(), k.to_string()),
            Value::Label(s) => put(c.name.into(), s.into()),
            Value::Vector(v) => put(c.name.into(), join(&mut v.iter().copied())),
            Value::Joints(xs) => put(c.name.into(), join(&mut xs.iter().copied())),
            Value::Points(xs) => {
                for (p, x) in points.iter().zip(xs) {
                    put(format!("{}.{p}", c.name), x.to_string());
                }
            }
            Value::PointVectors(vs) => {
                for (p, v) in points.iter().zip(vs) {
                    let v = v.unwrap_or(NAN3);
                    put(format!("{}.{p}", c.name), join(&mut v.iter().copied()));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_has_one_name_and_is_documented_with_its_unit() {
        let doc = include_str!("../../../docs/scenarios.md");
        let table: Vec<&str> = doc.lines().filter(|l| l.starts_with("| `")).collect();
        for (i, c) in COLUMNS.iter().enumerate() {
            assert!(COLUMNS[..i].iter().all(|o| o.name != c.name), "{} twice", c.name);
            let unit = if c.unit.is_empty() { "—" } else { c.unit };
            let row = format!("| `{}` | {unit} |", c.name);
            assert!(table.iter().any(|l| l.starts_with(&row)), "docs/scenarios.md lacks {row}");
        }
    }

    #[test]
    fn key_values_read_back_exactly() {
        let mut d = Diagnostics {
            n: 2,
            n_points: 1,
            t: 0.1 + 0.2,
            theta: Some(1.0 / 3.0),
            min_clearance: f64::INFINITY,
            ..Diagnostics::default()
        };
        d.q[..2].copy_from_slice(&[0.5, -1.0 / 7.0]);
        d.d_min[0] = f64::NAN;
        d.nearest[0] = Some(Vector3::new(1.0, 2.0, 3.0));
        let mut kv = std::collections::BTreeMap::new();
        key_values(&d, &["tool_tip".to_owned()], |k, v| {
            assert!(kv.insert(k, v).is_none(), "a key twice");
        });
        let num = |k: &str| kv[k].parse::<f64>().unwrap();
        assert_eq!(num("t"), 0.1 + 0.2);
        assert_eq!(num("theta"), 1.0 / 3.0);
        assert_eq!(num("min_clearance"), f64::INFINITY);
        assert!(num("d_min.tool_tip").is_nan());
        assert!(num("pointing_error").is_nan(), "no pointing error: NaN");
        let q: Vec<f64> = kv["q"].split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(q, [0.5, -1.0 / 7.0]);
        assert_eq!(kv["nearest.tool_tip"], "1,2,3");
        assert_eq!((kv["mode"].as_str(), kv["head_status"].as_str()), ("stop", "lost"));
        assert_eq!(kv["sns_status"], "none");
        // One key per column, per-point columns one per point.
        assert_eq!(kv.len(), COLUMNS.len());
    }

    #[test]
    fn levels_follow_the_conditions() {
        assert_eq!((level(StepStatus::empty()), message(StepStatus::empty()).as_str()), (0, "ok"));
        let warn = StepStatus::HEAD_HOLDING | StepStatus::BOX_BRAKING;
        assert_eq!((level(warn), message(warn).as_str()), (1, "head_holding, box_braking"));
        assert_eq!(level(warn | StepStatus::SOLVER_FALLBACK), 2);
    }
}
