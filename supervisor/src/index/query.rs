//! Reading the run index: the runs and case verdicts `supervisor runs` lists, and the series of
//! one criterion of one case across builds, each point flagged when it regressed: its value is
//! worse than that of the last earlier *passing* point of *another* build by more than the
//! tolerance, in the same suite and mode. Worse is the criterion's own direction
//! (`verdict::Direction`): a smaller margin to the bound for one held inside it (a maximum and
//! a minimum read the right way round), a value nearer the forbidden region for `never`; the
//! tolerance is relative to the earlier value (`tolerance × |value|`, an absolute floor of 1e-12
//! for a value of 0). A criterion is named by its stable id (the bound is not part of it, and
//! each point keeps the bound it was judged by) or by its name.

use anyhow::{Context, Result};
use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;
use std::path::Path;
use verdict::{Bound, Direction};

/// What to list.
#[derive(Debug, Default, Clone)]
pub struct Filter {
    /// SQLite's strftime modifiers or an ISO date: runs at or after it.
    pub since_unix_s: Option<f64>,
    pub outcome: Option<String>,
    pub limit: usize,
}

/// Turns `--since` into seconds since the epoch: an ISO 8601 date or time (UTC) or a span back
/// from now (`2d`, `6h`, `30m`); anything else is an error that says what is accepted.
pub fn since(c: &Connection, text: &str) -> Result<f64> {
    let span = text.strip_suffix('d').map(|n| (n, "days")).or_else(|| text.strip_suffix('h').map(|n| (n, "hours")));
    let span = span.or_else(|| text.strip_suffix('m').map(|n| (n, "minutes")));
    let got: Option<f64> = match span.filter(|(n, _)| n.parse::<u32>().is_ok()) {
        Some((n, unit)) => {
            c.query_row("SELECT CAST(strftime('%s', 'now', ?1) AS REAL)", [format!("-{n} {unit}")], |r| r.get(0))?
        }
        None => c.query_row("SELECT CAST(strftime('%s', ?1) AS REAL)", [text], |r| r.get(0))?,
    };
    got.with_context(|| {
        format!("--since {text:?}: expected a date (2026-12-18, 2026-12-18T09:00:00) or a span (2d, 6h, 30m)")
    })
}

#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    pub run_id: String,
    pub folder: String,
    /// False when the folder has been moved or deleted since.
    pub folder_exists: bool,
    pub started_unix_s: f64,
    pub build: String,
    pub dirty: bool,
    pub host: String,
    pub scenario: String,
    pub controller: String,
    pub mode: String,
    pub outcome: String,
    pub exit_code: i64,
    pub metrics: std::collections::BTreeMap<String, Option<f64>>,
}

/// The runs that pass `f`, newest first.
pub fn runs(c: &Connection, f: &Filter) -> Result<Vec<RunRow>> {
    let mut st = c.prepare(
        "SELECT id, run_id, folder, started_unix_s, build, dirty, host, scenario, controller, mode, outcome, exit_code
         FROM runs WHERE started_unix_s >= ?1 AND (?2 IS NULL OR outcome = ?2)
         ORDER BY started_unix_s DESC, id DESC LIMIT ?3",
    )?;
    let rows = st.query_map(params![f.since_unix_s.unwrap_or(f64::MIN), f.outcome, f.limit as i64], |r| {
        Ok((
            r.get::<_, i64>(0)?,
            RunRow {
                run_id: r.get(1)?,
                folder: r.get(2)?,
                folder_exists: false,
                started_unix_s: r.get(3)?,
                build: r.get(4)?,
                dirty: r.get(5)?,
                host: r.get(6)?,
                scenario: r.get(7)?,
                controller: r.get(8)?,
                mode: r.get(9)?,
                outcome: r.get(10)?,
                exit_code: r.get(11)?,
                metrics: Default::default(),
            },
        ))
    })?;
    let mut out = Vec::new();
    let mut m = c.prepare("SELECT name, value FROM run_metrics WHERE run = ?1")?;
    for row in rows {
        let (id, mut run) = row?;
        run.folder_exists = Path::new(&run.folder).join("report.json").exists();
        for kv in m.query_map([id], |r| Ok((r.get::<_, String>(0)?, r.get::<_, Option<f64>>(1)?)))? {
            let (k, v) = kv?;
            run.metrics.insert(k, v);
        }
        out.push(run);
    }
    Ok(out)
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseRow {
    pub suite: String,
    pub case_name: String,
    pub mode: String,
    pub verdict: String,
    pub folder: String,
    pub folder_exists: bool,
    pub started_unix_s: f64,
    pub build: String,
    pub error: Option<String>,
}

/// The case runs whose name matches the glob `case`, newest first (suite filters: since, and
/// the outcome as the case's verdict: pass, fail, skipped, error).
pub fn cases(c: &Connection, case: &str, f: &Filter) -> Result<Vec<CaseRow>> {
    let pat = glob::Pattern::new(case).with_context(|| format!("--case {case:?}"))?;
    let mut st = c.prepare(
        "SELECT s.name, k.case_name, k.mode, k.verdict, k.folder, s.started_unix_s, s.build, k.error
         FROM case_runs k JOIN suites s ON s.id = k.suite
         WHERE s.started_unix_s >= ?1 AND (?2 IS NULL OR k.verdict = ?2)
         ORDER BY s.started_unix_s DESC, k.id DESC",
    )?;
    let rows = st.query_map(params![f.since_unix_s.unwrap_or(f64::MIN), f.outcome], |r| {
        Ok(CaseRow {
            suite: r.get(0)?,
            case_name: r.get(1)?,
            mode: r.get(2)?,
            verdict: r.get(3)?,
            folder: r.get(4)?,
            folder_exists: false,
            started_unix_s: r.get(5)?,
            build: r.get(6)?,
            error: r.get(7)?,
        })
    })?;
    let mut out = Vec::new();
    for row in rows {
        let mut k = row?;
        if pat.matches(&k.case_name) {
            k.folder_exists = Path::new(&k.folder).exists();
            out.push(k);
            if out.len() >= f.limit {
                break;
            }
        }
    }
    Ok(out)
}

/// One point of a criterion's series.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub suite: String,
    pub started_unix_s: f64,
    pub build: String,
    pub mode: String,
    pub verdict: String,
    pub measured: String,
    pub value: Option<f64>,
    pub limit: String,
    pub folder: String,
    /// The earlier passing point of another build this one is worse than (its build and value).
    pub regression: Option<(String, f64)>,
}

/// Which series: a case's criterion (its id or its name), in a mode and a suite or all.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    pub suite: Option<&'a str>,
    pub case: &'a str,
    pub criterion: &'a str,
    pub mode: Option<&'a str>,
}

/// The last `last` points of a series, oldest first.
pub fn trend(c: &Connection, w: Series, last: usize, tolerance: f64) -> Result<Vec<Point>> {
    let mut st = c.prepare(
        "SELECT s.started_unix_s, s.build, k.mode, r.verdict, r.measured, r.value, r.limit_text, k.folder, r.bound_min, r.bound_max, r.direction, s.name
         FROM criteria r JOIN case_runs k ON k.id = r.case_run JOIN suites s ON s.id = k.suite
         WHERE k.case_name = ?1 AND (r.criterion_id = ?2 OR r.name = ?2) AND (?3 IS NULL OR k.mode = ?3)
           AND (?4 IS NULL OR s.name = ?4)
         ORDER BY s.started_unix_s, k.id",
    )?;
    let rows = st.query_map(params![w.case, w.criterion, w.mode, w.suite], |r| {
        let bound = Bound { min: r.get(8)?, max: r.get(9)? };
        let dir = Direction::parse(&r.get::<_, String>(10)?).unwrap_or(Direction::Inside);
        let p = Point {
            suite: r.get(11)?,
            started_unix_s: r.get(0)?,
            build: r.get(1)?,
            mode: r.get(2)?,
            verdict: r.get(3)?,
            measured: r.get(4)?,
            value: r.get(5)?,
            limit: r.get(6)?,
            folder: r.get(7)?,
            regression: None,
        };
        Ok((p, bound, dir))
    })?;
    let all: Vec<(Point, Bound, Direction)> = rows.collect::<rusqlite::Result<_>>()?;
    let mut out: Vec<Point> = Vec::with_capacity(all.len());
    for (i, (p, bound, dir)) in all.iter().enumerate() {
        let mut p = p.clone();
        p.regression = regressed(&all[..i], &p, bound, *dir, tolerance);
        out.push(p);
    }
    let skip = out.len().saturating_sub(last);
    Ok(out.split_off(skip))
}

/// Whether `p` is worse than the last earlier passing point of another build (same suite and
/// mode), by its direction, under its own bound.
fn regressed(
    earlier: &[(Point, Bound, Direction)],
    p: &Point,
    bound: &Bound,
    dir: Direction,
    tolerance: f64,
) -> Option<(String, f64)> {
    let v = p.value?;
    let (q, _, _) = earlier
        .iter()
        .rev()
        .find(|(q, _, _)| q.verdict == "pass" && q.build != p.build && q.mode == p.mode && q.suite == p.suite)?;
    let before = q.value?;
    if bound.min.is_none() && bound.max.is_none() {
        return None;
    }
    let worse_by = dir.worse_by(bound, before, v);
    (worse_by > tolerance * before.abs().max(1e-12)).then(|| (q.build.clone(), before))
}

/// Whether the index has any criterion of this name for this case (to tell a typo from no data).
pub fn known(c: &Connection, case: &str, criterion: &str) -> Result<(bool, bool)> {
    let case_known: Option<i64> =
        c.query_row("SELECT 1 FROM case_runs WHERE case_name = ?1 LIMIT 1", [case], |r| r.get(0)).optional()?;
    let crit_known: Option<i64> = c
        .query_row(
            "SELECT 1 FROM criteria r JOIN case_runs k ON k.id = r.case_run WHERE k.case_name = ?1 AND (r.criterion_id = ?2 OR r.name = ?2) LIMIT 1",
            [case, criterion],
            |r| r.get(0),
        )
        .optional()?;
    Ok((case_known.is_some(), crit_known.is_some()))
}
