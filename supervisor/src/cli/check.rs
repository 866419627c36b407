//! `supervisor check RUN_DIR --suite SUITE.toml --case NAME`: a case's criteria judged on a run
//! folder that exists already — an old recording, a run made by hand, a folder whose supervisor
//! died (read as `report` reads it) — with the same evaluation, table, JUnit and exit codes as
//! `supervisor test`.

use crate::exit::{self, Outcome, WithCode};
use crate::runfile::signals;
use anyhow::anyhow;
use std::path::{Path, PathBuf};
use verdict::junit::CaseRun;
use verdict::Mode;

#[derive(clap::Args)]
pub struct Args {
    /// A run folder (of `supervisor run`, or a case folder of `supervisor test`).
    pub dir: PathBuf,
    /// The suite file that holds the case.
    #[arg(long)]
    pub suite: PathBuf,
    /// The case's name.
    #[arg(long)]
    pub case: String,
    /// The folder's mode (default: as the folder says: its verdict.json, or its report).
    #[arg(long, value_parser = crate::output::verdict::parse_mode)]
    pub mode: Option<Mode>,
    /// Write the verdict as JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

/// The mode a folder was run in, as it says.
fn mode_of(dir: &Path) -> Option<Mode> {
    let read = |f: &str| -> Option<serde_json::Value> {
        serde_json::from_str(&std::fs::read_to_string(dir.join(f)).ok()?).ok()
    };
    if let Some(m) = read("verdict.json").and_then(|v| v["mode"].as_str().and_then(Mode::parse)) {
        return Some(m);
    }
    let r = read("report.json")?;
    if r["mode"] == "sil" {
        return Some(Mode::Sil);
    }
    Some(if r["timing"]["mode"] == "lockstep" { Mode::Lockstep } else { Mode::Rt })
}

pub fn run(a: Args) -> Outcome {
    let suite = verdict::load(&a.suite).code(exit::CONFIG)?;
    let case = suite
        .cases
        .iter()
        .find(|c| c.name == a.case)
        .ok_or_else(|| {
            let names: Vec<&str> = suite.cases.iter().map(|c| c.name.as_str()).collect();
            anyhow!("{}: no case {:?} (the suite has {names:?})", a.suite.display(), a.case)
        })
        .code(exit::CONFIG)?;
    let mode = match a.mode.or_else(|| mode_of(&a.dir)) {
        Some(m) => m,
        // no report at all: a folder whose supervisor died is a rig folder; recovery reads it
        None if a.dir.join("run.mcap").exists() => Mode::Rt,
        None => {
            return Err(anyhow!("{}: neither report.json nor run.mcap: not a run folder", a.dir.display()))
                .code(exit::CONFIG)
        }
    };
    let t = std::time::Instant::now();
    let rec = signals::read(&a.dir, mode).code(exit::INTERNAL)?;
    let judgements = verdict::evaluate(&case.expect, &rec);
    let run = CaseRun {
        case: case.name.clone(),
        mode,
        judgements,
        error: None,
        criteria: case.expect.iter().map(|e| e.name.clone()).collect(),
        time_s: t.elapsed().as_secs_f64(),
        folder: a.dir.clone(),
        attachments: vec![a.dir.join("report.json")],
    };
    let s = crate::output::verdict::SuiteRun {
        name: &suite.name,
        file: &a.suite,
        dir: &a.dir,
        started_unix_s: crate::index::now_unix_s(),
        publish: false,
    };
    crate::output::verdict::finish(&s, std::slice::from_ref(&run), a.junit.as_deref())
}
