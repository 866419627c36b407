//! `supervisor check RUN_DIR --suite SUITE.toml --case NAME`: a case's criteria judged on a run
//! folder that exists already — an old recording, a run made by hand, a folder whose supervisor
//! died (read as `report` reads it) — with the same evaluation, table, JUnit and exit codes as
//! `supervisor test`. The folder must be the case's run: its controller, pose, duration,
//! injections and scenario are compared with the case's (an error naming both unless
//! `--force`), and a `--mode` that is not the folder's is refused.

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
    /// The folder's mode (default: as the folder says: its verdict.json, or its report); one
    /// that is not the folder's is refused.
    #[arg(long, value_parser = crate::output::verdict::parse_mode)]
    pub mode: Option<Mode>,
    /// Write the verdict as JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Judge the folder even if it is not the case's run (another controller, pose, scenario).
    #[arg(long)]
    pub force: bool,
    /// Exit 0 even when no criterion passed (every one skipped).
    #[arg(long)]
    pub allow_all_skipped: bool,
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
    let suite = verdict::load_with(&a.suite, &crate::cases::problems).code(exit::CONFIG)?;
    crate::cli::test::check_junit(a.junit.as_deref())?;
    let case = suite
        .cases
        .iter()
        .find(|c| c.name == a.case)
        .ok_or_else(|| {
            let names: Vec<&str> = suite.cases.iter().map(|c| c.name.as_str()).collect();
            anyhow!("{}: no case {:?} (the suite has {names:?})", a.suite.display(), a.case)
        })
        .code(exit::CONFIG)?;
    let said = mode_of(&a.dir);
    if let (Some(asked), Some(is)) = (a.mode, said) {
        if asked != is {
            return Err(anyhow!(
                "{}: --mode {} but the folder is a {} run (its verdict.json or report.json says so)",
                a.dir.display(),
                asked.name(),
                is.name()
            ))
            .code(exit::CONFIG);
        }
    }
    let mode = match a.mode.or(said) {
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
    let differs = crate::cases::differences(case, mode, &rec.report).code(exit::CONFIG)?;
    let error = (!differs.is_empty() && !a.force)
        .then(|| format!("the folder is not this case's run: {} (--force judges it anyway)", differs.join("; ")));
    let judgements = if error.is_some() { Vec::new() } else { verdict::evaluate(&case.expect, &rec) };
    let run = CaseRun {
        case: case.name.clone(),
        mode,
        judgements,
        error,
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
        register: false,
        page: false,
        allow_all_skipped: a.allow_all_skipped,
    };
    crate::output::verdict::finish(&s, std::slice::from_ref(&run), a.junit.as_deref())
}
