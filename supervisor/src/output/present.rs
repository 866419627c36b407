//! Present: the run report as text for a terminal (`supervisor run` prints it; `report.json`
//! holds the same figures).

use crate::output::report::RunReport;
use crate::run::hist::Percentiles;

pub fn text(r: &RunReport) -> String {
    let t = &r.timing;
    let p = |x: &Percentiles| {
        format!("p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}", x.p50, x.p90, x.p99, x.p999, x.max)
    };
    let mut s = String::new();
    s += &format!(
        "run {} ({}, {}): {} — exit code {}\n",
        r.run_id, r.control.scenario, r.control.controller, r.outcome, r.exit_code
    );
    if let Some(e) = r.run_end.as_ref().filter(|e| !e.causes.is_empty()) {
        let causes: Vec<String> = e.causes.iter().map(|c| format!("{} at t = {:.3} s", c.cause, c.at_s)).collect();
        s += &format!("  brought down by {}; ended: {}\n", causes.join(", then "), e.ending.name());
    }
    s += &format!(
        "  {} mode, {} cycles, step {} µs, deadline {} µs: {} misses (longest run {}, rejected {}, late {})\n",
        t.mode,
        t.cycles,
        t.step_us,
        t.deadline_us,
        t.deadline_misses.total,
        t.deadline_misses.longest_consecutive,
        t.deadline_misses.rejected,
        t.deadline_misses.late_discarded
    );
    if t.mode == "real-time" {
        s += &format!("  wake-up lateness µs:   {}\n", p(&t.wake_lateness_us));
    } else {
        s += &format!("  lockstep throughput: {:.0} ticks/s\n", t.ticks_per_s);
    }
    s += &format!("  loop latency µs:       {}\n", p(&t.loop_latency_us));
    s += &format!("  controller compute µs: {}\n", p(&t.controller_compute_us));
    s += &format!("  plant step µs:         {}\n", p(&t.plant_step_us));
    s += &crate::output::results::table(std::slice::from_ref(&r.control));
    s += &format!("  trace_sha256 {}\n", r.control.trace_sha256.as_deref().unwrap_or("(incomplete trace)"));
    if let Some(rec) = &r.recording {
        let n: u64 = rec.messages.values().sum();
        s += &match &rec.error {
            None => format!(
                "  recording {}: {:.1} MB, {n} messages, {} dropped\n",
                rec.file,
                rec.bytes as f64 / 1e6,
                rec.dropped
            ),
            Some(e) => match rec.stopped_at_s {
                Some(t) => format!(
                    "  RECORDING INCOMPLETE: {e}, {t:.3} s after it started (newest tick written {}); {} records not written after, {:.1} MB kept\n",
                    rec.last_tick_written.map_or("none".to_string(), |k| k.to_string()),
                    rec.records_lost,
                    rec.bytes as f64 / 1e6
                ),
                None => format!("  recording failed: {e}\n"),
            },
        };
    }
    if let Some(l) = &r.link {
        s += &crate::run::link::text(l);
    }
    if let Some(t) = r.plant_watchdog_safe_stop_at_s {
        s += &format!("  SAFE-STOP by the plant's watchdog at t = {t:.3} s (no valid torque for too long)\n");
    }
    s += &crate::output::violations::text(&r.contract_violations);
    for d in &r.drives {
        s += &crate::run::drives::text(d);
    }
    if let Some(d) = &r.drive_fault {
        s += &format!("  DRIVE FAULT at t = {:.3} s: {} (the plant safe-stopped)\n", d.at_s, d.what);
    }
    if let Some(l) = &r.loss {
        s +=
            &format!("  LOST {}: {} (detected {:.0} µs after its last state)\n", l.what, l.how, l.detection_latency_us);
    }
    s
}
