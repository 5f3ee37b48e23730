//! The campaign's `report.md` and its plots (plotters, PNG + SVG, as the runs' plots): the
//! distribution of the minimum clearance to the person per episode, of the robot's approach
//! speed at contacts and near contacts, and of the fault reaction and safe-state times.

use std::fmt::Write as _;
use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;

use crate::attribution::{Cause, Event};
use crate::campaign::{Campaign, MEASURES};

use tandem_sim::output::plots::{PlotError, SIZE, write_png};
/// Bins of every histogram.
const BINS: usize = 30;

/// A histogram of one or more named samples over a common range.
struct Histogram {
    stem: &'static str,
    title: &'static str,
    x_label: &'static str,
    samples: Vec<(&'static str, Vec<f64>)>,
    /// A logarithmic count axis: where one sample outnumbers another by orders of magnitude
    /// (person-caused events at speed 0 beside the robot-caused tail).
    log_counts: bool,
}

const COLORS: [RGBColor; 3] =
    [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, h: &Histogram) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw(format!("{e:?}"));
    root.fill(&WHITE).map_err(e)?;
    let all = h.samples.iter().flat_map(|(_, v)| v.iter().copied());
    let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), v| (l.min(v), u.max(v)));
    let (lo, hi) =
        if lo.is_finite() { (lo, if hi > lo { hi } else { lo + 1e-3 }) } else { (0.0, 1.0) };
    let width = (hi - lo) / BINS as f64;
    let counts: Vec<Vec<usize>> = h
        .samples
        .iter()
        .map(|(_, v)| {
            let mut c = vec![0; BINS];
            for x in v {
                c[(((x - lo) / width) as usize).min(BINS - 1)] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(0).max(1) as f64;
    let x = Bins { lo, hi, width };
    if h.log_counts {
        // A bar of one count stays visible on the log axis: it starts at half a count.
        bars(root, h, &counts, x, (0.5..top * 2.0).log_scale(), 0.5, "count (log)")
    } else {
        bars(root, h, &counts, x, 0.0..top * 1.1, 0.0, "count")
    }
}

/// The x axis of a histogram: its range and the width of a bin.
#[derive(Clone, Copy)]
struct Bins {
    lo: f64,
    hi: f64,
    width: f64,
}

/// Draws the bars of `counts` (one row per sample) on the count axis `y`, from `base` up.
fn bars<DB: DrawingBackend, Y>(
    root: &DrawingArea<DB, Shift>,
    h: &Histogram,
    counts: &[Vec<usize>],
    x: Bins,
    y: Y,
    base: f64,
    y_desc: &str,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw(format!("{e:?}"));
    let mut chart = ChartBuilder::on(root)
        .caption(h.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(60)
        .build_cartesian_2d(x.lo..x.hi, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(h.x_label)
        .y_desc(y_desc)
        .y_label_formatter(&|n| format!("{n:.0}"))
        .draw()
        .map_err(e)?;
    let k = h.samples.len().max(1) as f64;
    for (i, ((label, _), c)) in h.samples.iter().zip(counts).enumerate() {
        let color = COLORS[i % COLORS.len()];
        let bars = c.iter().enumerate().filter(|(_, n)| **n > 0).map(|(b, n)| {
            let x0 = x.lo + x.width * (b as f64 + i as f64 / k);
            Rectangle::new([(x0, base), (x0 + x.width / k, *n as f64)], color.filled())
        });
        chart
            .draw_series(bars)
            .map_err(e)?
            .label(*label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    if h.samples.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Writes the plots into `dir`; returns `(title, stem)` of each.
pub fn plots(c: &Campaign, dir: &Path) -> Result<Vec<(String, String)>, PlotError> {
    tandem_sim::output::plots::font()?;
    let near = |cause: Cause| -> Vec<f64> {
        c.events
            .iter()
            .filter(|e| e.event.cause == cause)
            .map(|e| e.event.robot_approach_mps)
            .collect()
    };
    let histograms = [
        Histogram {
            stem: "min_clearance",
            title: "Minimum clearance to the person per episode (ground truth)",
            x_label: "clearance [m]",
            samples: vec![(
                "person",
                c.episodes.iter().filter_map(|r| r.contacts.min_clearance_human_m).collect(),
            )],
            log_counts: false,
        },
        Histogram {
            stem: "approach_speed",
            title: "Robot approach speed at contacts and near contacts",
            x_label: "approach speed [m/s]",
            samples: vec![
                ("person-caused", near(Cause::Person)),
                ("robot-caused", near(Cause::Robot)),
            ],
            log_counts: true,
        },
        Histogram {
            stem: "fault_times",
            title: "Fault reaction and time to the safe state",
            x_label: "time from the fault's start [s]",
            samples: vec![
                ("reaction", c.faults.iter().filter_map(|f| f.fault.reaction_s).collect()),
                ("safe state", c.faults.iter().filter_map(|f| f.fault.safe_s).collect()),
            ],
            log_counts: false,
        },
    ];
    let mut out = Vec::new();
    for h in &histograms {
        let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        draw(&BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area(), h)?;
        write_png(&dir.join(format!("{}.png", h.stem)), &rgb)?;
        let svg = dir.join(format!("{}.svg", h.stem));
        draw(&SVGBackend::new(&svg, SIZE).into_drawing_area(), h)?;
        out.push((h.title.to_owned(), h.stem.to_owned()));
    }
    Ok(out)
}

/// The classes of what the controller perceived at a robot-caused event (upper bound of the
/// nearest body point's clearance \[m\], label; docs/validation.md, "Contact attribution"):
/// inside a point's ball (C12 holds its joints), within the default contact margin (C10: no
/// motion toward the nearest pixel), within the depth the self-removal can hide in front of a
/// link (docs/depth.md: padding 0.03 + margin 0.05 + the noise term, ≈ 0.1 m at 2 m), within ρ.
const PERCEIVED: [(f64, &str); 4] = [
    (0.0, "≤ 0 (inside a body point's ball: C12)"),
    (0.04, "0–0.04 m (the default contact margin: C10)"),
    (0.1, "0.04–0.1 m (what the self-removal can hide in front of a link)"),
    (f64::INFINITY, "> 0.1 m"),
];

/// The class of a perceived clearance: the first of [`PERCEIVED`] whose upper bound it does not
/// exceed, or `PERCEIVED.len()` for none (nothing within ρ, or no fresh depth).
fn perceived_class(p: Option<f64>) -> usize {
    p.and_then(|d| PERCEIVED.iter().position(|&(up, _)| d <= up)).unwrap_or(PERCEIVED.len())
}

/// A table of the robot-caused contact and near-contact cycles by class: one row per label,
/// `class` giving an event's row (an index out of range counts in no row).
fn class_table(
    c: &Campaign,
    s: &mut String,
    head: &str,
    labels: &[String],
    class: impl Fn(&Event) -> usize,
) {
    let _ = writeln!(s, "{head}\n\n| | contact cycles | near-contact cycles |\n|---|---|---|");
    for (i, label) in labels.iter().enumerate() {
        let of = |contact: bool| {
            c.events
                .iter()
                .filter(|r| r.event.cause == Cause::Robot && r.event.contact == contact)
                .filter(|r| class(&r.event) == i)
                .count()
        };
        let _ = writeln!(s, "| {label} | {} | {} |", of(true), of(false));
    }
}

/// The label for events whose class is "nothing perceived".
const NOTHING: &str = "nothing within ρ, or no fresh depth";

/// Robot-caused events by what the controller perceived ([`PERCEIVED`], then [`NOTHING`]).
fn perceived_table(c: &Campaign, s: &mut String) {
    let labels: Vec<String> =
        PERCEIVED.iter().map(|&(_, l)| l.to_owned()).chain([NOTHING.to_owned()]).collect();
    class_table(
        c,
        s,
        "\n## Robot-caused events by what the controller perceived\n\nThe nearest body point's perceived clearance (`d_min`, the end-effector point left out) at each robot-caused cycle.",
        &labels,
        |e| perceived_class(e.perceived_m),
    );
}

/// The class of an event's site ([`Event::point_gap_m`], [`Event::point_perceived_m`]): outside
/// every body point's ball (0), or inside the nearest one by what that point perceived
/// (1 + [`perceived_class`]).
fn site_class(e: &Event) -> usize {
    match e.point_gap_m {
        Some(gap) if gap <= 0.0 => 1 + perceived_class(e.point_perceived_m),
        _ => 0,
    }
}

/// Robot-caused events by where on the arm: by link (most first), and by whether the site lies
/// inside a body point's ball and what that point perceived ([`site_class`]).
fn site_tables(c: &Campaign, s: &mut String) {
    let robot = c.events.iter().filter(|r| r.event.cause == Cause::Robot);
    let mut links: Vec<(String, usize)> = Vec::new();
    for r in robot {
        match links.iter_mut().find(|(l, _)| *l == r.event.link) {
            Some((_, n)) => *n += 1,
            None => links.push((r.event.link.clone(), 1)),
        }
    }
    links.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    let labels: Vec<String> = links.iter().map(|(l, _)| format!("`{l}`")).collect();
    class_table(
        c,
        s,
        "\n## Robot-caused events by where on the arm\n\nThe link whose collision shape is nearest the body.",
        &labels,
        |e| links.iter().position(|(l, _)| *l == e.link).unwrap_or(usize::MAX),
    );
    let labels: Vec<String> = std::iter::once("outside every body point's ball".to_owned())
        .chain(PERCEIVED.iter().map(|&(_, l)| format!("inside, the point perceived {l}")))
        .chain([format!("inside, the point perceived {NOTHING}")])
        .collect();
    class_table(
        c,
        s,
        "\nThe site (the nearest point of that shape) against the body point whose ball is nearest it, and what that point perceived.",
        &labels,
        site_class,
    );
}

fn opt(v: Option<f64>, scale: f64, unit: &str) -> String {
    v.map_or("—".into(), |v| format!("{:.1} {unit}", v * scale))
}

/// The parameters of `params` that differ from the shipped ones, as `key = value (shipped
/// value)`, nested tables' keys dotted (`ssm.v_human`), a key one side leaves unset (an
/// optional parameter such as `damping`) as `unset`; "the shipped parameters" when none do.
pub fn controller_changes(params: &tandem_control::ControllerParams) -> String {
    fn flat(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    flat(&format!("{prefix}{k}."), v, out);
                }
            }
            v => out.push((prefix.trim_end_matches('.').to_owned(), v.to_string())),
        }
    }
    let table = |p: &tandem_control::ControllerParams| {
        let mut out = Vec::new();
        toml::Value::try_from(p).map(|v| flat("", &v, &mut out)).map(|()| out)
    };
    let (now, shipped) = match (table(params), table(&Default::default())) {
        (Ok(now), Ok(shipped)) => (now, shipped),
        (Err(e), _) | (_, Err(e)) => return format!("not listed ({e})"),
    };
    let value = |t: &[(String, String)], k: &str| {
        t.iter().find(|(s, _)| s == k).map_or_else(|| "unset".to_owned(), |(_, v)| v.clone())
    };
    let mut keys: Vec<&str> = now.iter().chain(&shipped).map(|(k, _)| k.as_str()).collect();
    keys.sort_unstable();
    keys.dedup();
    let changes: Vec<String> = keys
        .into_iter()
        .filter_map(|k| {
            let (v, was) = (value(&now, k), value(&shipped, k));
            (v != was).then(|| format!("`{k}` = {v} (shipped {was})"))
        })
        .collect();
    if changes.is_empty() { "the shipped parameters".into() } else { changes.join(", ") }
}

/// The report: the campaign, the totals, the faults by kind, the worst episodes with their
/// replay commands, and the plots.
pub fn markdown(c: &Campaign, plots: &[(String, String)]) -> String {
    let t = c.totals();
    let mut s = String::new();
    let shard = c.shard.map_or(String::new(), |sh| format!(", shard {sh}"));
    let _ = writeln!(
        s,
        "# Validation campaign: profile `{}` v{}, seed {}{shard}\n",
        c.profile, c.profile_version, c.seed
    );
    let _ = writeln!(
        s,
        "{} of {} episodes, {:.0} s simulated in {:.0} s of wall time ({:.1}× real time). Near contact: clearance below {} mm. Definitions: docs/validation.md.\n",
        t.episodes,
        c.episodes_total,
        t.simulated_s,
        t.wall_s,
        t.realtime_factor,
        c.near_contact_m * 1e3
    );
    let _ = writeln!(s, "Controller: {}.\n", controller_changes(&c.controller));
    let _ = writeln!(s, "| total | value |\n|---|---|");
    let rows: [(&str, String); 18] = [
        ("completed / failed to run", format!("{} / {}", t.completed, t.failed_to_run)),
        ("joint bound violations (joint-cycles)", t.bound_violations.to_string()),
        ("guard interventions at the robot port (cycles)", t.guard_interventions.to_string()),
        ("solver fallbacks (cycles, C5)", t.solver_fallbacks.to_string()),
        ("contacts, robot-caused (cycles)", t.contacts.contacts_robot_caused.to_string()),
        ("contacts, person-caused (cycles)", t.contacts.contacts_person_caused.to_string()),
        (
            "contacts begun by the robot / by a person (onsets)",
            format!(
                "{} / {}",
                t.contacts.contact_onsets_robot_caused, t.contacts.contact_onsets_person_caused
            ),
        ),
        ("near contacts, robot-caused (cycles)", t.contacts.near_contacts_robot_caused.to_string()),
        (
            "near contacts, person-caused (cycles)",
            t.contacts.near_contacts_person_caused.to_string(),
        ),
        ("minimum clearance to the person", opt(t.contacts.min_clearance_human_m, 1e3, "mm")),
        ("minimum clearance to an obstacle", opt(t.contacts.min_clearance_obstacles_m, 1e3, "mm")),
        (
            "fastest robot approach at a (near) contact",
            opt(t.contacts.max_robot_approach_mps, 1e3, "mm/s"),
        ),
        (
            "fastest robot approach at a contact it began",
            opt(t.contacts.max_robot_onset_approach_mps, 1e3, "mm/s"),
        ),
        (
            "faults / judged / late",
            format!("{} / {} / {}", t.faults, t.faults_judged, t.faults_late),
        ),
        ("deadline misses", t.deadline_misses.to_string()),
        ("draws refused by construction", t.infeasible_draws.to_string()),
        ("draws rejected by the scenario validator", t.rejected_draws.to_string()),
        ("simulated time", format!("{:.0} s", t.simulated_s)),
    ];
    for (k, v) in rows {
        let _ = writeln!(s, "| {k} | {v} |");
    }
    perceived_table(c, &mut s);
    site_tables(c, &mut s);
    let _ = writeln!(
        s,
        "\n## Faults by kind\n\n| kind | injected | judged | late | longest reaction | longest to safe state |\n|---|---|---|---|---|---|"
    );
    for kind in ["tracker_dropout", "nan_pose", "frozen_camera", "wrong_size_frame"] {
        let f: Vec<_> = c.faults.iter().filter(|f| f.fault.kind == kind).collect();
        let max = |g: fn(&crate::campaign::FaultRow) -> Option<f64>| {
            f.iter()
                .copied()
                .filter_map(g)
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
        };
        let _ = writeln!(
            s,
            "| `{kind}` | {} | {} | {} | {} | {} |",
            f.len(),
            f.iter().filter(|x| x.fault.judged).count(),
            f.iter().filter(|x| x.fault.late).count(),
            opt(max(|x| x.fault.reaction_s), 1e3, "ms"),
            opt(max(|x| x.fault.safe_s), 1e3, "ms"),
        );
    }
    let _ = writeln!(
        s,
        "\n## Worst episodes\n\nReplay one with `tandem run <dir>/episodes/<id>.toml`.\n"
    );
    for m in MEASURES {
        let worst = c.worst(m);
        if worst.is_empty() {
            continue;
        }
        // Counts as whole numbers, the rest to 4 decimals in their SI unit.
        let value = |v: f64| if v.fract() == 0.0 { format!("{v:.0}") } else { format!("{v:.4}") };
        let list: Vec<String> =
            worst.iter().map(|(r, v)| format!("`{}` ({}, {})", r.id, r.robot, value(*v))).collect();
        let _ = writeln!(s, "- **{}** (`{}`): {}", m.title, m.key, list.join(", "));
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Distributions\n");
        for (title, stem) in plots {
            let _ = writeln!(s, "![{title}]({stem}.png)\n");
        }
    }
    s
}

/// `report.md` as a page that opens in any browser (`report.html`): the same text, tables and
/// plots, rendered by pulldown-cmark (CommonMark with tables).
pub fn html(markdown: &str) -> String {
    let parser = pulldown_cmark::Parser::new_ext(markdown, pulldown_cmark::Options::ENABLE_TABLES);
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, parser);
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>Tandem validation campaign</title>\n<style>{HTML_STYLE}</style>\n</head>\n<body>\n{body}</body>\n</html>\n"
    )
}

const HTML_STYLE: &str = "body{font-family:sans-serif;max-width:64em;margin:2em auto;padding:0 1em}\
    table{border-collapse:collapse}th,td{border:1px solid #bbb;padding:.2em .5em;text-align:left}\
    img{max-width:100%}";

#[cfg(test)]
mod tests {
    use super::{controller_changes, html, perceived_class, site_class};
    use crate::attribution::{Cause, Event};

    /// The report's controller line lists exactly the parameters that differ from the shipped
    /// ones, whichever side leaves one unset.
    #[test]
    fn the_report_names_the_controller_parameters_that_are_not_the_shipped_ones() {
        let shipped = tandem_control::ControllerParams::default();
        assert_eq!(controller_changes(&shipped), "the shipped parameters");
        let mut p = shipped.clone();
        p.contact_margin = 0.1;
        p.ssm.v_human = 2.0;
        assert_eq!(
            controller_changes(&p),
            format!(
                "`contact_margin` = 0.1 (shipped 0.04), `ssm.v_human` = 2.0 (shipped {:?})",
                shipped.ssm.v_human
            )
        );
        // An optional parameter the shipped table leaves unset.
        p.damping = Some(2.0);
        assert!(
            controller_changes(&p).starts_with(
                "`contact_margin` = 0.1 (shipped 0.04), `damping` = 2.0 (shipped unset)"
            ),
            "{}",
            controller_changes(&p)
        );
    }

    /// The page carries the report's tables, code and plots as HTML elements.
    #[test]
    fn the_html_report_renders_tables_and_plots() {
        let page = html("# T\n\n| total | value |\n|---|---|\n| `a` | 1 |\n\n![plot](p.png)\n");
        assert!(page.starts_with("<!DOCTYPE html>"));
        assert!(page.contains("<h1>T</h1>"));
        assert!(page.contains("<th>total</th>"));
        assert!(page.contains("<td><code>a</code></td>"));
        assert!(page.contains("<img src=\"p.png\" alt=\"plot\" />"));
        assert!(page.trim_end().ends_with("</html>"));
    }

    /// Each bound belongs to the class below it (`≤`), and an empty value is the last class.
    #[test]
    fn a_perceived_clearance_falls_in_its_class_at_the_edges() {
        let cases = [
            (Some(-0.02), 0),
            (Some(0.0), 0),
            (Some(1e-6), 1),
            (Some(0.04), 1),
            (Some(0.0401), 2),
            (Some(0.1), 2),
            (Some(0.1001), 3),
            (Some(0.29), 3),
            (None, 4),
        ];
        for (p, want) in cases {
            assert_eq!(perceived_class(p), want, "{p:?}");
        }
    }

    /// A site on a ball's surface is inside it; its class is then what the point perceived.
    #[test]
    fn a_site_is_inside_a_ball_up_to_its_surface() {
        let event = |gap: Option<f64>, perceived: Option<f64>| Event {
            t: 0.0,
            body: "human".into(),
            clearance_m: 0.0,
            contact: true,
            onset: true,
            cause: Cause::Robot,
            robot_approach_mps: 0.0,
            perceived_m: None,
            link: "l".into(),
            point: "p".into(),
            point_gap_m: gap,
            point_perceived_m: perceived,
        };
        let cases = [
            (None, Some(0.0), 0),
            (Some(1e-9), Some(0.0), 0),
            (Some(0.0), Some(0.0), 1),
            (Some(-0.01), Some(0.04), 2),
            (Some(-0.01), Some(0.1), 3),
            (Some(-0.01), Some(0.2), 4),
            (Some(-0.01), None, 5),
        ];
        for (gap, perceived, want) in cases {
            assert_eq!(site_class(&event(gap, perceived)), want, "{gap:?} {perceived:?}");
        }
    }
}
