//! `report.html` of one run folder, from what the folder holds (report.json and run.mcap, or a
//! SIL case's trace) read as the evaluation reads it (runfile::signals): outcome and ending,
//! tracking (path and errors in the funnel), torques, timing, injections and events on one time
//! line, the drives per axis, the link, what the recording lost, and report.json whole.

use super::chart::{self, Chart, Line, BLUE, GREEN, GREY, ORANGE, PALETTE, RED};
use super::{esc, figure, flatten, kv_table, page, text, value};
use crate::runfile::signals;
use anyhow::{Context, Result};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use verdict::{Mode, Recording, Signal};

/// The mode a folder's report says it ran in.
pub fn mode_of(report: &Value) -> Mode {
    match (report["mode"].as_str(), report["timing"]["mode"].as_str()) {
        (Some("sil"), _) => Mode::Sil,
        (_, Some("lockstep")) => Mode::Lockstep,
        _ => Mode::Rt,
    }
}

/// Writes `dir/report.html`; its path and size in bytes.
pub fn write(dir: &Path) -> Result<(PathBuf, usize)> {
    crate::runfile::recover::ensure_report(dir)?;
    let path = dir.join("report.json");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)
            .with_context(|| format!("{}: not JSON", path.display()))?;
    let rec = signals::read(dir, mode_of(&report))?;
    let html = render(&rec);
    let out = dir.join("report.html");
    std::fs::write(&out, &html).with_context(|| format!("writing {}", out.display()))?;
    Ok((out, html.len()))
}

/// Writes the page after a run or for `report`, saying what it wrote and how long it took, or
/// why it could not (the run is over and reported either way).
pub fn publish(dir: &Path) {
    let t = std::time::Instant::now();
    match write(dir) {
        Ok((p, bytes)) => crate::say!(
            "supervisor: {} ({:.0} kB in {:.0} ms)",
            p.display(),
            bytes as f64 / 1024.0,
            t.elapsed().as_secs_f64() * 1e3
        ),
        Err(e) => crate::say!("supervisor: no report.html: {e:#}"),
    }
}

/// The page of one recording.
pub fn render(rec: &Recording) -> String {
    let r = &rec.report;
    let id = r["run_id"].as_str().unwrap_or("sil");
    let title = format!("{id} · {} · {}", text(&r["scenario"]), text(&r["controller"]));
    let mut b = String::new();
    header(&mut b, rec);
    tracking(&mut b, rec);
    torques(&mut b, rec);
    if rec.mode != Mode::Sil {
        timing(&mut b, rec);
    }
    events(&mut b, rec);
    drives(&mut b, rec);
    sections(&mut b, r);
    let whole = serde_json::to_string_pretty(r).unwrap_or_default();
    let _ = write!(
        b,
        "<h2>report.json</h2><details><summary>the whole report</summary><pre>{}</pre></details>",
        esc(&whole)
    );
    page(&title, &b)
}

fn header(b: &mut String, rec: &Recording) {
    let r = &rec.report;
    let outcome = r["outcome"].as_str().unwrap_or("unknown");
    let _ = write!(
        b,
        "<h1>{} <span class=\"verdict {}\" id=\"outcome\">{}</span></h1>",
        esc(&format!(
            "Run {} — {}, {}",
            r["run_id"].as_str().unwrap_or("(sil)"),
            text(&r["scenario"]),
            text(&r["controller"])
        )),
        super::class_of(outcome),
        esc(outcome)
    );
    let ending = match &r["run_end"] {
        Value::Object(e) => {
            let cause = |c: &Value| match (c["cause"].as_str(), c["at_s"].as_f64()) {
                (Some(w), Some(t)) => format!("{w} at t = {t:.3} s"),
                _ => text(c),
            };
            let causes: Vec<String> =
                e.get("causes").and_then(Value::as_array).into_iter().flatten().map(cause).collect();
            format!(
                "{}{}",
                text(&e["ending"]),
                if causes.is_empty() { String::new() } else { format!(" ({})", causes.join("; ")) }
            )
        }
        _ => "–".into(),
    };
    let mut rows = vec![
        ("mode".to_string(), rec.mode.name().to_string()),
        ("exit code".into(), text(&r["exit_code"])),
        ("how it ended".into(), ending),
    ];
    if r["recovered"] == true {
        rows.push(("recovered".into(), "yes: the supervisor died; rebuilt from the folder".into()));
    }
    for k in [
        "settling_time_s_10mm",
        "settling_time_s_2mm",
        "rms_error_m_after_1s",
        "max_error_m_after_3s",
        "max_error_to_bound_ratio",
        "peak_torque_nm",
        "torque_total_variation_after_1s",
        "clamp_events",
        "saturation_events",
        "trace_sha256",
    ] {
        if !r[k].is_null() || r.get(k).is_some() {
            rows.push((k.to_string(), text(&r[k])));
        }
    }
    if let Some(f) = r["drive_fault"].as_object() {
        rows.push(("drive fault".into(), Value::Object(f.clone()).to_string()));
    }
    b.push_str(&kv_table(&rows));
}

fn sig<'a>(rec: &'a Recording, name: &str) -> Option<&'a Signal> {
    rec.signals.get(name).filter(|s| !s.t_s.is_empty())
}

fn line(rec: &Recording, name: &str, label: &str, color: plotters::style::RGBColor) -> Option<Line> {
    sig(rec, name).map(|s| Line::new(label, color, chart::decimate(&s.t_s, &s.v, chart::BUCKETS)))
}

/// Event markers for the time charts: the injections and the supervisor's events (not each miss).
fn markers(rec: &Recording) -> Vec<(f64, String)> {
    rec.events.iter().filter(|e| e.name != "miss").map(|e| (e.t_s, e.name.clone())).take(40).collect()
}

fn tracking(b: &mut String, rec: &Recording) {
    b.push_str("<h2 id=\"tracking\">Tracking</h2>");
    let xy = |x: &str, y: &str| -> Vec<(f64, f64)> {
        match (sig(rec, x), sig(rec, y)) {
            (Some(x), Some(y)) => {
                let step = (x.v.len() / 4000).max(1);
                x.v.iter().zip(&y.v).step_by(step).map(|(a, b)| (*a, *b)).collect()
            }
            _ => Vec::new(),
        }
    };
    let path = xy("/wmr/tracking.x_m", "/wmr/tracking.y_m");
    if path.is_empty() {
        b.push_str("<p class=\"note\">no tracking recorded</p>");
        return;
    }
    let lines = vec![
        Line::new("reference", GREY, xy("/wmr/tracking.xd_m", "/wmr/tracking.yd_m")).dashed(),
        Line::new("point T", BLUE, path),
    ];
    let c = Chart {
        title: "path of T against the reference",
        x_label: "x [m]",
        y_label: "y [m]",
        equal_axes: true,
        ..Default::default()
    };
    b.push_str(&figure(&chart::svg(&c, &lines)));
    let lines: Vec<Line> = [
        ("/wmr/tracking.e_x_m", "e_x", BLUE),
        ("/wmr/tracking.e_y_m", "e_y", ORANGE),
        ("/wmr/tracking.p_m", "+P (funnel)", RED),
        ("/wmr/tracking.minus_p_m", "−P", RED),
    ]
    .into_iter()
    .filter_map(|(n, l, c)| line(rec, n, l, c))
    .collect();
    let c = Chart {
        title: "tracking error inside the funnel ±P(t)",
        x_label: "t [s]",
        y_label: "e [m]",
        markers: markers(rec),
        ..Default::default()
    };
    b.push_str(&figure(&chart::svg(&c, &lines)));
}

fn torques(b: &mut String, rec: &Recording) {
    let lines: Vec<Line> = [("/wmr/torque.tau_l_nm", "τ_L", BLUE), ("/wmr/torque.tau_r_nm", "τ_R", ORANGE)]
        .into_iter()
        .filter_map(|(n, l, c)| line(rec, n, l, c))
        .collect();
    if lines.is_empty() {
        return;
    }
    b.push_str("<h2 id=\"torques\">Torques</h2>");
    let c = Chart {
        title: "wheel torques",
        x_label: "t [s]",
        y_label: "τ [N·m]",
        markers: markers(rec),
        ..Default::default()
    };
    b.push_str(&figure(&chart::svg(&c, &lines)));
    let lines: Vec<Line> = [("/wmr/torque.sigma_x", "σ_x", GREEN), ("/wmr/torque.sigma_y", "σ_y", RED)]
        .into_iter()
        .filter_map(|(n, l, c)| line(rec, n, l, c))
        .collect();
    if !lines.is_empty() {
        let c = Chart { title: "sliding variables", x_label: "t [s]", y_label: "σ", ..Default::default() };
        b.push_str(&figure(&chart::svg(&c, &lines)));
    }
}

/// Log-spaced bins of `v` [µs] from 1 µs: (bin centre, count), counts > 0 only.
pub fn log_histogram(v: &[f64]) -> Vec<(f64, f64)> {
    const PER_DECADE: f64 = 10.0;
    let mut bins: std::collections::BTreeMap<i64, u64> = Default::default();
    for x in v.iter().filter(|x| x.is_finite()) {
        let k = (x.max(0.1).log10() * PER_DECADE).floor() as i64;
        *bins.entry(k).or_default() += 1;
    }
    bins.into_iter().map(|(k, n)| (10f64.powf((k as f64 + 0.5) / PER_DECADE), n as f64)).collect()
}

fn timing(b: &mut String, rec: &Recording) {
    let r = &rec.report;
    b.push_str("<h2 id=\"timing\">Timing</h2>");
    let t = &r["timing"];
    let _ = write!(
        b,
        "<p>{} mode, {} cycles, step {} µs, deadline {} µs: <b>{} misses</b> (longest run {}, rejected {}, late {})</p>",
        value(&t["mode"]),
        value(&t["cycles"]),
        value(&t["step_us"]),
        value(&t["deadline_us"]),
        value(&t["deadline_misses"]["total"]),
        value(&t["deadline_misses"]["longest_consecutive"]),
        value(&t["deadline_misses"]["rejected"]),
        value(&t["deadline_misses"]["late_discarded"]),
    );
    b.push_str("<table id=\"latency\"><tr><th>µs</th><th>count</th><th>p50</th><th>p90</th><th>p99</th><th>p99.9</th><th>max</th></tr>");
    let names = ["wake_lateness_us", "loop_latency_us", "controller_compute_us", "plant_step_us"];
    for n in names {
        let h = &t[n];
        let _ = write!(b, "<tr><th>{n}</th>");
        // nothing measured (lockstep has no wake-up) is said so, never 0.0 µs (as the terminal text)
        if h["count"].as_u64().unwrap_or(0) == 0 {
            b.push_str("<td class=\"num\">0</td><td colspan=\"5\">no samples</td></tr>");
            continue;
        }
        for k in ["count", "p50", "p90", "p99", "p999", "max"] {
            let _ = write!(b, "<td class=\"num\">{}</td>", value(&h[k]));
        }
        b.push_str("</tr>");
    }
    b.push_str("</table>");
    let lines: Vec<Line> = names
        .iter()
        .enumerate()
        .filter_map(|(i, n)| {
            sig(rec, &format!("/wmr/timing.{n}")).map(|s| Line::new(n, PALETTE[i], log_histogram(&s.v)))
        })
        .filter(|l| !l.points.is_empty())
        .collect();
    if !lines.is_empty() {
        let c = Chart {
            title: "latency histograms (log-spaced bins, 10 per decade)",
            x_label: "µs",
            y_label: "ticks",
            markers: t["deadline_us"].as_f64().map(|d| (d, format!("deadline {d} µs"))).into_iter().collect(),
            log_x: true,
            log_y: true,
            ..Default::default()
        };
        b.push_str(&figure(&chart::svg(&c, &lines)));
    }
    let per_s: Vec<u64> =
        t["deadline_misses"]["per_second"].as_array().into_iter().flatten().filter_map(Value::as_u64).collect();
    if !per_s.is_empty() {
        b.push_str(&figure(&chart::bars("deadline misses per second", "misses", &per_s)));
    }
}

fn events(b: &mut String, rec: &Recording) {
    b.push_str("<h2 id=\"events\">Injections and events</h2>");
    let kinds: Vec<&str> = {
        let mut k: Vec<&str> = rec.events.iter().map(|e| e.name.as_str()).collect();
        k.sort_unstable();
        k.dedup();
        k
    };
    if !kinds.is_empty() {
        let lines: Vec<Line> = kinds
            .iter()
            .enumerate()
            .map(|(i, k)| {
                let pts = rec
                    .events
                    .iter()
                    .filter(|e| e.name == *k)
                    .flat_map(|e| [(e.t_s, i as f64 - 0.3), (e.t_s, i as f64 + 0.3), (f64::NAN, f64::NAN)]);
                Line::new(k, PALETTE[i % PALETTE.len()], pts.collect())
            })
            .collect();
        let c = Chart {
            title: "time line (one row per kind, in the legend's order from the bottom)",
            x_label: "t [s]",
            y_label: "kind",
            ..Default::default()
        };
        b.push_str(&figure(&chart::svg(&c, &lines)));
    }
    let injections = rec.report["injections"].as_array().cloned().unwrap_or_default();
    let mut s = String::from("<table id=\"event-list\"><tr><th>t [s]</th><th>what</th></tr>");
    for (i, inj) in injections.iter().enumerate() {
        let _ = write!(
            s,
            "<tr><td class=\"num\">{}</td><td>injection:{} {}</td></tr>",
            value(&inj["spec"]["at_s"]),
            i + 1,
            esc(&inj.to_string())
        );
    }
    let misses = rec.events.iter().filter(|e| e.name == "miss").count();
    for e in rec.events.iter().filter(|e| e.name != "miss").take(500) {
        let _ = write!(s, "<tr><td class=\"num\">{:.3}</td><td>{}</td></tr>", e.t_s, esc(&e.name));
    }
    s.push_str("</table>");
    if misses > 0 {
        let _ = write!(
            s,
            "<p>{misses} ticks flagged as missed (miss events; their counts per second are under Timing)</p>"
        );
    }
    b.push_str(&s);
}

fn drives(b: &mut String, rec: &Recording) {
    let Some(axis) = sig(rec, "/wmr/drive.axis") else { return };
    b.push_str("<h2 id=\"drives\">Drives</h2>");
    let mut axes: Vec<u32> = axis.v.iter().map(|a| *a as u32).collect();
    axes.sort_unstable();
    axes.dedup();
    for a in axes.into_iter().take(8) {
        let pick = |field: &str| -> Option<Signal> {
            let s = sig(rec, &format!("/wmr/drive.{field}"))?;
            let (t_s, v) = s
                .t_s
                .iter()
                .zip(&s.v)
                .zip(&axis.v)
                .filter(|(_, x)| **x as u32 == a)
                .map(|((t, v), _)| (*t, *v))
                .unzip();
            Some(Signal { t_s, v })
        };
        let lines: Vec<Line> =
            [("torque_commanded_nm", BLUE), ("torque_estimate_nm", ORANGE), ("torque_target_nm", GREEN)]
                .into_iter()
                .filter_map(|(f, c)| pick(f).map(|s| Line::new(f, c, chart::decimate(&s.t_s, &s.v, chart::BUCKETS))))
                .collect();
        let title = format!("axis {a}: motor torque");
        let c = Chart { title: &title, x_label: "t [s]", y_label: "N·m", ..Default::default() };
        b.push_str(&figure(&chart::svg(&c, &lines)));
    }
    if let Some(d) = rec.report["drives"].as_object() {
        let mut rows = Vec::new();
        flatten(&Value::Object(d.clone()), "drives", &mut rows);
        b.push_str(&kv_table(&rows));
    }
}

/// The link, what was lost and what the recording kept, as tables of report.json's numbers.
fn sections(b: &mut String, r: &Value) {
    for (key, title) in [
        ("link", "Link"),
        ("loss", "Peers lost"),
        ("contract_violations", "Contract violations"),
        ("monitor", "Monitor"),
        ("recording", "Recording"),
    ] {
        let v = &r[key];
        if v.is_null() || v.as_object().is_some_and(|o| o.is_empty()) || v.as_array().is_some_and(|a| a.is_empty()) {
            continue;
        }
        let mut rows = Vec::new();
        flatten(v, key, &mut rows);
        let _ = write!(b, "<h2 id=\"{key}\">{title}</h2>");
        b.push_str(&kv_table(&rows));
    }
}
