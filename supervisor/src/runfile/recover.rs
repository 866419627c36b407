//! A run folder whose supervisor died (SIGKILL, OOM, a panic, the power): no `report.json`,
//! a `run.mcap` without its footer, perhaps cut inside a chunk, and the last
//! `report.partial.json`. [`ensure_report`] rebuilds `report.json` from what the folder holds,
//! so that `report`, `export` and `replay` read it like any other: the recording read up to its
//! last complete record through the run's own tick join and analysis, the partial report for
//! what the recording cannot say (which run, how far the supervisor saw it go, when it was last
//! alive). The rebuilt report says `recovered: true` and the outcome `supervisor_lost`.

use crate::run::analyse::Analysis;
use crate::runfile::mcap::each_tick_of_cut;
use anyhow::{Context, Result};
use common::scenario::Scenario;
use serde_json::{json, Value};
use std::path::Path;

/// What a rebuild recovered.
#[derive(Debug, Clone)]
pub struct Recovered {
    pub report: Value,
}

/// `report.json` of `dir`, rebuilt first if the run ended without its supervisor. None: the
/// folder has its own report.
pub fn ensure_report(dir: &Path) -> Result<Option<Recovered>> {
    if dir.join("report.json").exists() {
        return Ok(None);
    }
    let r = rebuild_report(dir)?;
    crate::output::partial::write_atomically(&dir.join("report.json"), &r.report)
        .with_context(|| format!("writing {}", dir.join("report.json").display()))?;
    Ok(Some(r))
}

/// The report an unfinished folder supports (nothing is written).
pub fn rebuild_report(dir: &Path) -> Result<Recovered> {
    let file = dir.join("scenario.resolved.toml");
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("reading {} (not a run folder, or one whose run never started)", file.display()))?;
    let scn = Scenario::from_toml(&text, &file.display().to_string())?;
    let pp = dir.join(crate::output::partial::FILE);
    let partial: Value = match std::fs::read(&pp) {
        Ok(b) => serde_json::from_slice(&b).with_context(|| format!("parsing {}", pp.display()))?,
        Err(_) => Value::Null,
    };
    let lockstep = partial["timing_mode"].as_str() == Some("lockstep");
    let h_ns = (scn.sim.step_s * 1e9).round() as u64;
    let warmup = ((scn.rig.warmup_s * 1e9) / h_ns as f64).round() as u64;
    let mut an = Analysis::new(&scn, lockstep, h_ns, warmup);
    let mcap = crate::output::mcap::path_in(dir);
    // when the newest recorded state was published (CLOCK_MONOTONIC): against the instant the
    // supervisor died, what the cut cost
    let mut newest_published_ns = None::<u64>;
    let (read, cut) = if mcap.exists() {
        let r = each_tick_of_cut(&mcap, true, scn.ticks(), |j| {
            for s in [j.state, j.next].into_iter().flatten() {
                newest_published_ns = Some(newest_published_ns.map_or(s.t_publish_ns, |n| n.max(s.t_publish_ns)));
            }
            an.tick(j)
        })?;
        (Some(r.counts), Some(r.cut))
    } else {
        (None, None)
    };
    an.finish();
    let h_s = scn.sim.step_s;
    // the newest tick the recording holds with its successor state, as the run's own report counts
    let recovered_ticks = an.ticks;
    let recovered_s = recovered_ticks as f64 * h_s;
    let seen_s = partial["last_t_s"].as_f64();
    let metrics = (an.samples > 0).then(|| an.metrics(0));
    let report = json!({
        "recovered": true,
        "outcome": "supervisor_lost",
        "why": "the run ended without its supervisor (killed, out of memory, or the machine stopped): this report is rebuilt from run.mcap and report.partial.json",
        "run_id": partial["run_id"],
        "controller": partial["controller"],
        "scenario": scn.name,
        "timing": { "mode": if lockstep { "lockstep" } else { "real-time" }, "deadline_misses": { "per_second": an.per_second() } },
        "ticks_planned": partial["ticks_planned"],
        "cycles": recovered_ticks,
        "recovered_through_s": recovered_s,
        "supervisor_last_saw_s": seen_s,
        // what the supervisor saw beyond what the recording kept: the flush period and the tap
        "lost_ms": seen_s.map(|s| (s - recovered_s).max(0.0) * 1e3),
        "supervisor_last_alive_unix_ms": partial["updated_unix_ms"],
        "pids": { "supervisor": partial["supervisor_pid"], "plant": partial["plant_pid"], "controller": partial["controller_pid"] },
        "recording": {
            "file": "run.mcap",
            "states": read.map(|r| r.states),
            "torques": read.map(|r| r.torques),
            // states and torques beyond the run's last tick: damage, skipped
            "beyond_run": read.map(|r| r.beyond_run),
            "newest_state_published_ns": newest_published_ns,
            "cut_after_messages": cut.as_ref().and_then(|c| c.after_messages),
            "cut_why": cut.as_ref().and_then(|c| c.why.clone()),
            "flush_period_ms": crate::output::mcap::FLUSH_PERIOD_MS,
        },
        "metrics": metrics,
        "trace_complete": false,
    });
    Ok(Recovered { report })
}

/// The lines `supervisor report` prints for a rebuilt report.
pub fn text(r: &Value) -> String {
    format!(
        "run {} ENDED WITHOUT ITS SUPERVISOR: report.json rebuilt from the recording\n  recovered {} ticks ({:.3} s) of {}; the supervisor last saw t = {}; lost {}\n  recording: {} states, cut after {} messages{}\n",
        r["run_id"].as_str().unwrap_or("?"),
        r["cycles"],
        r["recovered_through_s"].as_f64().unwrap_or(0.0),
        r["ticks_planned"],
        r["supervisor_last_saw_s"].as_f64().map_or("?".into(), |s| format!("{s:.3} s")),
        r["lost_ms"].as_f64().map_or("?".into(), |m| format!("{m:.0} ms")),
        r["recording"]["states"],
        r["recording"]["cut_after_messages"],
        r["recording"]["cut_why"].as_str().map_or(String::new(), |w| format!(" ({w})")),
    )
}
