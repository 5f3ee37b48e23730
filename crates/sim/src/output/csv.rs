//! The time series: one CSV row per control cycle, the columns documented in
//! docs/scenarios.md, "Outputs".

use std::io::Write;

use nalgebra::Vector3;
use tandem_control::columns::{COLUMNS, Value};

use crate::record::Record;

/// A number: `1.234567e-1`, `nan`, `inf`, `-inf`.
fn f(out: &mut impl Write, x: f64) -> std::io::Result<()> {
    if x.is_finite() {
        write!(out, "{x:.6e}")
    } else if x.is_nan() {
        write!(out, "nan")
    } else if x > 0.0 {
        write!(out, "inf")
    } else {
        write!(out, "-inf")
    }
}

/// The header line's column names: the controller's columns
/// ([`tandem_control::columns::COLUMNS`]), vectors as `name_x`, `name_y`, `name_z`, per-joint
/// values as `name_1` … `name_n`, per-point values as `name_<point>`; then the ground truth.
pub fn columns(record: &Record) -> Vec<String> {
    let mut c = Vec::new();
    let xyz = |c: &mut Vec<String>, stem: &str| {
        c.extend(["x", "y", "z"].map(|a| format!("{stem}_{a}")));
    };
    let Some(first) = record.rows.first() else {
        return c;
    };
    for col in &COLUMNS {
        match (col.read)(&first.diag) {
            Value::Number(_) | Value::Count(_) | Value::Label(_) => c.push(col.name.to_owned()),
            Value::Vector(_) => xyz(&mut c, col.name),
            Value::Joints(_) => c.extend((1..=record.n).map(|j| format!("{}_{j}", col.name))),
            Value::Points(_) => {
                c.extend(record.control_points.iter().map(|p| format!("{}_{p}", col.name)));
            }
            Value::PointVectors(_) => {
                for p in &record.control_points {
                    xyz(&mut c, &format!("{}_{p}", col.name));
                }
            }
        }
    }
    xyz(&mut c, "head_true");
    c.extend(record.gt_names.iter().map(|g| format!("gt_{g}")));
    c.extend(["gt_obstacles", "obstructed", "step_wall_s"].map(String::from));
    c
}

/// Writes the whole time series.
pub fn write(record: &Record, out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "{}", columns(record).join(","))?;
    for (k, r) in record.rows.iter().enumerate() {
        for (i, col) in COLUMNS.iter().enumerate() {
            if i > 0 {
                write!(out, ",")?;
            }
            match (col.read)(&r.diag) {
                Value::Number(x) => f(out, x)?,
                Value::Count(n) => write!(out, "{n}")?,
                Value::Label(s) => write!(out, "{s}")?,
                Value::Vector(v) => values(out, v.iter().copied())?,
                Value::Joints(xs) | Value::Points(xs) => values(out, xs.iter().copied())?,
                Value::PointVectors(vs) => {
                    let nan = Vector3::repeat(f64::NAN);
                    values(out, vs.iter().flat_map(|v| v.unwrap_or(nan).data.0[0]))?
                }
            }
        }
        write!(out, ",")?;
        values(out, r.head_true.iter().copied())?;
        for x in record.gt_row(k) {
            write!(out, ",")?;
            f(out, *x)?;
        }
        write!(out, ",")?;
        f(out, r.gt_obstacles)?;
        write!(out, ",{},", r.obstructed as u8)?;
        f(out, r.step_wall_s)?;
        writeln!(out)?;
    }
    Ok(())
}

/// Comma-separated numbers (no leading comma).
fn values(out: &mut impl Write, xs: impl Iterator<Item = f64>) -> std::io::Result<()> {
    for (i, x) in xs.enumerate() {
        if i > 0 {
            write!(out, ",")?;
        }
        f(out, x)?;
    }
    Ok(())
}
