//! The paper's figures (Figs. 11–15) as SVG and PNG with plotters: position error x/y/z,
//! pointing error, EE reaction magnitude, joint bound scaling `1 − f`, ground-truth clearance,
//! and top and 3-D views of the head, its projection, the target and the EE.
//!
//! Text needs a TrueType font (plotters' `ab_glyph` backend has none built in): the first of
//! `$TANDEM_FONT` and the usual DejaVu / Liberation paths is loaded once.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use tandem_control::columns::NAN3;

use crate::record::Record;

/// Width and height of every plot \[px\].
pub const SIZE: (u32, u32) = (960, 540);
/// At most this many points per series (the time series is decimated evenly).
const MAX_POINTS: usize = 3000;

/// Font files tried in order after `$TANDEM_FONT`.
const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Why the plots could not be drawn.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PlotError {
    /// No TrueType font for the plots' text.
    #[error("no TrueType font found (set TANDEM_FONT; tried {tried})")]
    NoFont {
        /// The places looked at.
        tried: String,
    },
    /// The plotting library failed to draw.
    #[error("drawing: {0}")]
    Draw(String),
    /// A file could not be written.
    #[error("{}: {message}", path.display())]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// Loads and registers a font once (as `sans-serif`); the error says where it looked.
pub fn font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), PlotError>> = OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var("TANDEM_FONT").ok();
        for path in env.iter().map(String::as_str).chain(FONT_PATHS.iter().copied()) {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(PlotError::NoFont { tried: FONT_PATHS.join(", ") })
    })
    .clone()
}

const COLORS: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];

/// A named series of points.
type Series = (String, Vec<(f64, f64)>);

/// A 2-D line chart.
struct Chart {
    stem: &'static str,
    title: String,
    x_label: &'static str,
    y_label: &'static str,
    series: Vec<Series>,
    equal_axes: bool,
}

fn range(series: &[Series], axis: usize) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, pts) in series {
        for p in pts {
            let v = if axis == 0 { p.0 } else { p.1 };
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

fn draw_chart<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, c: &Chart) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw(format!("{e:?}"));
    root.fill(&WHITE).map_err(e)?;
    let (mut x0, mut x1) = range(&c.series, 0);
    let (mut y0, mut y1) = range(&c.series, 1);
    if c.equal_axes {
        let half = 0.5 * (x1 - x0).max(y1 - y0) * 16.0 / 9.0f64.max(1.0);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        (x0, x1) = (cx - half, cx + half);
        let half_y = half * 9.0 / 16.0;
        (y0, y1) = (cy - half_y.max(0.5 * (y1 - y0)), cy + half_y.max(0.5 * (y1 - y0)));
    }
    let mut chart = ChartBuilder::on(root)
        .caption(&c.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart.configure_mesh().x_desc(c.x_label).y_desc(c.y_label).draw().map_err(e)?;
    for (i, (label, pts)) in c.series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        // Breaks at NaN: each finite run is its own line.
        for run in pts.split(|p| !(p.0.is_finite() && p.1.is_finite())) {
            if !run.is_empty() {
                chart
                    .draw_series(LineSeries::new(run.iter().copied(), color.stroke_width(2)))
                    .map_err(e)?;
            }
        }
        chart
            .draw_series(std::iter::once(PathElement::new(Vec::<(f64, f64)>::new(), color)))
            .map_err(e)?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

fn write_chart(dir: &Path, c: &Chart) -> Result<(), PlotError> {
    let svg = dir.join(format!("{}.svg", c.stem));
    draw_chart(&SVGBackend::new(&svg, SIZE).into_drawing_area(), c)?;
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    draw_chart(&BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area(), c)?;
    write_png(&dir.join(format!("{}.png", c.stem)), &buf)
}

/// Writes an RGB image of [`SIZE`] as a PNG file.
pub fn write_png(path: &Path, rgb: &[u8]) -> Result<(), PlotError> {
    let write = |e: &dyn std::fmt::Display| PlotError::Write {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(|e| write(&e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), SIZE.0, SIZE.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| write(&e))?;
    w.write_image_data(rgb).map_err(|e| write(&e))
}

fn decimated(record: &Record) -> impl Iterator<Item = (usize, &crate::record::Row)> {
    let step = record.rows.len().div_ceil(MAX_POINTS).max(1);
    record.rows.iter().enumerate().step_by(step)
}

fn time_series(
    record: &Record,
    label: &str,
    f: impl Fn(usize, &crate::record::Row) -> f64,
) -> Series {
    (label.to_owned(), decimated(record).map(|(k, r)| (r.diag.t, f(k, r))).collect())
}

/// 3-D view of the traces.
fn draw_3d<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    traces: &[(String, Vec<[f64; 3]>)],
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw(format!("{e:?}"));
    root.fill(&WHITE).map_err(e)?;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (_, pts) in traces {
        for p in pts.iter().filter(|p| p.iter().all(|x| x.is_finite())) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        (lo, hi) = ([0.0; 3], [1.0; 3]);
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .build_cartesian_3d(
            lo[0] - 0.05..hi[0] + 0.05,
            lo[2] - 0.05..hi[2] + 0.05,
            lo[1] - 0.05..hi[1] + 0.05,
        )
        .map_err(e)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.5;
        p.yaw = 0.6;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().draw().map_err(e)?;
    for (i, (label, pts)) in traces.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let line: Vec<(f64, f64, f64)> = pts
            .iter()
            .filter(|p| p.iter().all(|x| x.is_finite()))
            .map(|p| (p[0], p[2], p[1]))
            .collect();
        chart
            .draw_series(LineSeries::new(line, color.stroke_width(2)))
            .map_err(e)?
            .label(label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

/// Writes every plot into `dir`; returns (title, file stem) pairs for the report.
pub fn write(record: &Record, dir: &Path) -> Result<Vec<(String, String)>, PlotError> {
    font()?;
    let name = &record.scenario;
    let mut charts = vec![
        Chart {
            stem: "position_error",
            title: format!("{name}: end-effector position error"),
            x_label: "t [s]",
            y_label: "p_eed − p_ee [m]",
            series: vec![
                time_series(record, "x", |_, r| r.diag.position_error.x),
                time_series(record, "y", |_, r| r.diag.position_error.y),
                time_series(record, "z", |_, r| r.diag.position_error.z),
            ],
            equal_axes: false,
        },
        Chart {
            stem: "pointing_error",
            title: format!("{name}: pointing error"),
            x_label: "t [s]",
            y_label: "[rad]",
            series: vec![
                time_series(record, "θ", |_, r| r.diag.theta.unwrap_or(f64::NAN)),
                time_series(record, "max(0, θ − θ_d)", |_, r| {
                    r.diag.pointing_excess().unwrap_or(f64::NAN)
                }),
            ],
            equal_axes: false,
        },
        Chart {
            stem: "ee_reaction",
            title: format!("{name}: end-effector reaction magnitude"),
            x_label: "t [s]",
            y_label: "v(p_ee) [m/s]",
            series: vec![time_series(record, "EE reaction", |_, r| r.diag.ee_reaction)],
            equal_axes: false,
        },
        Chart {
            stem: "joint_scaling",
            title: format!("{name}: joint bound scaling 1 − f"),
            x_label: "t [s]",
            y_label: "1 − f",
            series: (0..record.n)
                .map(|j| {
                    time_series(record, &format!("joint {}", j + 1), move |_, r| r.diag.scale[j])
                })
                .collect(),
            equal_axes: false,
        },
        Chart {
            stem: "clearance",
            title: format!("{name}: clearance (ground truth) and depth D_min"),
            x_label: "t [s]",
            y_label: "[m]",
            series: vec![
                time_series(record, "robot ↔ human (truth)", |_, r| r.gt_human.min(1.5)),
                time_series(record, "robot ↔ obstacles (truth)", |_, r| r.gt_obstacles.min(1.5)),
                time_series(record, "min D_min (depth, ∞ → ρ)", |_, r| {
                    r.diag.d_min.iter().copied().filter(|d| !d.is_nan()).fold(record.rho, f64::min)
                }),
            ],
            equal_axes: false,
        },
    ];
    let xy = |label: &str, f: fn(&crate::record::Row) -> nalgebra::Vector3<f64>| -> Series {
        (label.to_owned(), decimated(record).map(|(_, r)| (f(r).x, f(r).y)).collect())
    };
    charts.push(Chart {
        stem: "top_view",
        title: format!("{name}: top view"),
        x_label: "x [m]",
        y_label: "y [m]",
        series: vec![
            xy("head", |r| r.head_true),
            xy("projection", |r| r.diag.head_used.unwrap_or(NAN3)),
            xy("target", |r| r.diag.target),
            xy("EE", |r| r.diag.ee_position),
        ],
        equal_axes: true,
    });
    let mut out = Vec::new();
    for c in &charts {
        write_chart(dir, c)?;
        out.push((c.title.clone(), c.stem.to_owned()));
    }
    let traces: Vec<(String, Vec<[f64; 3]>)> = [
        (
            "head",
            (|r: &crate::record::Row| r.head_true)
                as fn(&crate::record::Row) -> nalgebra::Vector3<f64>,
        ),
        ("projection", |r| r.diag.head_used.unwrap_or(NAN3)),
        ("target", |r| r.diag.target),
        ("EE", |r| r.diag.ee_position),
    ]
    .iter()
    .map(|(l, f)| {
        (
            l.to_string(),
            decimated(record)
                .map(|(_, r)| {
                    let v = f(r);
                    [v.x, v.y, v.z]
                })
                .collect(),
        )
    })
    .collect();
    let title = format!("{name}: 3-D view (x, z up, y)");
    let svg = dir.join("view_3d.svg");
    draw_3d(&SVGBackend::new(&svg, SIZE).into_drawing_area(), &title, &traces)?;
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    draw_3d(&BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area(), &title, &traces)?;
    write_png(&dir.join("view_3d.png"), &buf)?;
    out.push((title, "view_3d".to_owned()));
    Ok(out)
}
