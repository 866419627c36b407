//! The run's timing record in standard formats: per metric an HdrHistogram interval log
//! (`<name>.hlog`, V2 deflate-compressed, one interval per second of simulation time, tagged with
//! the metric's name, values in ns) and a percentile distribution (`<name>.hgrm`, the layout of
//! HdrHistogram's `outputPercentileDistribution`, values in µs); and `timing.csv`, one row per tick.

use crate::hist::Latency;
use crate::report::RunInfo;
use crate::ticks::{TickTiming, TIMING_NAMES};
use anyhow::{anyhow, Context, Result};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, SystemTime};

pub fn write_timing_csv(path: &Path, ticks: &[TickTiming]) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "k,t,wake_lateness_us,loop_latency_us,controller_compute_us,plant_step_us,missed,rejected,safe_stop")?;
    let us = |v: Option<u64>| v.map_or(String::new(), |v| format!("{:.3}", v as f64 / 1000.0));
    for t in ticks {
        let v = t.values();
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{}",
            t.k,
            t.t_s,
            us(v[0]),
            us(v[1]),
            us(v[2]),
            us(v[3]),
            u8::from(t.missed),
            u8::from(t.rejected),
            u8::from(t.safe_stop)
        )?;
    }
    w.flush()?;
    Ok(())
}

/// Writes `<name>.hlog` and `<name>.hgrm` for each of the four latencies (warm-up excluded).
pub fn write_histograms(dir: &Path, ticks: &[TickTiming], warmup: usize, info: &RunInfo) -> Result<()> {
    // wall-clock time of t_0, for the log's StartTime header
    let start = SystemTime::now()
        - Duration::from_nanos(contract::rt::now_ns().saturating_sub(info.t0_ns.max(1)).min(u64::MAX / 2));
    for (m, name) in TIMING_NAMES.iter().enumerate() {
        let mut total = Latency::new();
        let mut interval = Latency::new();
        let mut sec = None;
        let mut intervals: Vec<(u64, Histogram<u64>)> = Vec::new();
        for t in ticks.iter().filter(|t| t.k >= warmup) {
            let Some(v) = t.values()[m] else { continue };
            let s = t.t_s.floor() as u64;
            if sec.is_some_and(|x| x != s) {
                intervals.push((sec.expect("set"), std::mem::replace(&mut interval, Latency::new()).h));
            }
            sec = Some(s);
            interval.record_ns(v);
            total.record_ns(v);
        }
        if let Some(s) = sec {
            intervals.push((s, interval.h));
        }
        let mut buf = Vec::new();
        {
            let mut ser = V2DeflateSerializer::new();
            let mut b = IntervalLogWriterBuilder::new();
            b.add_comment(&format!(
                "wmr-hil run {}: {name}, values in ns, one interval per second of run time",
                info.run_id
            ));
            b.with_start_time(start);
            let mut log = b.begin_log_with(&mut buf, &mut ser)?;
            let tag = Tag::new(name).ok_or_else(|| anyhow!("tag {name}"))?;
            for (s, h) in &intervals {
                log.write_histogram(h, Duration::from_secs(*s), Duration::from_secs(1), Some(tag))
                    .map_err(|e| anyhow!("writing the {name} interval log: {e:?}"))?;
            }
        }
        std::fs::write(dir.join(format!("{name}.hlog")), buf)?;
        std::fs::write(dir.join(format!("{name}.hgrm")), hgrm(&total.h, 1000.0))?;
    }
    Ok(())
}

/// Percentile distribution text as HdrHistogram prints it, values divided by `scale`.
pub fn hgrm(h: &Histogram<u64>, scale: f64) -> String {
    let mut s = format!("{:>12} {:>14} {:>10} {:>14}\n\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
    if h.is_empty() {
        return s;
    }
    let mut cum = 0u64;
    for v in h.iter_quantiles(5) {
        cum += v.count_since_last_iteration();
        let q = v.quantile_iterated_to();
        let inv = if q < 1.0 { format!("{:>14.2}", 1.0 / (1.0 - q)) } else { String::new() };
        s += &format!("{:>12.3} {:>14.12} {:>10} {}\n", v.value_iterated_to() as f64 / scale, q, cum, inv);
    }
    s += &format!("#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]\n", h.mean() / scale, h.stdev() / scale);
    s += &format!("#[Max     = {:>12.3}, Total count    = {:>12}]\n", h.max() as f64 / scale, h.len());
    s += &format!("#[Buckets = {:>12}, SubBuckets     = {:>12}]\n", h.buckets(), h.distinct_values());
    s
}

/// The run folder: report.json, trace.csv, timing.csv, the histograms and (with `plots`) the PNGs.
pub fn write_folder(
    dir: &Path,
    scn: &common::scenario::Scenario,
    info: &RunInfo,
    rep: &crate::report::RunReport,
    col: &crate::collect::Collected,
    plots: bool,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(rep)?)?;
    let (samples, _) = crate::report::trace(scn, col);
    crate::simulate::write_csv(&dir.join("trace.csv"), &samples)?;
    let ticks = crate::report::tick_timings(info, col);
    write_timing_csv(&dir.join("timing.csv"), &ticks)?;
    write_histograms(dir, &ticks, crate::report::warmup_ticks(scn, info), info)?;
    if plots && !samples.is_empty() {
        let info = crate::plots::RunPlotInfo {
            controller: rep.control.controller.name(),
            markers: rep
                .injections
                .iter()
                .map(|i| (i.spec.at_s, format!("{:?}", i.spec.kind).to_lowercase()))
                .collect(),
            misses_per_second: &rep.timing.deadline_misses.per_second,
            deadline_us: rep.timing.deadline_us,
        };
        crate::plots::run_plots(dir, &info, &samples, &ticks)?;
    }
    Ok(())
}
