//! `supervisor export RUN_DIR --csv`: a run's `trace.csv` and `timing.csv` written from its
//! `run.mcap`, streamed (an hour-long run's folder keeps no CSV; this gives it one in the memory
//! of a few chunks). The rows go through the same tick join, sample and timing definitions as
//! the run's own analysis, and the trace's `trace_sha256` is checked against report.json: equal
//! means the recording held every state and torque the run's analysis used.

use crate::exit::{self, Outcome, WithCode};
use crate::run::analyse::sample_of;
use crate::run::ticks::tick_timing;
use crate::runfile::folder::shape_of;
use crate::runfile::mcap::each_tick;
use anyhow::{anyhow, Context, Result};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A run folder (with run.mcap, report.json and scenario.resolved.toml).
    pub run_dir: PathBuf,
    /// Write trace.csv and timing.csv.
    #[arg(long)]
    pub csv: bool,
    /// Where to write them (default: the run folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
pub struct ExportReport {
    pub trace_csv: String,
    pub timing_csv: String,
    pub trace_rows: u64,
    pub timing_rows: u64,
    pub states: u64,
    pub torques: u64,
    pub torques_unjoined: u64,
    /// States and torques whose seq is beyond the run's N (a damaged file): skipped.
    pub beyond_run: u64,
    pub trace_sha256: String,
    /// report.json's (None: the run's trace was incomplete, so it has none).
    pub report_trace_sha256: Option<String>,
    pub matches_report: bool,
}

fn export(dir: &Path, out: &Path) -> Result<ExportReport> {
    crate::runfile::recover::ensure_report(dir)?;
    let sh = shape_of(dir)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (tp, mp) = (out.join("trace.csv"), out.join("timing.csv"));
    let open = |p: &Path| -> Result<std::io::BufWriter<std::fs::File>> {
        Ok(std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?))
    };
    let (mut tw, mut mw) = (open(&tp)?, open(&mp)?);
    writeln!(tw, "{}", crate::output::results::CSV_HEADER)?;
    writeln!(mw, "{}", crate::output::folder::TIMING_CSV_HEADER)?;
    let traj = sh.scn.trajectory.build();
    let ppf = sh.scn.controller.fpp_nftsmc.ppf();
    let mut hasher = common::trace::TraceHasher::new();
    let (mut trace_rows, mut timing_rows) = (0u64, 0u64);
    let mut err: Option<std::io::Error> = None;
    let counts = each_tick(&crate::output::mcap::path_in(dir), false, sh.scn.ticks(), |j| {
        let t = tick_timing(j.k as usize, sh.lockstep, sh.h_ns, j.state, j.torque, j.next);
        let mut r = crate::output::folder::timing_row(&mut mw, &t);
        timing_rows += 1;
        if let (Some(s), Some(nx)) = (&j.state, &j.next) {
            let smp = sample_of(&traj, &ppf, s, nx, j.torque.as_ref());
            hasher.update(&smp);
            r = r.and(crate::output::results::csv_row(&mut tw, &smp));
            trace_rows += 1;
        }
        if let Err(e) = r {
            err.get_or_insert(e);
        }
    })?;
    if let Some(e) = err {
        return Err(e).context(format!("writing {} / {}", tp.display(), mp.display()));
    }
    tw.flush()?;
    mw.flush()?;
    let sha = hasher.finish_hex();
    let rep_sha = sh.report["trace_sha256"].as_str().map(str::to_string);
    Ok(ExportReport {
        trace_csv: tp.display().to_string(),
        timing_csv: mp.display().to_string(),
        trace_rows,
        timing_rows,
        states: counts.states,
        torques: counts.torques,
        torques_unjoined: counts.torques_unjoined,
        beyond_run: counts.beyond_run,
        matches_report: rep_sha.as_deref() == Some(sha.as_str()),
        trace_sha256: sha,
        report_trace_sha256: rep_sha,
    })
}

pub fn run(a: Args) -> Outcome {
    if !a.csv {
        return Err(anyhow!("export: say what to export (--csv)")).code(exit::CONFIG);
    }
    let out = a.out.clone().unwrap_or_else(|| a.run_dir.clone());
    let r = export(&a.run_dir, &out).code(exit::CONFIG)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r).code(exit::INTERNAL)?);
    } else {
        println!(
            "{}: {} rows, {}: {} rows (from {} states, {} torques in run.mcap)",
            r.trace_csv, r.trace_rows, r.timing_csv, r.timing_rows, r.states, r.torques
        );
        match &r.report_trace_sha256 {
            Some(s) if r.matches_report => println!("trace_sha256 {s}: the same as report.json"),
            Some(s) => println!(
                "trace_sha256 {} differs from report.json's {s}: the recording lacks messages the run used (see report.json recording.dropped)",
                r.trace_sha256
            ),
            None => println!("trace_sha256 {} (report.json has none: the run's trace was incomplete)", r.trace_sha256),
        }
    }
    // a complete run whose recording does not give its trace back: the CSV files are not the run's
    Ok(if r.report_trace_sha256.is_some() && !r.matches_report { exit::REPLAY_DIFFERS } else { exit::OK })
}
