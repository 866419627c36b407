//! A suite's verdict as people and tools read it: the terminal table (case, mode, criterion,
//! measured, limit, verdict), each case folder's `verdict.json` (what `check` compares), and
//! the JUnit file (`verdict::junit`).

use crate::exit::{self, Outcome, WithCode};
use anyhow::Context;
use std::path::Path;
use verdict::junit::CaseRun;
use verdict::Verdict;

/// `--mode` of `test` and `check`.
pub fn parse_mode(s: &str) -> Result<verdict::Mode, String> {
    verdict::Mode::parse(s).ok_or_else(|| format!("`{s}`: expected sil, lockstep, rt or bench"))
}

/// The table of every criterion of every case run.
pub fn table(runs: &[CaseRun]) -> String {
    let mut rows = vec![[
        "case".to_string(),
        "mode".into(),
        "criterion".into(),
        "measured".into(),
        "limit".into(),
        "verdict".into(),
    ]];
    for r in runs {
        if let Some(e) = &r.error {
            for c in &r.criteria {
                rows.push([
                    r.case.clone(),
                    r.mode.name().into(),
                    c.clone(),
                    "–".into(),
                    "–".into(),
                    format!("ERROR: {e}"),
                ]);
            }
            continue;
        }
        for j in &r.judgements {
            let measured = if j.measured.is_empty() { "–".to_string() } else { j.measured.clone() };
            let word = match j.verdict {
                Verdict::Pass => "pass".to_string(),
                v if j.why.is_empty() => v.name().to_string(),
                v => format!("{} ({})", v.name(), j.why),
            };
            rows.push([r.case.clone(), r.mode.name().into(), j.name.clone(), measured, j.limit.clone(), word]);
        }
    }
    let widths: Vec<usize> =
        (0..5).map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0).min(48)).collect();
    let mut s = String::new();
    for r in &rows {
        for (i, w) in widths.iter().enumerate() {
            let cell: String = r[i].chars().take(*w).collect();
            s += &format!("{cell:<w$}  ");
        }
        s += &r[5];
        s += "\n";
    }
    s
}

/// `verdict.json` of one case run: suite, case, mode and every judgement.
pub fn json(suite: &str, r: &CaseRun) -> serde_json::Value {
    serde_json::json!({
        "suite": suite,
        "case": r.case,
        "mode": r.mode.name(),
        "error": r.error,
        "judgements": r.judgements,
        "time_s": r.time_s,
    })
}

/// What a suite run was, beside its runs.
pub struct SuiteRun<'a> {
    pub name: &'a str,
    /// The suite file (for a merge: the first shard's folder).
    pub file: &'a Path,
    /// The suite folder.
    pub dir: &'a Path,
    pub started_unix_s: f64,
    /// Register it in the run index (`test` unsharded, `test-merge`; never a shard, whose runs
    /// the merge registers, nor `check`, which judges a folder again).
    pub register: bool,
    /// Write suite.html (`test`, `test-merge`).
    pub page: bool,
    /// An all-skipped suite exits 0 instead of [`exit::NOTHING_CHECKED`].
    pub allow_all_skipped: bool,
}

/// Prints the table and counts, writes JUnit, registers the suite in the run index and writes
/// `suite.html` (those two said, never fatal); the exit code of the whole.
pub fn finish(s: &SuiteRun, runs: &[CaseRun], junit: Option<&Path>) -> Outcome {
    print!("{}", table(runs));
    let [pass, fail, skip, err] = verdict::junit::counts(runs);
    println!("suite {}: {pass} passed, {fail} failed, {skip} skipped, {err} errors — {}", s.name, s.dir.display());
    if let Some(p) = junit {
        std::fs::write(p, verdict::junit::report(s.name, runs))
            .with_context(|| format!("writing {}", p.display()))
            .code(exit::INTERNAL)?;
    }
    let code = if err > 0 {
        exit::TEST_ERROR
    } else if fail > 0 {
        exit::TEST_FAILED
    } else if pass == 0 && !s.allow_all_skipped {
        println!("suite {}: no criterion passed: nothing was checked (exit {})", s.name, exit::NOTHING_CHECKED);
        exit::NOTHING_CHECKED
    } else {
        exit::OK
    };
    if !s.page {
        return Ok(code);
    }
    let index = crate::index::default_path().filter(|_| s.register).and_then(|path| {
        let row = crate::index::record::SuiteRow {
            name: s.name,
            file: s.file,
            folder: s.dir,
            started_unix_s: s.started_unix_s,
            exit_code: code,
            build: crate::index::build(),
        };
        let go = || -> anyhow::Result<rusqlite::Connection> {
            let mut c = crate::index::open(&path)?;
            crate::index::record::suite(&mut c, &row, runs)?;
            Ok(c)
        };
        go().map_err(|e| eprintln!("supervisor: the suite is not in the index {}: {e:#}", path.display())).ok()
    });
    let t = std::time::Instant::now();
    let info = crate::output::html::suite_page::SuiteInfo {
        name: s.name,
        dir: s.dir,
        index: index.as_ref(),
        tolerance: crate::output::html::suite_page::TOLERANCE,
    };
    let html = crate::output::html::suite_page::render(&info, runs);
    let page = s.dir.join("suite.html");
    match std::fs::write(&page, &html) {
        Ok(()) => eprintln!(
            "supervisor: {} ({:.0} kB in {:.0} ms)",
            page.display(),
            html.len() as f64 / 1024.0,
            t.elapsed().as_secs_f64() * 1e3
        ),
        Err(e) => eprintln!("supervisor: no suite.html: writing {}: {e}", page.display()),
    }
    Ok(code)
}

/// A case run as `shard.json` keeps it (its place in the whole plan beside it).
fn run_json(index: usize, r: &CaseRun) -> serde_json::Value {
    serde_json::json!({
        "index": index,
        "case": r.case,
        "mode": r.mode.name(),
        "judgements": r.judgements,
        "error": r.error,
        "criteria": r.criteria,
        "time_s": r.time_s,
        "folder": r.folder,
        "attachments": r.attachments,
    })
}

/// `DIR/shard.json`: the suite, which shard of how many, how many runs the whole plan has, and
/// this shard's runs with their places.
pub fn write_shard(
    dir: &Path,
    suite: &str,
    shard: crate::shard::Shard,
    plan_len: usize,
    indices: &[usize],
    runs: &[CaseRun],
) -> anyhow::Result<()> {
    let v = serde_json::json!({
        "suite": suite,
        "shard": shard,
        "plan_len": plan_len,
        "runs": indices.iter().zip(runs).map(|(i, r)| run_json(*i, r)).collect::<Vec<_>>(),
    });
    let p = dir.join("shard.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v)?).with_context(|| format!("writing {}", p.display()))
}

#[derive(serde::Deserialize)]
struct ShardFile {
    suite: String,
    shard: crate::shard::Shard,
    plan_len: usize,
    runs: Vec<RunFile>,
}

#[derive(serde::Deserialize)]
struct RunFile {
    index: usize,
    case: String,
    mode: String,
    judgements: Vec<verdict::Judgement>,
    error: Option<String>,
    criteria: Vec<String>,
    time_s: f64,
    folder: std::path::PathBuf,
    attachments: Vec<std::path::PathBuf>,
}

/// The shard folders of one suite, checked (one suite, one split, every shard once, every run
/// of the plan once) and merged in the plan's order.
pub fn read_shards(dirs: &[std::path::PathBuf]) -> anyhow::Result<(String, Vec<CaseRun>)> {
    let mut files = Vec::new();
    for d in dirs {
        let p = d.join("shard.json");
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("reading {} (a folder of `test --shard`)", p.display()))?;
        let f: ShardFile = serde_json::from_str(&text).with_context(|| format!("{}: not a shard file", p.display()))?;
        files.push(f);
    }
    let shards: Vec<crate::shard::Shard> = files.iter().map(|f| f.shard).collect();
    crate::shard::check_complete(&shards).map_err(|e| anyhow::anyhow!("test-merge: {e}"))?;
    let suite = files[0].suite.clone();
    if let Some(f) = files.iter().find(|f| f.suite != suite || f.plan_len != files[0].plan_len) {
        anyhow::bail!(
            "test-merge: shard {} is of suite {:?} ({} runs), not {suite:?} ({} runs)",
            f.shard.index,
            f.suite,
            f.plan_len,
            files[0].plan_len
        );
    }
    let plan_len = files[0].plan_len;
    let mut all: Vec<RunFile> = files.into_iter().flat_map(|f| f.runs).collect();
    all.sort_by_key(|r| r.index);
    if all.len() != plan_len || all.iter().enumerate().any(|(i, r)| r.index != i) {
        anyhow::bail!("test-merge: the shards' runs are not the whole plan once");
    }
    let runs = all
        .into_iter()
        .map(|r| {
            let mode = verdict::Mode::parse(&r.mode).ok_or_else(|| anyhow::anyhow!("test-merge: mode {:?}", r.mode))?;
            Ok(CaseRun {
                case: r.case,
                mode,
                judgements: r.judgements,
                error: r.error,
                criteria: r.criteria,
                time_s: r.time_s,
                folder: r.folder,
                attachments: r.attachments,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok((suite, runs))
}
