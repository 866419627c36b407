//! `supervisor report DIR`: a human summary of a finished run folder, and its plots rendered
//! again from the files in it (report.json and run.mcap, or trace.csv and timing.csv) — no rig
//! needed.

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

fn summary(r: &Value) -> String {
    let t = &r["timing"];
    let p = |h: &Value| {
        format!(
            "p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
            h["p50"].as_f64().unwrap_or(f64::NAN),
            h["p90"].as_f64().unwrap_or(f64::NAN),
            h["p99"].as_f64().unwrap_or(f64::NAN),
            h["p999"].as_f64().unwrap_or(f64::NAN),
            h["max"].as_f64().unwrap_or(f64::NAN)
        )
    };
    let m = &t["deadline_misses"];
    let mut s = format!(
        "run {} — {} {} from {}: {} (exit code {})\n",
        r["run_id"].as_str().unwrap_or("?"),
        r["scenario"].as_str().unwrap_or("?"),
        r["controller"].as_str().unwrap_or("?"),
        r["initial"],
        r["outcome"].as_str().unwrap_or("?"),
        r["exit_code"]
    );
    s += &format!(
        "  {} mode, {} cycles, deadline {} µs: {} misses (longest run {}, rejected {}, late {})\n",
        t["mode"].as_str().unwrap_or("?"),
        t["cycles"],
        t["deadline_us"],
        m["total"],
        m["longest_consecutive"],
        m["rejected"],
        m["late_discarded"]
    );
    s += &format!("  wake-up lateness µs:   {}\n", p(&t["wake_lateness_us"]));
    s += &format!("  loop latency µs:       {}\n", p(&t["loop_latency_us"]));
    s += &format!("  controller compute µs: {}\n", p(&t["controller_compute_us"]));
    s += &format!("  plant step µs:         {}\n", p(&t["plant_step_us"]));
    s += &format!(
        "  settling 10 mm / 2 mm: {} / {} s, RMS e after 1 s {:.2e} m, peak torque {:.2} N·m\n",
        r["settling_time_s_10mm"],
        r["settling_time_s_2mm"],
        r["rms_error_m_after_1s"].as_f64().unwrap_or(f64::NAN),
        r["peak_torque_nm"].as_f64().unwrap_or(f64::NAN)
    );
    s += &format!("  trace_sha256 {}\n", r["trace_sha256"].as_str().unwrap_or("(incomplete)"));
    if !r["loss"].is_null() {
        s += &format!(
            "  LOST {}: {} (detected {} µs after its last message)\n",
            r["loss"]["what"], r["loss"]["how"], r["loss"]["detection_latency_us"]
        );
    }
    if !r["escalation"].is_null() {
        s += &format!(
            "  ESCALATED to safe-stop at t = {} s after {} consecutive misses\n",
            r["escalation"]["at_s"], r["escalation"]["consecutive_misses"]
        );
    }
    for i in r["injections"].as_array().into_iter().flatten() {
        s += &format!(
            "  inject {} at {} s: {}\n",
            i["spec"]["kind"],
            i["spec"]["at_s"],
            i["outcome"].as_str().unwrap_or("")
        );
    }
    s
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
        print!("{}", summary(&r));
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
        let info = crate::output::plots::RunPlotInfo {
            controller: r["controller"].as_str().unwrap_or("controller"),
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
    }
    Ok(exit::OK)
}
