//! `supervisor runs`: what the run index holds — the runs (newest first), or with `--case` the
//! case verdicts of suites — and `supervisor runs trend CASE CRITERION`: one criterion's values
//! across builds, each regression flagged (crate::index::query). Text or `--json`.

use crate::exit::{self, Outcome, WithCode};
use crate::index::query::{self, Filter};
use anyhow::anyhow;
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub trend: Option<Sub>,
    #[command(flatten)]
    pub list: ListArgs,
}

#[derive(clap::Subcommand)]
pub enum Sub {
    /// The values of one criterion of one case across builds, oldest first, regressions flagged.
    Trend(TrendArgs),
}

#[derive(clap::Args)]
pub struct ListArgs {
    /// The index (default: WMR_RUN_INDEX, else runs/index.sqlite).
    #[arg(long)]
    pub index: Option<PathBuf>,
    /// The case verdicts of suites whose case name matches this glob, instead of the runs.
    #[arg(long)]
    pub case: Option<String>,
    /// Only from then on: a date or time (UTC, 2026-12-18, 2026-12-18T09:00:00) or a span back
    /// from now (2d, 6h, 30m).
    #[arg(long)]
    pub since: Option<String>,
    /// Only this outcome (a run's: passed, failed_deadline, …; a case's: pass, fail, skipped, error).
    #[arg(long)]
    pub outcome: Option<String>,
    /// At most this many (newest first).
    #[arg(long, default_value_t = 50)]
    pub limit: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct TrendArgs {
    pub case: String,
    /// The criterion's id (verdict.json `id`: `metric:settling_time_s_2mm`) or its name.
    pub criterion: String,
    /// Only the runs of this suite (a case name two suites share is two series).
    #[arg(long)]
    pub suite: Option<String>,
    /// Only this mode (sil, lockstep, rt, bench).
    #[arg(long)]
    pub mode: Option<String>,
    /// The last N values.
    #[arg(long, default_value_t = 20)]
    pub last: usize,
    /// A value worse than the last passing build's by more than this fraction of it regressed.
    #[arg(long, default_value_t = crate::output::html::suite_page::TOLERANCE)]
    pub tolerance: f64,
    /// The index (default: WMR_RUN_INDEX, else runs/index.sqlite).
    #[arg(long)]
    pub index: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

fn index_path(given: &Option<PathBuf>) -> Result<PathBuf, anyhow::Error> {
    given.clone().or_else(crate::index::default_path).ok_or_else(|| anyhow!("WMR_RUN_INDEX is empty: no run index"))
}

/// A time as `2026-12-18 09:00:00` (UTC).
fn when(c: &rusqlite::Connection, t: f64) -> String {
    c.query_row("SELECT datetime(?1, 'unixepoch')", [t], |r| r.get(0)).unwrap_or_else(|_| format!("{t}"))
}

pub fn run(a: Args) -> Outcome {
    match a.trend {
        Some(Sub::Trend(t)) => trend(t),
        None => list(a.list),
    }
}

fn list(a: ListArgs) -> Outcome {
    let path = index_path(&a.index).code(exit::CONFIG)?;
    let c = crate::index::open_reader(&path).code(exit::CONFIG)?;
    let since_unix_s = a.since.as_deref().map(|s| query::since(&c, s)).transpose().code(exit::CONFIG)?;
    let f = Filter { since_unix_s, outcome: a.outcome.clone(), limit: a.limit };
    let missing = |exists: bool| if exists { "" } else { "  (folder moved or deleted)" };
    if let Some(case) = &a.case {
        let rows = query::cases(&c, case, &f).code(exit::CONFIG)?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&rows).unwrap_or_default());
            return Ok(exit::OK);
        }
        for k in &rows {
            println!(
                "{}  {:<8} {}/{} [{}]  build {}  {}{}",
                when(&c, k.started_unix_s),
                k.verdict,
                k.suite,
                k.case_name,
                k.mode,
                k.build,
                k.folder,
                missing(k.folder_exists)
            );
        }
        println!("{} case runs", rows.len());
        return Ok(exit::OK);
    }
    let rows = query::runs(&c, &f).code(exit::INTERNAL)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows).unwrap_or_default());
        return Ok(exit::OK);
    }
    for r in &rows {
        let p99 = r.metrics.get("timing.loop_latency_us.p99").copied().flatten();
        println!(
            "{}  {:<16} {:<8} {} {} ({})  exit {}  build {}{}  loop p99 {}  {}{}",
            when(&c, r.started_unix_s),
            r.outcome,
            r.mode,
            r.scenario,
            r.controller,
            r.run_id,
            r.exit_code,
            r.build,
            if r.dirty { "-dirty" } else { "" },
            p99.map_or("–".into(), |v| format!("{v} µs")),
            r.folder,
            missing(r.folder_exists)
        );
    }
    println!("{} runs", rows.len());
    Ok(exit::OK)
}

fn trend(a: TrendArgs) -> Outcome {
    let path = index_path(&a.index).code(exit::CONFIG)?;
    let c = crate::index::open_reader(&path).code(exit::CONFIG)?;
    if !(0.0..=10.0).contains(&a.tolerance) {
        return Err(anyhow!("--tolerance {}: expected a fraction in [0, 10]", a.tolerance)).code(exit::CONFIG);
    }
    let series =
        query::Series { suite: a.suite.as_deref(), case: &a.case, criterion: &a.criterion, mode: a.mode.as_deref() };
    let pts = query::trend(&c, series, a.last, a.tolerance).code(exit::INTERNAL)?;
    if pts.is_empty() {
        let (case, crit) = query::known(&c, &a.case, &a.criterion).code(exit::INTERNAL)?;
        let why = if !case {
            format!("no case {:?} in {}", a.case, path.display())
        } else if !crit {
            format!("case {:?} has no criterion {:?} in {}", a.case, a.criterion, path.display())
        } else {
            format!("no values of {:?} in that mode", a.criterion)
        };
        return Err(anyhow!(why)).code(exit::CONFIG);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&pts).unwrap_or_default());
        return Ok(exit::OK);
    }
    println!("{} / {} (limit {}), oldest first:", a.case, a.criterion, pts[pts.len() - 1].limit);
    for p in &pts {
        let flag = p.regression.as_ref().map_or(String::new(), |(b, v)| {
            format!("  REGRESSION: worse than {b} ({v}) by more than {} %", a.tolerance * 100.0)
        });
        println!("{}  {:<20} {:<8} {:<7} {}{flag}", when(&c, p.started_unix_s), p.build, p.mode, p.verdict, p.measured);
    }
    Ok(exit::OK)
}
