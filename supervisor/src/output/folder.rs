//! The run's timing record in standard formats: per metric an HdrHistogram interval log
//! (`<name>.hlog`, V2 deflate-compressed, one interval per second of simulation time, tagged with
//! the metric's name, values in ns) and a percentile distribution (`<name>.hgrm`, the layout of
//! HdrHistogram's `outputPercentileDistribution`, values in µs); and `timing.csv`, one row per tick.
//! Everything here is written from the online analysis after the run, never from a per-tick store.

use crate::output::report::RunInfo;
use crate::run::analyse::Analysis;
use crate::run::ticks::{TickTiming, TIMING_NAMES};
use anyhow::{anyhow, Context, Result};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::{Deserializer, V2DeflateSerializer};
use hdrhistogram::Histogram;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, SystemTime};

pub const TIMING_CSV_HEADER: &str =
    "k,t,wake_lateness_us,loop_latency_us,controller_compute_us,plant_step_us,missed,rejected,safe_stop";

/// One row of timing.csv.
pub fn timing_row(w: &mut impl Write, t: &TickTiming) -> std::io::Result<()> {
    let us = |v: Option<u64>| v.map_or(String::new(), |v| format!("{:.3}", v as f64 / 1000.0));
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
    )
}

pub fn write_timing_csv(path: &Path, ticks: &[TickTiming]) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "{TIMING_CSV_HEADER}")?;
    for t in ticks {
        timing_row(&mut w, t)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes `<name>.hlog` and `<name>.hgrm` for each of the four latencies (warm-up excluded), from
/// the analysis' whole-run histograms and its one-second intervals.
pub fn write_histograms(dir: &Path, an: &Analysis, info: &RunInfo) -> Result<()> {
    // wall-clock time of t_0, for the log's StartTime header
    let start = SystemTime::now()
        - Duration::from_nanos(contract::rt::now_ns().saturating_sub(info.t0_ns.max(1)).min(u64::MAX / 2));
    for (m, name) in TIMING_NAMES.iter().enumerate() {
        let mut buf = Vec::new();
        {
            let mut ser = V2DeflateSerializer::new();
            let mut de = Deserializer::new();
            let mut b = IntervalLogWriterBuilder::new();
            b.add_comment(&format!(
                "wmr-hil run {}: {name}, values in ns, one interval per second of run time",
                info.run_id
            ));
            b.with_start_time(start);
            let mut log = b.begin_log_with(&mut buf, &mut ser)?;
            let tag = Tag::new(name).ok_or_else(|| anyhow!("tag {name}"))?;
            for (s, bytes) in &an.intervals[m].done {
                let h: Histogram<u64> = de
                    .deserialize(&mut bytes.as_slice())
                    .map_err(|e| anyhow!("reading back the {name} interval of second {s}: {e}"))?;
                log.write_histogram(&h, Duration::from_secs(*s), Duration::from_secs(1), Some(tag))
                    .map_err(|e| anyhow!("writing the {name} interval log: {e}"))?;
            }
        }
        std::fs::write(dir.join(format!("{name}.hlog")), buf)?;
        std::fs::write(dir.join(format!("{name}.hgrm")), hgrm(&an.hists[m].h, 1000.0))?;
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

/// The run folder: report.json, the histograms, trace.csv and timing.csv (runs of at most
/// `analyse::KEEP_TICKS` ticks; longer ones: `supervisor export RUN_DIR --csv`) and (with
/// `plots`) the PNGs.
pub fn write_folder(
    dir: &Path,
    info: &RunInfo,
    rep: &crate::output::report::RunReport,
    col: &crate::run::collect::Collected,
    plots: bool,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    // atomically: a supervisor killed while writing leaves the partial report, not half a report
    crate::output::partial::write_atomically(&dir.join("report.json"), rep)?;
    let an = &col.analysis;
    if an.has_rows() {
        crate::output::results::write_csv(&dir.join("trace.csv"), &an.series.samples)?;
        write_timing_csv(&dir.join("timing.csv"), &an.series.ticks)?;
    }
    write_histograms(dir, an, info)?;
    if plots && !an.series.samples.is_empty() {
        let p = crate::output::plots::RunPlotInfo {
            controller: &rep.control.controller,
            markers: rep.injections.iter().map(|i| (i.spec.at_s, i.spec.kind.name().to_string())).collect(),
            misses_per_second: &rep.timing.deadline_misses.per_second,
            deadline_us: rep.timing.deadline_us,
            stride: an.series.stride,
        };
        let hists = an.hists.each_ref().map(|h| &h.h);
        crate::output::plots::run_plots(dir, &p, &an.series.samples, &an.series.ticks, hists)?;
    }
    Ok(())
}
