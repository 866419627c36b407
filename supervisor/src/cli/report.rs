//! `supervisor report DIR`: a human summary of a finished run folder, its plots and report.html
//! rendered again from the files in it (report.json and run.mcap, or trace.csv and timing.csv) —
//! no rig needed — and the folder registered in the run index if no run did (a recovered one).

use crate::exit::{self, Outcome, WithCode};
use crate::runfile::folder::{load_timing, load_trace};
use anyhow::Context;
use serde_json::Value;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A run folder written by `supervisor run`.
    pub dir: PathBuf,
    /// Only print the summary; do not re-render the plots.
    #[arg(long)]
    pub no_plots: bool,
}

pub fn run(a: Args) -> Outcome {
    // a run that ended without its supervisor: report.json is rebuilt from the folder first
    let recovered = crate::runfile::recover::ensure_report(&a.dir).code(exit::CONFIG)?;
    let path = a.dir.join("report.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display())).code(exit::CONFIG)?;
    let r: Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display())).code(exit::CONFIG)?;
    if r["recovered"] == true {
        print!("{}", crate::runfile::recover::text(&r));
        if recovered.is_some() {
            println!("  written: {}", path.display());
        }
    } else {
        print!("{}", crate::output::present::text(&r));
    }
    if !a.no_plots {
        let per_second: Vec<u64> = r["timing"]["deadline_misses"]["per_second"]
            .as_array()
            .map(|v| v.iter().filter_map(Value::as_u64).collect())
            .unwrap_or_default();
        // the plots come from the recording, through the run's own analysis (a long run's
        // folder has no CSV files); a folder without run.mcap falls back to its CSV files
        let (samples, ticks, hists, stride) = if crate::output::mcap::path_in(&a.dir).exists() {
            let (an, _) = crate::runfile::folder::rebuild(&a.dir).code(exit::CONFIG)?;
            let stride = an.series.stride;
            (an.series.samples, an.series.ticks, an.hists.map(|h| h.h), stride)
        } else {
            let samples = load_trace(&a.dir.join("trace.csv")).code(exit::CONFIG)?;
            let ticks = load_timing(&a.dir.join("timing.csv")).code(exit::CONFIG)?;
            let mut hists = [(); 4].map(|_| crate::run::hist::Latency::new());
            for t in &ticks {
                for (h, v) in hists.iter_mut().zip(t.values()) {
                    v.inspect(|v| h.record_ns(*v));
                }
            }
            (samples, ticks, hists.map(|h| h.h), 1)
        };
        // the folder is outside input: its controller's name names plot files, so only its
        // letters, digits and dashes do (never a `/` or `..` that leads out of the folder)
        let controller = verdict::suite::slug(r["controller"].as_str().unwrap_or("controller"));
        let info = crate::output::plots::RunPlotInfo {
            controller: &controller,
            markers: r["injections"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|i| {
                    (i["spec"]["at_s"].as_f64().unwrap_or(0.0), i["spec"]["kind"].as_str().unwrap_or("").to_string())
                })
                .collect(),
            misses_per_second: &per_second,
            deadline_us: r["timing"]["deadline_us"].as_f64().unwrap_or(f64::NAN),
            stride,
        };
        if !samples.is_empty() {
            crate::output::plots::run_plots(&a.dir, &info, &samples, &ticks, hists.each_ref()).code(exit::INTERNAL)?;
        }
        println!("plots written to {}", a.dir.display());
        crate::output::html::run_page::publish(&a.dir);
    }
    // a folder no run registered (its supervisor died) joins the index now
    crate::index::register_run_folder(&a.dir);
    Ok(exit::OK)
}
