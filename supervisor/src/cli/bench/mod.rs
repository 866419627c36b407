//! `supervisor bench`: the rig measured against this machine's own floor. Interleaved in rounds,
//! so both see the same machine weather: (a) a bare absolute-time periodic loop with the plant's
//! real-time settings (our cyclictest, run as its own process), (b) the full three-process rig,
//! and (c) `cyclictest` itself when it is installed. Reports wake-up lateness percentiles, the
//! share of periods late by more than D, the rig's loop latency, the ratios rig/floor, and with
//! `--rates` the miss rate per loop rate. Writes bench.json, bench.hlog and bench-nines.png.

pub mod compare;
pub mod floor;
pub mod pingpong;

use crate::cli::bench::floor::{cyclictest, hist, run_floor};
use crate::exit::{self, Failure, Outcome, WithCode};
use anyhow::{anyhow, Context};
use clap::Parser;
use common::scenario::Scenario;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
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
    let scn = Scenario::load(&a.scenario).code(exit::CONFIG)?;
    if !(a.seconds > 0.0 && a.rounds >= 1) {
        return Err(anyhow!("--seconds must be > 0 and --rounds >= 1")).code(exit::CONFIG);
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("bench-{}", crate::run::utc_stamp())));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display())).code(exit::INTERNAL)?;
    let h_ns = (scn.sim.step_s * 1e9).round() as u64;
    let d_ns = scn.deadline_ns();
    let per_round = a.seconds / f64::from(a.rounds);
    let ticks = (per_round * 1e9 / h_ns as f64).round() as u64;
    let warmup = ((scn.rig.warmup_s * 1e9) / h_ns as f64).round() as u64;
    let cfg = scn.rig.rt;
    let exe = std::env::current_exe().context("locating the supervisor").code(exit::INTERNAL)?;
    let stop = crate::run::stop_flag()?;

    // --load: one burner on the core the loops are not pinned to (or CPU 0)
    let loop_cpu = if a.rt { cfg.plant_cpu } else { None };
    let other = match loop_cpu {
        Some(1) | None => 0,
        Some(_) => 1,
    };
    let mut burner = if a.load {
        let total = 3.0 * a.seconds
            + 30.0 * f64::from(a.rounds)
            + a.rates.len() as f64 * (2.0 * a.rate_seconds.unwrap_or(a.seconds) + 10.0 * f64::from(a.rounds));
        Some(crate::run::ChildProc {
            name: "burn",
            child: Command::new(&exe)
                .args(["burn", "--cpu", &other.to_string(), "--seconds", &total.to_string()])
                .stdout(Stdio::null())
                .spawn()
                .context("starting the CPU burner")
                .code(exit::INTERNAL)?,
            exit: None,
        })
    } else {
        None
    };

    let mut floor_h = hist();
    let mut rig_late = hist();
    let mut rig_loop = hist();
    let mut cyc_h: Option<Histogram<u64>> = None;
    let mut pp_h = hist();
    let mut compare = a.compare_controller_bin.clone().map(crate::cli::bench::compare::Compare::new);
    if a.rates.contains(&0) || a.rates.iter().any(|&hz| hz > 1_000_000) {
        return Err(anyhow!("--rates: each rate must be 1..=1000000 Hz")).code(exit::CONFIG);
    }
    let rate_secs = a.rate_seconds.unwrap_or(a.seconds);
    let mut rate_acc: Vec<RateAcc> = a.rates.iter().map(|_| RateAcc::default()).collect();
    let mut cyc_note = String::new();
    let (mut cycles, mut misses) = (0u64, 0u64);
    let mut intervals: Vec<(&'static str, u32, Histogram<u64>)> = Vec::new();
    let base_args = |extra: &[String]| -> Vec<String> {
        let mut v = vec![
            "--scenario".to_string(),
            a.scenario.display().to_string(),
            "--miss-policy".into(),
            "warn".into(),
            // a measurement, not a pass/fail: no safe-stop, whatever the machine does
            "--plant-watchdog-ticks".into(),
            "1000000000".into(),
            "--no-plots".into(),
        ];
        if a.rt {
            v.push("--rt".into());
        }
        if let Some(c) = &a.controller {
            v.push("--controller".into());
            v.push(c.clone());
        }
        v.extend_from_slice(extra);
        v
    };
    for r in 0..a.rounds {
        if stop.load(std::sync::atomic::Ordering::Relaxed) > 0 {
            break;
        }
        // (a) the floor, as its own process
        let loop_cpu = if a.rt { cfg.plant_cpu } else { None };
        let h = run_floor(&exe, &out, &r.to_string(), ticks, h_ns, warmup, a.rt, cfg.plant_priority, loop_cpu)
            .code(exit::INTERNAL)?;
        floor_h.add(&h).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
        intervals.push(("floor_lateness", r, h));

        // (b) the rig, for as long plus its warm-up (and the other controller's, in turn first)
        let dur = per_round + scn.rig.warmup_s;
        let sides: &[bool] = match (&compare, r % 2) {
            (None, _) => &[false],
            (Some(_), 0) => &[false, true],
            (Some(_), _) => &[true, false],
        };
        for &other in sides {
            let mut extra = vec![
                "--duration".into(),
                dur.to_string(),
                "--out".into(),
                out.join(format!("rig-{}round-{r}", if other { "other-" } else { "" })).display().to_string(),
            ];
            if let (true, Some(c)) = (other, &compare) {
                extra.extend(["--controller-bin".into(), c.bin.display().to_string()]);
            }
            let (_, an, _) = crate::run::execute(&rig_args(&base_args(&extra))?)?;
            let (hl, hp, n, m) = rig_hists(&an);
            if let (true, Some(c)) = (other, compare.as_mut()) {
                c.add(&hl, &hp, n, m)?;
                continue;
            }
            cycles += n;
            misses += m;
            rig_late.add(&hl).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
            rig_loop.add(&hp).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
            intervals.push(("rig_lateness", r, hl));
            intervals.push(("rig_loop_latency", r, hp));
        }

        // (c) cyclictest, if it is there
        match cyclictest(ticks, h_ns / 1000, cfg.plant_priority, if a.rt { cfg.plant_cpu } else { None }, a.rt) {
            Some(h) => {
                cyc_h.get_or_insert_with(hist).add(&h).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
                intervals.push(("cyclictest", r, h));
            }
            None => {
                cyc_note = "cyclictest not found: install it with `apt-get install rt-tests` for a third column".into()
            }
        }

        // (d) the IPC floor: ping-pong with the plant's and the controller's settings
        let h =
            crate::cli::bench::pingpong::round(&exe, &out, r, ticks, h_ns, warmup, a.rt, &cfg).code(exit::INTERNAL)?;
        pp_h.add(&h).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
        intervals.push(("pingpong_one_way", r, h));

        // (e) each --rates rate: the floor, then the rig, at that rate
        for (i, &hz) in a.rates.iter().enumerate() {
            if stop.load(std::sync::atomic::Ordering::Relaxed) > 0 {
                break;
            }
            let step_ns = 1_000_000_000 / u64::from(hz);
            let step_us = step_ns / 1000;
            let w = ((scn.rig.warmup_s * 1e9) / step_ns as f64).round() as u64;
            let n = ((rate_secs / f64::from(a.rounds)) * 1e9 / step_ns as f64).round() as u64;
            let loop_cpu = if a.rt { cfg.plant_cpu } else { None };
            let tag = format!("{hz}-{r}");
            let fh =
                run_floor(&exe, &out, &tag, n, step_ns, w, a.rt, cfg.plant_priority, loop_cpu).code(exit::INTERNAL)?;
            let ra = rig_args(&base_args(&[
                "--duration".into(),
                (n as f64 * step_ns as f64 / 1e9 + scn.rig.warmup_s).to_string(),
                "--step-us".into(),
                step_us.to_string(),
                "--out".into(),
                out.join(format!("rig-rate-{hz}-round-{r}")).display().to_string(),
            ]))?;
            let (rep, an, _) = crate::run::execute(&ra)?;
            let (hl, hp, nc, m) = rig_hists(&an);
            let acc = &mut rate_acc[i];
            acc.deadline_ns = (rep.timing.deadline_us * 1000.0).round() as u64;
            acc.cycles += nc;
            acc.misses += m;
            acc.late.add(&hl).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
            acc.lp.add(&hp).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
            acc.floor.add(&fh).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
        }
    }

    let rates: Vec<RateResult> = a
        .rates
        .iter()
        .zip(&rate_acc)
        .map(|(&hz, acc)| {
            let miss_rate = if acc.cycles > 0 { acc.misses as f64 / acc.cycles as f64 } else { f64::NAN };
            let floor_share = share_above(&acc.floor, acc.deadline_ns);
            RateResult {
                rate_hz: hz,
                deadline_us: acc.deadline_ns as f64 / 1000.0,
                cycles: acc.cycles,
                deadline_misses: acc.misses,
                miss_rate,
                wake_lateness_us: pct(&acc.late),
                loop_latency_us: pct(&acc.lp),
                floor_late_over_deadline_share: floor_share,
                floor_wake_lateness_us: pct(&acc.floor),
                ratio_rig_to_floor: if floor_share > 0.0 { miss_rate / floor_share } else { f64::NAN },
            }
        })
        .collect();
    if let Some(b) = burner.as_mut() {
        let _ = b.child.kill();
        b.finish(1000);
    }
    let fl = pct(&floor_h);
    let rl = pct(&rig_late);
    let pp = pct(&pp_h);
    let lp = pct(&rig_loop);
    let ratio = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
    let rep = BenchReport {
        machine: machine(),
        seconds_per_side: a.seconds,
        rounds: a.rounds,
        rt: a.rt,
        load: a.load,
        period_us: h_ns as f64 / 1000.0,
        deadline_us: d_ns as f64 / 1000.0,
        floor: Side { wake_lateness_us: fl, late_over_deadline_share: share_above(&floor_h, d_ns) },
        rig: RigSide {
            side: Side { wake_lateness_us: rl, late_over_deadline_share: share_above(&rig_late, d_ns) },
            loop_latency_us: lp,
            cycles,
            deadline_misses: misses,
            miss_rate: if cycles > 0 { misses as f64 / cycles as f64 } else { f64::NAN },
        },
        cyclictest: cyc_h
            .as_ref()
            .map(|h| Side { wake_lateness_us: pct(h), late_over_deadline_share: share_above(h, d_ns) }),
        cyclictest_note: cyc_note,
        ratio_rig_to_floor: Ratios {
            p50: ratio(rl.p50, fl.p50),
            p99: ratio(rl.p99, fl.p99),
            p999: ratio(rl.p999, fl.p999),
            p9999: ratio(rl.p9999, fl.p9999),
            max: ratio(rl.max, fl.max),
        },
        pingpong: PingPong {
            one_way_latency_us: pp,
            ratio_rig_loop_to_one_way: Ratios {
                p50: ratio(lp.p50, pp.p50),
                p99: ratio(lp.p99, pp.p99),
                p999: ratio(lp.p999, pp.p999),
                p9999: ratio(lp.p9999, pp.p9999),
                max: ratio(lp.max, pp.max),
            },
        },
        highest_rate_below_1e4_misses: rates.iter().filter(|r| r.miss_rate < 1e-4).map(|r| r.rate_hz).max(),
        rates,
        compare: compare.as_ref().map(|c| c.result(&pp, &lp)),
    };
    write_outputs(&out, &rep, &intervals, &floor_h, &rig_late, &rig_loop, cyc_h.as_ref()).code(exit::INTERNAL)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rep).code(exit::INTERNAL)?);
    } else {
        print!("{}", text(&rep));
        println!("bench folder: {}", out.display());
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
