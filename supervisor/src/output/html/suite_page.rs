//! `suite.html`: every case × mode × criterion of a suite run, the failed and erroneous first;
//! each failed signal criterion drawn over its window with its limit (from the case's own
//! recording); each criterion's last values from the run index beside it, a regression flagged;
//! a link to every case's run page.

use super::chart::{self, Chart, Line, BLUE};
use super::{class_of, esc, figure, page};
use crate::index::query::{self, Point};
use crate::runfile::signals;
use rusqlite::Connection;
use std::fmt::Write as _;
use std::path::Path;
use verdict::junit::CaseRun;
use verdict::{Judgement, Verdict};

/// How many earlier values a criterion's trend shows.
pub const TREND_POINTS: usize = 20;
/// A value worse than the last passing build's by more than this fraction of it is a regression
/// (`supervisor runs trend --tolerance` the same; docs/testing.md, "Trends").
pub const TOLERANCE: f64 = 0.1;

/// What the page needs beside the runs.
pub struct SuiteInfo<'a> {
    pub name: &'a str,
    pub dir: &'a Path,
    /// The index to draw the trends from (None: no trends).
    pub index: Option<&'a Connection>,
    pub tolerance: f64,
}

/// One row of the table: a criterion of a case run (or the case's error).
struct Row<'a> {
    run: &'a CaseRun,
    j: Option<&'a Judgement>,
    verdict: Verdict,
}

fn rank(v: Verdict) -> u8 {
    match v {
        Verdict::Error => 0,
        Verdict::Fail => 1,
        Verdict::Pass => 2,
        Verdict::Skipped => 3,
    }
}

/// The page.
pub fn render(s: &SuiteInfo, runs: &[CaseRun]) -> String {
    let mut rows: Vec<Row> = Vec::new();
    for r in runs {
        match &r.error {
            Some(_) => rows.push(Row { run: r, j: None, verdict: Verdict::Error }),
            None => rows.extend(r.judgements.iter().map(|j| Row { run: r, j: Some(j), verdict: j.verdict })),
        }
    }
    // failed first; within a verdict, the suite's order
    rows.sort_by_key(|r| rank(r.verdict));
    let [pass, fail, skip, err] = verdict::junit::counts(runs);
    let overall = if err > 0 {
        "error"
    } else if fail > 0 {
        "fail"
    } else {
        "pass"
    };
    let mut b = format!(
        "<h1>Suite {} <span class=\"verdict {}\" id=\"overall\">{}</span></h1>\
         <p id=\"counts\">{pass} passed, {fail} failed, {skip} skipped, {err} errors — {} case runs</p>",
        esc(s.name),
        class_of(overall),
        overall,
        runs.len()
    );
    table(&mut b, s, &rows);
    b.push_str("<h2 id=\"failures\">Failed criteria</h2>");
    let failed: Vec<&Row> = rows.iter().filter(|r| r.verdict == Verdict::Fail || r.verdict == Verdict::Error).collect();
    if failed.is_empty() {
        b.push_str("<p>none</p>");
    }
    let mut cache: Vec<(&Path, Option<verdict::Recording>)> = Vec::new();
    for r in failed.into_iter().take(50) {
        failure(&mut b, r, &mut cache);
    }
    page(&format!("suite {}", s.name), &b)
}

fn link(s: &SuiteInfo, r: &CaseRun) -> String {
    let page = r.folder.join("report.html");
    let rel = page.strip_prefix(s.dir).map_or(page.clone(), Path::to_path_buf);
    if page.exists() {
        format!("<a href=\"{}\">run page</a>", esc(&rel.display().to_string()))
    } else {
        "<span class=\"note\">no page</span>".into()
    }
}

fn table(b: &mut String, s: &SuiteInfo, rows: &[Row]) {
    b.push_str(
        "<table id=\"criteria\"><tr><th>case</th><th>mode</th><th>criterion</th><th>verdict</th>\
         <th>measured</th><th>limit</th><th>why</th><th>last values</th><th></th></tr>",
    );
    for r in rows {
        let (name, measured, limit, why) = match r.j {
            Some(j) => (j.name.as_str(), j.measured.as_str(), j.limit.as_str(), j.why.as_str()),
            None => ("(the case did not run)", "", "", r.run.error.as_deref().unwrap_or("")),
        };
        let trend = r.j.map(|j| trend_cell(s, r.run, j)).unwrap_or_default();
        let _ = write!(
            b,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td><td>{trend}</td><td>{}</td></tr>",
            esc(&r.run.case),
            r.run.mode.name(),
            esc(name),
            class_of(r.verdict.name()),
            r.verdict.name(),
            esc(measured),
            esc(limit),
            esc(why),
            link(s, r.run)
        );
    }
    b.push_str("</table>\n");
}

/// The criterion's last values (this run's included, it is registered first) and whether the
/// newest regressed.
/// A judgement's key in the index: its id (older verdict files have none: its name).
fn crit_key(j: &Judgement) -> &str {
    if j.id.is_empty() {
        &j.name
    } else {
        &j.id
    }
}

fn trend_cell(s: &SuiteInfo, run: &CaseRun, j: &Judgement) -> String {
    let Some(c) = s.index else { return String::new() };
    let pts: Vec<Point> = query::trend(
        c,
        query::Series { suite: Some(s.name), case: &run.case, criterion: crit_key(j), mode: Some(run.mode.name()) },
        TREND_POINTS,
        s.tolerance,
    )
    .unwrap_or_default();
    if pts.iter().all(|p| p.value.is_none()) {
        return String::new();
    }
    let vals: Vec<(Option<f64>, bool)> =
        pts.iter().map(|p| (p.value, p.regression.is_some() || p.verdict != "pass")).collect();
    let limit = j.bound.and_then(|b| b.max.or(b.min));
    let mut cell = chart::sparkline(&vals, limit);
    if let Some((build, before)) = pts.last().and_then(|p| p.regression.clone()) {
        let _ = write!(
            cell,
            "<br><span class=\"regress\">REGRESSION: worse than {} ({before}) by more than {} %</span>",
            esc(&build),
            s.tolerance * 100.0
        );
    }
    cell
}

fn failure<'a>(b: &mut String, r: &Row<'a>, cache: &mut Vec<(&'a Path, Option<verdict::Recording>)>) {
    let run = r.run;
    let _ = write!(b, "<h3>{} ({}) — ", esc(&run.case), run.mode.name());
    let Some(j) = r.j else {
        let _ = write!(b, "did not run</h3><pre>{}</pre>", esc(run.error.as_deref().unwrap_or("")));
        return;
    };
    let _ = write!(
        b,
        "{}: {}</h3><p>measured {}, limit {}. {}</p>",
        esc(&j.name),
        j.verdict.name(),
        esc(&j.measured),
        esc(&j.limit),
        esc(&j.why)
    );
    let (Some(name), Some([from, to])) = (j.signal.as_deref(), j.window_s) else { return };
    if !cache.iter().any(|(p, _)| *p == run.folder.as_path()) {
        cache.push((run.folder.as_path(), signals::read(&run.folder, run.mode).ok()));
    }
    let rec = cache.iter().find(|(p, _)| *p == run.folder.as_path()).and_then(|(_, r)| r.as_ref());
    let Some(sig) = rec.and_then(|rec| rec.signals.get(name)) else {
        b.push_str("<p class=\"note\">the recording could not be read back to draw it</p>");
        return;
    };
    // the window and a margin of its length either side, so the approach is in view
    let pad = ((to - from) * 0.5).max(0.05);
    let (t, v): (Vec<f64>, Vec<f64>) =
        sig.t_s.iter().zip(&sig.v).filter(|(t, _)| **t >= from - pad && **t <= to + pad).map(|(t, v)| (*t, *v)).unzip();
    let mut limits = Vec::new();
    if let Some(bd) = j.bound {
        limits.extend(bd.max.map(|m| (m, format!("max {m}"))));
        limits.extend(bd.min.map(|m| (m, format!("min {m}"))));
    }
    let title = format!("{name} over the window [{from:.3}, {to:.3}] s");
    let c =
        Chart { title: &title, x_label: "t [s]", y_label: name, limits, band: Some((from, to)), ..Default::default() };
    let line = Line::new(name, BLUE, chart::decimate(&t, &v, chart::BUCKETS));
    b.push_str(&figure(&chart::svg(&c, &[line])));
}
