//! Writing to the run index: a finished run from its report.json, a suite with every case run
//! and criterion. Each is one IMMEDIATE transaction (all of it or none of it is there).

use crate::index::{host, now_unix_s, Build};
use anyhow::{Context, Result};
use rusqlite::{params, Connection, TransactionBehavior};
use serde_json::Value;
use std::path::Path;
use verdict::junit::CaseRun;
use verdict::Verdict;

/// The report's figures a run keeps in the index (name = its dotted path in report.json): what
/// `runs` lists and a trend of a run can be drawn from.
pub const KEY_METRICS: &[&str] = &[
    "rms_error_m_after_1s",
    "max_error_m_after_3s",
    "settling_time_s_2mm",
    "peak_torque_nm",
    "timing.loop_latency_us.p99",
    "timing.wake_lateness_us.p99",
    "timing.deadline_misses.total",
    "timing.cycles",
];

/// Registers the run of `report` (report.json of the folder `folder`); its row id, or None when
/// the folder was registered already (one row per folder: the first).
pub fn run(c: &mut Connection, folder: &Path, report: &Value, b: &Build) -> Result<Option<i64>> {
    let s = |k: &str| report[k].as_str().unwrap_or("").to_string();
    let mode = if report["timing"]["mode"] == "lockstep" { "lockstep" } else { "rt" };
    // registered as the run ends (or, for a recovered folder, when its recording was last
    // written): the start is that instant less the run's wall time
    let ended = std::fs::metadata(folder.join("run.mcap"))
        .and_then(|m| m.modified())
        .ok()
        .filter(|_| report["recovered"] == true)
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or_else(now_unix_s, |d| d.as_secs_f64());
    let started = ended - report["timing"]["wall_s"].as_f64().unwrap_or(0.0);
    let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
    let added = tx.execute(
        "INSERT OR IGNORE INTO runs (run_id, folder, started_unix_s, build, dirty, host, scenario, controller, mode, outcome, exit_code)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
        params![
            s("run_id"),
            absolute(folder),
            started,
            b.name,
            b.dirty,
            host(),
            s("scenario"),
            s("controller"),
            mode,
            s("outcome"),
            report["exit_code"].as_i64().unwrap_or(-1),
        ],
    )?;
    if added == 0 {
        return Ok(None);
    }
    let id = tx.last_insert_rowid();
    for m in KEY_METRICS {
        let v = verdict::eval::lookup(report, m).and_then(Value::as_f64);
        tx.execute("INSERT INTO run_metrics (run, name, value) VALUES (?1, ?2, ?3)", params![id, m, v])?;
    }
    tx.commit().context("registering the run")?;
    Ok(Some(id))
}

/// A suite's header as the index keeps it.
pub struct SuiteRow<'a> {
    pub name: &'a str,
    pub file: &'a Path,
    pub folder: &'a Path,
    pub started_unix_s: f64,
    pub exit_code: u8,
    pub build: Build,
}

/// Registers a suite and every case run and criterion of `runs`; the suite's row id.
pub fn suite(c: &mut Connection, s: &SuiteRow, runs: &[CaseRun]) -> Result<i64> {
    let [pass, fail, skip, err] = verdict::junit::counts(runs);
    let tx = c.transaction_with_behavior(TransactionBehavior::Immediate)?;
    tx.execute(
        "INSERT INTO suites (name, file, folder, started_unix_s, build, dirty, host, passed, failed, skipped, errors, exit_code)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
        params![
            s.name,
            absolute(s.file),
            absolute(s.folder),
            s.started_unix_s,
            s.build.name,
            s.build.dirty,
            host(),
            pass as i64,
            fail as i64,
            skip as i64,
            err as i64,
            i64::from(s.exit_code),
        ],
    )?;
    let suite_id = tx.last_insert_rowid();
    for r in runs {
        let v = if r.error.is_some() { Verdict::Error } else { verdict::eval::overall(&r.judgements) };
        tx.execute(
            "INSERT INTO case_runs (suite, case_name, mode, folder, verdict, error, time_s) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![suite_id, r.case, r.mode.name(), absolute(&r.folder), word(v), r.error, r.time_s],
        )?;
        let case_id = tx.last_insert_rowid();
        for (pos, j) in r.judgements.iter().enumerate() {
            tx.execute(
                "INSERT INTO criteria (case_run, pos, name, verdict, measured, value, limit_text, bound_min, bound_max, why, criterion_id, direction)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
                params![
                    case_id,
                    pos as i64,
                    j.name,
                    word(j.verdict),
                    j.measured,
                    j.value,
                    j.limit,
                    j.bound.and_then(|b| b.min),
                    j.bound.and_then(|b| b.max),
                    j.why,
                    if j.id.is_empty() { &j.name } else { &j.id },
                    j.direction.unwrap_or(verdict::Direction::Inside).name(),
                ],
            )?;
        }
    }
    tx.commit().context("registering the suite")?;
    Ok(suite_id)
}

/// A verdict as the index spells it (lower case, as verdict.json does).
pub fn word(v: Verdict) -> &'static str {
    match v {
        Verdict::Pass => "pass",
        Verdict::Fail => "fail",
        Verdict::Skipped => "skipped",
        Verdict::Error => "error",
    }
}

/// A folder as an absolute path (the index is read from anywhere), as given where that fails.
fn absolute(p: &Path) -> String {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf()).display().to_string()
}
