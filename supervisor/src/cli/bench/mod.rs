//! `supervisor bench`: the rig measured against this machine's own floor. Interleaved in rounds,
//! so both see the same machine weather: (a) a bare absolute-time periodic loop with the plant's
//! real-time settings (our cyclictest, run as its own process), (b) the full three-process rig,
//! and (c) `cyclictest` itself when it is installed. Reports wake-up lateness percentiles, the
//! share of periods late by more than D, the rig's loop latency, the ratios rig/floor, and with
//! `--rates` the miss rate per loop rate. Writes bench.json, bench.hlog and bench-nines.png.

pub mod compare;
pub mod floor;
pub mod pingpong;
mod rounds;

use crate::cli::bench::floor::hist;
use crate::exit::{self, Failure, Outcome, WithCode};
use anyhow::anyhow;
use clap::Parser;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "scenarios/u-shape.toml")]
    pub scenario: PathBuf,
    /// Measured seconds per side (floor and rig each), split over the rounds.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    #[arg(long, default_value_t = 6)]
    pub rounds: u32,
    /// Real-time profile for the floor loop and the rig (SCHED_FIFO, mlockall, affinity, ...).
    #[arg(long)]
    pub rt: bool,
    /// Burn CPU on the other core during the measurement.
    #[arg(long)]
    pub load: bool,
    /// Also run the rig at these loop rates [Hz], e.g. 1000,2000,5000,10000.
    #[arg(long, value_delimiter = ',')]
    pub rates: Vec<u32>,
    /// Seconds per rate for --rates (default: seconds / rounds).
    #[arg(long)]
    pub rate_seconds: Option<f64>,
    #[arg(long)]
    pub controller: Option<String>,
    /// Also run the rig each round with this controller-proc (another build, e.g. the one
    /// before a change): its loop latency beside this build's, against the same ping-pong floor.
    #[arg(long, value_name = "PATH")]
    pub compare_controller_bin: Option<PathBuf>,
    /// Bench folder; default runs/bench-<UTC time>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// A rig run's wake-up lateness and loop latency after the warm-up, and its (cycles, misses).
fn rig_hists(an: &crate::run::analyse::Analysis) -> (Histogram<u64>, Histogram<u64>, u64, u64) {
    (an.hists[0].h.clone(), an.hists[1].h.clone(), an.warm_ticks, an.warm_misses)
}

/// Percentiles of a side [µs].
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Pct {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
}

pub(crate) fn pct(h: &Histogram<u64>) -> Pct {
    if h.is_empty() {
        return Pct::default();
    }
    let us = |ns: u64| ns as f64 / 1000.0;
    Pct {
        count: h.len(),
        p50: us(h.value_at_quantile(0.5)),
        p99: us(h.value_at_quantile(0.99)),
        p999: us(h.value_at_quantile(0.999)),
        p9999: us(h.value_at_quantile(0.9999)),
        max: us(h.max()),
    }
}

/// Share of recorded values above `d_ns`.
fn share_above(h: &Histogram<u64>, d_ns: u64) -> f64 {
    if h.is_empty() {
        return 0.0;
    }
    let above: u64 = h.iter_recorded().filter(|v| v.value_iterated_to() > d_ns).map(|v| v.count_at_value()).sum();
    above as f64 / h.len() as f64
}

#[derive(Debug, Clone, Serialize)]
pub struct Side {
    pub wake_lateness_us: Pct,
    /// Share of periods whose wake-up was later than the deadline D.
    pub late_over_deadline_share: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RigSide {
    #[serde(flatten)]
    pub side: Side,
    pub loop_latency_us: Pct,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub miss_rate: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Ratios {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RateResult {
    pub rate_hz: u32,
    pub deadline_us: f64,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub miss_rate: f64,
    pub wake_lateness_us: Pct,
    pub loop_latency_us: Pct,
    /// The bare loop at the same rate and settings, in the same rounds: its share of periods
    /// whose wake-up was later than the same D.
    pub floor_late_over_deadline_share: f64,
    pub floor_wake_lateness_us: Pct,
    /// miss_rate / floor share (what the rig adds over the machine at this rate).
    pub ratio_rig_to_floor: f64,
}

/// The IPC floor: a bare ping-pong with the rig's settings and wait mechanism.
#[derive(Debug, Clone, Serialize)]
pub struct PingPong {
    /// Ping published → ping received by the other process.
    pub one_way_latency_us: Pct,
    /// The rig's loop latency (state published → torque sent) / the one-way latency.
    pub ratio_rig_loop_to_one_way: Ratios,
}

#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    pub nproc: usize,
    pub kernel: String,
    pub cpu_model: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub seconds_per_side: f64,
    pub rounds: u32,
    pub rt: bool,
    pub load: bool,
    pub period_us: f64,
    pub deadline_us: f64,
    pub floor: Side,
    pub rig: RigSide,
    /// cyclictest (rt-tests) with the same period and priority, if installed.
    pub cyclictest: Option<Side>,
    pub cyclictest_note: String,
    /// rig / floor wake-up lateness per percentile.
    pub ratio_rig_to_floor: Ratios,
    pub pingpong: PingPong,
    pub rates: Vec<RateResult>,
    /// `--compare-controller-bin`: the rig with the other controller-proc.
    pub compare: Option<crate::cli::bench::compare::CompareSide>,
    /// The highest rate whose miss rate stayed below 1e-4.
    pub highest_rate_below_1e4_misses: Option<u32>,
    /// The rig in lockstep against its floor, the bare ping-pong back to back.
    pub lockstep: Lockstep,
}

/// Lockstep throughput against its floor: a back-to-back iceoryx2 ping-pong of two processes
/// (state-sized payloads, two hops a round, the rig's wait mechanism, no period) beside the
/// rig's lockstep run with its recording on, measured in the same rounds. An absolute ticks/s
/// says more about the VM of the day than about the rig; the ratio does not. The floor is the
/// faster of the ping-pong's placements (as placed, and both on one CPU).
#[derive(Debug, Clone, Serialize)]
pub struct Lockstep {
    /// The floor's rounds and rate: those of the faster placement, named in `floor_placement`.
    pub floor_rounds: u64,
    pub floor_rounds_per_s: f64,
    pub floor_placement: String,
    /// Every placement measured.
    pub placements: Vec<FloorPlacement>,
    pub rig_ticks: u64,
    pub rig_ticks_per_s: f64,
    /// rig ticks/s ÷ floor rounds/s (the goal: ≥ 0.8).
    pub ratio_rig_to_floor: f64,
}

/// The back-to-back ping-pong in one placement of its two processes.
#[derive(Debug, Clone, Serialize)]
pub struct FloorPlacement {
    pub placement: String,
    /// The one CPU both sides were pinned to (none: as placed).
    pub cpu: Option<usize>,
    pub rounds: u64,
    pub rounds_per_s: f64,
}

fn machine() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim().to_string();
    Machine { nproc: std::thread::available_parallelism().map_or(1, |n| n.get()), kernel, cpu_model }
}

#[derive(Parser)]
struct RunOnly {
    #[command(flatten)]
    args: crate::run::Args,
}

fn rig_args(list: &[String]) -> Result<crate::run::Args, Failure> {
    let mut v = vec!["run".to_string()];
    v.extend_from_slice(list);
    RunOnly::try_parse_from(v).map(|r| r.args).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)
}

/// One --rates rate, summed over the rounds.
struct RateAcc {
    deadline_ns: u64,
    cycles: u64,
    misses: u64,
    late: Histogram<u64>,
    lp: Histogram<u64>,
    floor: Histogram<u64>,
}

impl Default for RateAcc {
    fn default() -> Self {
        RateAcc { deadline_ns: 0, cycles: 0, misses: 0, late: hist(), lp: hist(), floor: hist() }
    }
}

pub fn run(a: Args) -> Outcome {
    let plan = rounds::Plan::new(&a)?;
    let stop = crate::run::stop_flag()?;
    let mut burner = plan.burner(&a)?;
    let mut acc = rounds::Acc::new(&a);
    for r in 0..a.rounds {
        if stop.load(std::sync::atomic::Ordering::Relaxed) > 0 {
            break;
        }
        plan.floor_and_rig(&a, r, &mut acc)?;
        plan.cyclictest_and_pingpong(&a, r, &mut acc)?;
        plan.lockstep(&a, r, &mut acc)?;
        for i in 0..a.rates.len() {
            if stop.load(std::sync::atomic::Ordering::Relaxed) > 0 {
                break;
            }
            plan.rate(&a, r, i, &mut acc)?;
        }
    }
    if let Some(b) = burner.as_mut() {
        let _ = b.child.kill();
        b.finish(1000);
    }
    let rep = acc.report(&a, &plan);
    write_outputs(&plan.out, &rep, &acc.intervals, &acc.floor_h, &acc.rig_late, &acc.rig_loop, acc.cyc_h.as_ref())
        .code(exit::INTERNAL)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rep).code(exit::INTERNAL)?);
    } else {
        print!("{}", text(&rep));
        println!("bench folder: {}", plan.out.display());
    }
    Ok(exit::OK)
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    dir: &Path,
    rep: &BenchReport,
    intervals: &[(&'static str, u32, Histogram<u64>)],
    floor: &Histogram<u64>,
    rig_late: &Histogram<u64>,
    rig_loop: &Histogram<u64>,
    cyc: Option<&Histogram<u64>>,
) -> anyhow::Result<()> {
    std::fs::write(dir.join("bench.json"), serde_json::to_string_pretty(rep)?)?;
    let mut buf = Vec::new();
    {
        let mut ser = V2DeflateSerializer::new();
        let mut b = IntervalLogWriterBuilder::new();
        b.add_comment("wmr-hil bench: one interval per round and side, values in ns");
        let mut log = b.begin_log_with(&mut buf, &mut ser)?;
        for (tag, round, h) in intervals {
            log.write_histogram(h, Duration::from_secs(u64::from(*round)), Duration::from_secs(1), Tag::new(tag))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    std::fs::write(dir.join("bench.hlog"), buf)?;
    let mut curves: Vec<(&str, &Histogram<u64>)> =
        vec![("floor lateness", floor), ("rig lateness", rig_late), ("rig loop latency", rig_loop)];
    if let Some(c) = cyc {
        curves.push(("cyclictest", c));
    }
    crate::output::plots::nines_from_histograms(
        &dir.join("bench-nines.png"),
        "floor vs rig: wake-up lateness and loop latency",
        &curves,
    )
}

fn text(r: &BenchReport) -> String {
    let row = |name: &str, p: &Pct, share: f64| {
        format!(
            "{:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>12.2e}\n",
            name, p.p50, p.p99, p.p999, p.p9999, p.max, share
        )
    };
    let mut s = format!(
        "bench: {} s per side in {} rounds, period {} µs, deadline {} µs, rt {}, load {} ({} cores, {})\n",
        r.seconds_per_side, r.rounds, r.period_us, r.deadline_us, r.rt, r.load, r.machine.nproc, r.machine.kernel
    );
    s += &format!(
        "{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>12}\n",
        "wake lateness µs", "p50", "p99", "p99.9", "p99.99", "max", "late > D"
    );
    s += &row("floor", &r.floor.wake_lateness_us, r.floor.late_over_deadline_share);
    s += &row("rig", &r.rig.side.wake_lateness_us, r.rig.side.late_over_deadline_share);
    if let Some(c) = &r.cyclictest {
        s += &row("cyclictest", &c.wake_lateness_us, c.late_over_deadline_share);
    } else {
        s += &format!("{}\n", r.cyclictest_note);
    }
    let q = &r.ratio_rig_to_floor;
    s += &format!(
        "{:<18} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}\n",
        "ratio rig/floor", q.p50, q.p99, q.p999, q.p9999, q.max
    );
    let l = &r.rig.loop_latency_us;
    s += &format!(
        "{:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}\n",
        "rig loop latency", l.p50, l.p99, l.p999, l.p9999, l.max
    );
    let p = &r.pingpong.one_way_latency_us;
    s += &format!(
        "{:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}\n",
        "ping-pong one-way", p.p50, p.p99, p.p999, p.p9999, p.max
    );
    let q = &r.pingpong.ratio_rig_loop_to_one_way;
    s += &format!(
        "{:<18} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}\n",
        "ratio loop/one-way", q.p50, q.p99, q.p999, q.p9999, q.max
    );
    s += &format!(
        "rig: {} cycles, {} deadline misses (miss rate {:.2e})\n",
        r.rig.cycles, r.rig.deadline_misses, r.rig.miss_rate
    );
    let ls = &r.lockstep;
    let each: Vec<String> =
        ls.placements.iter().map(|p| format!("{:.0} rounds/s {}", p.rounds_per_s, p.placement)).collect();
    s += &format!(
        "lockstep: rig {:.0} ticks/s (recording on) against its floor, a back-to-back ping-pong, {:.0} rounds/s: ratio {:.2} (floor placements: {})\n",
        ls.rig_ticks_per_s, ls.floor_rounds_per_s, ls.ratio_rig_to_floor, each.join("; ")
    );
    if let Some(c) = &r.compare {
        s += &crate::cli::bench::compare::text(c, l, q.p50, q.p99);
    }
    if !r.rates.is_empty() {
        s += &format!(
            "{:>8} {:>7} {:>10} {:>10} {:>12} {:>10} {:>14} {:>14}\n",
            "rate Hz", "D µs", "cycles", "misses", "rig miss", "floor >D", "rig/floor", "floor p99 µs"
        );
    }
    for x in &r.rates {
        s += &format!(
            "{:>8} {:>7.0} {:>10} {:>10} {:>12.2e} {:>10.2e} {:>14.2} {:>14.1}\n",
            x.rate_hz,
            x.deadline_us,
            x.cycles,
            x.deadline_misses,
            x.miss_rate,
            x.floor_late_over_deadline_share,
            x.ratio_rig_to_floor,
            x.floor_wake_lateness_us.p99
        );
    }
    if !r.rates.is_empty() {
        let best = r.highest_rate_below_1e4_misses.map_or("none".to_string(), |hz| format!("{hz} Hz"));
        s += &format!("highest rate with miss rate < 1e-4: {best}\n");
    }
    s
}
