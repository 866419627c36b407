//! `supervisor test SUITE.toml`: every case of a suite in every mode it names, one run folder
//! per case and mode under one suite folder, each judged on what it recorded (`verdict`), a
//! table, `verdict.json` per folder, JUnit XML. Each run is this executable again as a child
//! (`simulate` for sil, `run` for the rig modes), so a case runs exactly as a user's command
//! would, and a crash of one is the case's error, not the suite's. Every mistake in the suite
//! is found before the first case runs (`verdict::load_with` and `crate::cases::problems`); a
//! case that runs past its `timeout_s` is stopped (SIGTERM, a grace, SIGKILL) as an error.

use crate::exit::{self, Outcome, WithCode};
use crate::output::verdict as out;
use crate::runfile::signals;
use anyhow::{anyhow, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;
use verdict::junit::CaseRun;
use verdict::{Case, Mode, Suite};

#[derive(clap::Args)]
pub struct Args {
    /// The suite file (TOML; docs/testing.md).
    pub suite: PathBuf,
    /// Only these modes (repeatable); a case runs in the modes it names that are given here.
    #[arg(long, value_parser = out::parse_mode)]
    pub mode: Vec<Mode>,
    /// Only the cases whose name matches this glob (`settles*`).
    #[arg(long)]
    pub case: Option<String>,
    /// Write the verdict as JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// The suite folder (default: runs/suite-NAME-UNIX_TIME); it must not exist yet.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run ids are PREFIX-1, PREFIX-2, … (default: s<pid>); bench's plant command gets its own.
    #[arg(long)]
    pub run_id_prefix: Option<String>,
    /// Run only shard I of N (the case runs with index ≡ I mod N, in the suite's order) and write
    /// them to SUITE_FOLDER/shard.json for `test-merge` (one Slurm array task each: docs/cluster.md).
    #[arg(long, value_parser = crate::shard::parse_shard)]
    pub shard: Option<crate::shard::Shard>,
    /// Exit 0 even when no criterion passed (every one skipped): by default that is exit 10,
    /// as pytest's 5 says that nothing was tested.
    #[arg(long)]
    pub allow_all_skipped: bool,
    /// Print the plan (every case run, and each one `--mode` leaves out) and run nothing.
    #[arg(long)]
    pub dry_run: bool,
}

/// `supervisor test-merge`: the shard folders of one suite, merged.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// The suite folders of `test --shard I/N`, all N of them (each holds shard.json).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Write the merged verdict as JUnit XML here.
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Exit 0 even when no criterion passed (every one skipped).
    #[arg(long)]
    pub allow_all_skipped: bool,
}

/// The folder name of a case in a mode (the suite refuses two cases of one slug).
pub fn slug(case: &str, mode: Mode) -> String {
    format!("{}-{}", verdict::suite::slug(case), mode.name())
}

/// A `--junit` path whose folder does not exist is refused before anything runs.
pub fn check_junit(p: Option<&Path>) -> Result<(), exit::Failure> {
    let Some(p) = p else { return Ok(()) };
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(anyhow!("--junit {}: the folder {} does not exist", p.display(), dir.display())).code(exit::CONFIG);
    }
    Ok(())
}

pub fn run(a: Args) -> Outcome {
    let suite = verdict::load_with(&a.suite, &crate::cases::problems).code(exit::CONFIG)?;
    check_junit(a.junit.as_deref())?;
    let cases = verdict::suite::select(&suite, a.case.as_deref())
        .map_err(|e| anyhow!("--case {:?}: {e}", a.case.as_deref().unwrap_or("")))
        .code(exit::CONFIG)?;
    let whole: Vec<(&Case, Mode)> = cases
        .iter()
        .flat_map(|c| c.modes.iter().filter(|m| a.mode.is_empty() || a.mode.contains(m)).map(move |m| (*c, *m)))
        .collect();
    let shard = a.shard.unwrap_or(crate::shard::Shard { index: 0, count: 1 });
    // (index in the whole plan, case, mode): a shard keeps its runs' places for the merge
    let plan: Vec<(usize, &Case, Mode)> =
        whole.iter().enumerate().filter(|(i, _)| shard.owns(*i)).map(|(i, (c, m))| (i, *c, *m)).collect();
    // what `--mode` leaves out is said, never dropped silently (a cluster runs sil only)
    let left_out: Vec<String> = cases
        .iter()
        .flat_map(|c| c.modes.iter().filter(|m| !(a.mode.is_empty() || a.mode.contains(m))).map(move |m| (c, *m)))
        .map(|(c, m)| format!("{} ({})", c.name, m.name()))
        .collect();
    if !left_out.is_empty() {
        eprintln!("supervisor test: --mode leaves out {} case runs: {}", left_out.len(), left_out.join(", "));
    }
    if a.dry_run {
        for (i, c, m) in &plan {
            println!("run {} {} ({})", i + 1, c.name, m.name());
        }
        for l in &left_out {
            println!("left out {l}");
        }
        return Ok(exit::OK);
    }
    if whole.is_empty() {
        return Err(anyhow!("{}: no case runs in the modes and cases asked for", a.suite.display())).code(exit::CONFIG);
    }
    let dir = a.out.clone().unwrap_or_else(|| {
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        PathBuf::from("runs").join(format!("suite-{}-{now}", verdict::suite::slug(&suite.name)))
    });
    if dir.exists() {
        return Err(anyhow!("{}: the suite folder exists already (give another --out)", dir.display()))
            .code(exit::CONFIG);
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display())).code(exit::INTERNAL)?;
    let started_unix_s = crate::index::now_unix_s();
    let prefix = a.run_id_prefix.clone().unwrap_or_else(|| format!("s{}", std::process::id()));
    let bar = crate::run::progress::SuiteProgress::new(plan.len() as u64);
    let mut runs = Vec::new();
    let mut config_refused = false;
    for (i, (index, case, mode)) in plan.iter().enumerate() {
        bar.start(&format!("{} ({})", case.name, mode.name()));
        let id = format!("{prefix}-{}", index + 1);
        let (r, refused) = run_case(&suite, case, *mode, &dir, &id);
        config_refused |= refused;
        let word = match &r.error {
            Some(_) => verdict::Verdict::Error,
            None => verdict::overall(&r.judgements),
        };
        bar.done(&format!(
            "[{}/{}] {} ({}): {} in {:.1} s",
            i + 1,
            plan.len(),
            case.name,
            mode.name(),
            word.name(),
            r.time_s
        ));
        runs.push(r);
    }
    bar.finish();
    if a.shard.is_some() {
        let indices: Vec<usize> = plan.iter().map(|p| p.0).collect();
        out::write_shard(&dir, &suite.name, shard, whole.len(), &indices, &runs).code(exit::INTERNAL)?;
    }
    // a shard's runs are registered once, by `test-merge`, not here and again there
    let s = out::SuiteRun {
        name: &suite.name,
        file: &a.suite,
        dir: &dir,
        started_unix_s,
        register: a.shard.is_none(),
        page: true,
        allow_all_skipped: a.allow_all_skipped,
    };
    let code = out::finish(&s, &runs, a.junit.as_deref())?;
    // a peer that refused its configuration is a bad configuration, not a failed case
    Ok(if config_refused { exit::CONFIG } else { code })
}

/// `test-merge`: every shard once (a missing or doubled one named), the runs in the suite's
/// order, the table and the JUnit file as one unsharded `test` gives them.
pub fn merge(a: MergeArgs) -> Outcome {
    check_junit(a.junit.as_deref())?;
    let (suite, runs) = out::read_shards(&a.shards).code(exit::CONFIG)?;
    let dir = a.shards.first().and_then(|d| d.parent()).unwrap_or(Path::new("."));
    let s = out::SuiteRun {
        name: &suite,
        file: &a.shards[0],
        dir,
        started_unix_s: crate::index::now_unix_s(),
        register: true,
        page: true,
        allow_all_skipped: a.allow_all_skipped,
    };
    out::finish(&s, &runs, a.junit.as_deref())
}

/// One case in one mode: its folder, the child run, the evaluation. Never fails: what goes
/// wrong is the run's `error`. Returns the case run, and whether its child refused its
/// configuration (exit 2, no report).
fn run_case(suite: &Suite, case: &Case, mode: Mode, dir: &Path, run_id: &str) -> (CaseRun, bool) {
    let folder = dir.join(slug(&case.name, mode));
    let t = Instant::now();
    let criteria = case.expect.iter().map(|e| e.name.clone()).collect();
    let mut r = CaseRun {
        case: case.name.clone(),
        mode,
        judgements: Vec::new(),
        error: None,
        criteria,
        time_s: 0.0,
        folder: folder.clone(),
        attachments: Vec::new(),
    };
    let faults: Vec<&String> = case.inject.iter().filter(|s| crate::cases::is_rig_fault(s)).collect();
    let mut refused = false;
    if mode == Mode::Sil && !faults.is_empty() {
        // judged on a run that never got its stimulus, a criterion would say nothing
        let why =
            format!("stimulus not applied in sil: the rig fault{} {faults:?}", if faults.len() > 1 { "s" } else { "" });
        r.judgements = verdict::eval::skip_all(&case.expect, &why);
        let _ = std::fs::create_dir_all(&folder);
    } else {
        refused = judge(suite, case, mode, run_id, &mut r);
    }
    r.time_s = t.elapsed().as_secs_f64();
    r.attachments = attachments(&folder);
    let v = out::json(&suite.name, &r);
    let _ = std::fs::write(folder.join("verdict.json"), serde_json::to_string_pretty(&v).unwrap_or_default());
    (r, refused)
}

/// The case's child run and the evaluation of what it recorded.
fn judge(suite: &Suite, case: &Case, mode: Mode, run_id: &str, r: &mut CaseRun) -> bool {
    let folder = r.folder.clone();
    match launch(suite, case, mode, &folder, run_id).and_then(|()| signals::read(&folder, mode)) {
        Ok(rec) => {
            r.judgements = verdict::evaluate(&case.expect, &rec);
            // a rig run wrote its own page; a SIL case's folder gets one here
            if mode == Mode::Sil {
                let html = crate::output::html::run_page::render(&rec);
                if let Err(e) = std::fs::write(folder.join("report.html"), html) {
                    eprintln!("supervisor test: no report.html in {}: {e}", folder.display());
                }
            }
        }
        Err(e) => {
            r.error = Some(format!("{e:#}"));
            return e.downcast_ref::<ConfigRefused>().is_some();
        }
    }
    false
}

/// A case's run that ended with exit 2 and no report: its configuration (or a peer's) was refused.
#[derive(Debug)]
struct ConfigRefused(String);

impl std::fmt::Display for ConfigRefused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigRefused {}

fn attachments(folder: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(folder)
        .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "png")).collect())
        .unwrap_or_default();
    v.sort();
    v.push(folder.join("report.json"));
    v
}

/// The case's scenario: the file itself, or (with `set`) a copy with those keys replaced.
fn scenario_for(case: &Case, folder: &Path) -> Result<PathBuf> {
    if case.set.is_empty() {
        return Ok(case.scenario.clone());
    }
    let p = folder.with_extension("scenario.toml");
    std::fs::write(&p, crate::cases::scenario_text(case)?).with_context(|| format!("writing {}", p.display()))?;
    Ok(p)
}

/// The child's arguments for `case` in `mode` into `folder`.
fn child_args(case: &Case, mode: Mode, scenario: &Path, folder: &Path, run_id: &str) -> Vec<String> {
    let mut v: Vec<String> = if mode == Mode::Sil { vec!["simulate".into()] } else { vec!["run".into()] };
    v.extend(["--scenario".into(), scenario.display().to_string(), "--controller".into(), case.controller.clone()]);
    v.extend(["--json".into(), "--out".into(), folder.display().to_string()]);
    if let Some([x, y, th]) = case.initial {
        v.extend(["--initial".into(), format!("{x},{y},{th}")]);
    }
    if let Some(d) = case.duration_s {
        v.extend(["--duration".into(), d.to_string()]);
    }
    // SIL has no processes to stall, kill or cut (a case with such a fault is not run there)
    for i in crate::cases::injections_in(case, mode) {
        v.extend(["--inject".into(), i]);
    }
    match mode {
        Mode::Sil => {}
        Mode::Lockstep => v.push("--lockstep".into()),
        Mode::Rt => {}
        Mode::Bench => v.push("--attach".into()),
    }
    if mode != Mode::Sil {
        v.extend(["--run-id".into(), run_id.into()]);
        v.extend(case.args.iter().cloned());
    }
    v
}

/// How long a case may run: its `timeout_s`, or 3 × its run's duration + 30 s.
fn timeout_of(case: &Case, mode: Mode) -> std::time::Duration {
    let secs = case.timeout_s.unwrap_or_else(|| {
        let d = crate::cases::resolved(case, mode).map_or(60.0, |s| s.sim.duration_s);
        3.0 * d + 30.0
    });
    std::time::Duration::from_secs_f64(secs)
}

/// Runs the case's child (and, in bench mode, the suite's plant command) to its end or its
/// timeout, its output in `folder.log`. A run that ends with its report is done whatever its
/// exit code (a negative case expects a failure); one that leaves no report, or runs past its
/// timeout, could not be judged.
fn launch(suite: &Suite, case: &Case, mode: Mode, folder: &Path, run_id: &str) -> Result<()> {
    let scenario = scenario_for(case, folder)?;
    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    let log_path = folder.with_extension("log");
    let log = std::fs::File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    let mut plant = match (mode, &suite.bench_plant) {
        (Mode::Bench, Some(cmd)) => Some(BenchPlant::start(cmd, run_id, &log)?),
        _ => None,
    };
    let args = child_args(case, mode, &scenario, folder, run_id);
    let child = Command::new(&exe)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log.try_clone()?)
        .spawn()
        .with_context(|| format!("starting {} {}", exe.display(), args.join(" ")))?;
    let limit = timeout_of(case, mode);
    let out = crate::cases::child::wait_bounded(child, limit);
    if let Some(p) = plant.as_mut() {
        p.finish();
    }
    if out.timed_out {
        return Err(anyhow!("timed out after {:.0} s (the case's timeout_s): stopped by SIGTERM", limit.as_secs_f64()));
    }
    let status = out.status.map_or("not reaped".to_string(), |s| s.to_string());
    if mode == Mode::Sil && out.status.is_some_and(|s| s.success()) {
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).context("simulate's JSON")?;
        std::fs::write(folder.join("report.json"), serde_json::to_string_pretty(&sil_report(case, v)?)?)?;
    }
    if !folder.join("report.json").exists() {
        let tail = std::fs::read_to_string(&log_path).unwrap_or_default();
        let last: Vec<&str> = tail.lines().rev().take(3).collect();
        let last = last.into_iter().rev().collect::<Vec<_>>().join(" / ");
        if out.status.and_then(|s| s.code()) == Some(i32::from(exit::CONFIG)) {
            let first = tail.lines().rev().find(|l| l.starts_with("error: ")).unwrap_or(&last);
            return Err(ConfigRefused(format!("configuration refused (exit 2): {first}")).into());
        }
        return Err(anyhow!("`supervisor {}` ended ({status}) without a report: {last}", args[0]));
    }
    Ok(())
}

/// A SIL case folder's report: simulate's result with the outcome the simulation had (a
/// non-finite state fails it), the mode, what was planned (step, duration) and the resolved
/// scenario and injections, as a rig report has them (what `check` compares with a case).
fn sil_report(case: &Case, mut v: serde_json::Value) -> Result<serde_json::Value> {
    let scn = crate::cases::resolved(case, Mode::Sil)?;
    let finite = v["final_state"].as_array().is_some_and(|a| a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)));
    let nonfinite = v["nonfinite_events"].as_u64().unwrap_or(0);
    v["outcome"] = if finite && nonfinite == 0 { "passed" } else { "failed_nonfinite" }.into();
    v["mode"] = "sil".into();
    v["planned"] = serde_json::json!({ "step_s": scn.sim.step_s, "duration_s": scn.sim.duration_s });
    v["injections"] = scn.inject.iter().map(|i| serde_json::json!({ "spec": i })).collect();
    v["scenario_resolved"] = serde_json::to_value(&scn)?;
    Ok(v)
}

/// The bench's plant for one case (a drive bridge): started before the run, `{run_id}` in its
/// arguments replaced; after the run, given 10 s to end on its own, then SIGTERM (a bridge
/// idles its axes), then SIGKILL, and reaped.
struct BenchPlant(std::process::Child);

impl BenchPlant {
    fn start(cmd: &[String], run_id: &str, log: &std::fs::File) -> Result<BenchPlant> {
        let words: Vec<String> = cmd.iter().map(|w| w.replace("{run_id}", run_id)).collect();
        let (prog, rest) = words.split_first().ok_or_else(|| anyhow!("suite.bench_plant is empty"))?;
        // a bare name is looked for beside this executable first (the workspace's binaries), then
        // on PATH
        let beside = std::env::current_exe().ok().and_then(|e| e.parent().map(|d| d.join(prog)));
        let prog = match beside.filter(|p| !prog.contains('/') && p.exists()) {
            Some(p) => p,
            None => PathBuf::from(prog),
        };
        let child = Command::new(&prog)
            .args(rest)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log.try_clone()?)
            .spawn()
            .with_context(|| format!("starting the bench plant `{}`", words.join(" ")))?;
        Ok(BenchPlant(child))
    }
    fn finish(&mut self) {
        let until = Instant::now() + std::time::Duration::from_secs(10);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        crate::cases::child::stop(&mut self.0);
    }
}

impl Drop for BenchPlant {
    fn drop(&mut self) {
        crate::cases::child::stop(&mut self.0);
    }
}
