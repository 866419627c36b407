//! Analyse: the run's figures, online. Every joined tick (state k, torque k, state k+1) is folded
//! into the control metrics, `trace_sha256`, the latency histograms (whole run and one interval a
//! second, for the `.hlog` files), the miss counts, the injection windows and the plot series, and
//! then dropped. What is kept grows with the run's seconds (misses per second, one compressed
//! histogram interval a second), never with its ticks; a run of at most [`KEEP_TICKS`] ticks also
//! keeps its trace and timing rows for `trace.csv` and `timing.csv`.

use crate::run::hist::Latency;
use crate::run::join::Joined;
use crate::run::ticks::{tick_timing, TickTiming};
use common::metrics;
use common::plant::wheel_to_body;
use common::ppf::Ppf;
use common::scenario::Scenario;
use common::trace::{Sample, TraceHasher};
use common::trajectory::Trajectory;
use contract::{state_flags, State, Torque};
use hdrhistogram::serialization::{Serializer, V2DeflateSerializer};

/// Runs of at most this many ticks keep every trace and timing row for the CSV files and the
/// plots (≈ 12 MB at 60 000); longer runs keep a plot series of [`PLOT_POINTS`] and leave the
/// CSV files to `supervisor export RUN_DIR --csv`, which reads them from `run.mcap`.
pub const KEEP_TICKS: u64 = 60_000;
/// Points per plot series of a long run.
pub const PLOT_POINTS: u64 = 20_000;

/// The sample of tick k: state k's z and the torque the plant integrated over [t_k, t_{k+1})
/// (from state k+1), exactly as `simulate` records it.
pub fn sample_of(traj: &Trajectory, ppf: &Ppf, s: &State, next: &State, tq: Option<&Torque>) -> Sample {
    let r = traj.eval(s.t_s);
    let body = wheel_to_body(next.prev_applied_wheel_nm);
    Sample {
        t_s: s.t_s,
        xd_m: [r.pos.x, r.pos.y],
        z: [s.x_m, s.y_m, s.theta_rad, s.u_mps, s.r_radps],
        tau_wheel_nm: next.prev_applied_wheel_nm,
        tau_body_nm: [body.x, body.y],
        sigma: tq.map_or([f64::NAN; 2], |t| t.sigma),
        p_m: ppf.eval(s.t_s).p,
    }
}

/// One injection's window, counted as its ticks pass.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    pub spec: common::inject::Inject,
    /// States k0+1 ..= k1 are inside (their flags tell what happened on the tick before).
    k0: u64,
    k1: u64,
    end_s: f64,
    pub misses: u64,
    pub rejected: u64,
    pub safe_stop_at_s: Option<f64>,
    pub peak_error_m: f64,
    pub peak_error_at_s: f64,
}

/// End of the window in which an injection's effects are counted [s]: its duration plus 0.1 s;
/// for one-shot faults the ticks they hit plus 0.1 s; for steps (no duration) 2 s of response.
pub fn window_end_s(spec: &common::inject::Inject, h_s: f64) -> f64 {
    use common::inject::InjectKind::*;
    match (spec.kind, spec.for_s) {
        (_, Some(d)) => spec.at_s + d + 0.1,
        (Drop, None) => spec.at_s + spec.count as f64 * h_s + 0.1,
        (Corrupt, None) => spec.at_s + h_s + 0.1,
        (Kill, None) => spec.at_s + 0.1,
        _ => spec.at_s + 2.0,
    }
}

impl Window {
    pub fn new(spec: common::inject::Inject, h_s: f64) -> Self {
        let end_s = window_end_s(&spec, h_s);
        Window {
            spec,
            k0: (spec.at_s / h_s).floor().max(0.0) as u64,
            k1: (end_s / h_s).ceil().max(0.0) as u64,
            end_s,
            misses: 0,
            rejected: 0,
            safe_stop_at_s: None,
            peak_error_m: 0.0,
            peak_error_at_s: spec.at_s,
        }
    }

    fn next_state(&mut self, s: &State) {
        if s.seq <= self.k0 || s.seq > self.k1 {
            return;
        }
        self.misses += u64::from(s.flags & state_flags::PREV_MISSED != 0);
        self.rejected += u64::from(s.flags & state_flags::PREV_REJECTED != 0);
        if self.safe_stop_at_s.is_none() && s.flags & state_flags::SAFE_STOP != 0 {
            self.safe_stop_at_s = Some(s.t_s);
        }
    }

    fn sample(&mut self, smp: &Sample) {
        if smp.t_s >= self.spec.at_s && smp.t_s < self.end_s {
            let e = smp.error_m();
            let n = (e[0] * e[0] + e[1] * e[1]).sqrt();
            if n > self.peak_error_m {
                (self.peak_error_m, self.peak_error_at_s) = (n, smp.t_s);
            }
        }
    }
}

/// A latency's histogram over one second of run time, and the finished seconds, compressed.
pub struct Intervals {
    current: Latency,
    sec: Option<u64>,
    /// (second, V2-deflate bytes of that second's histogram).
    pub done: Vec<(u64, Vec<u8>)>,
}

impl Intervals {
    fn new() -> Self {
        Intervals { current: Latency::new(), sec: None, done: Vec::new() }
    }

    fn record(&mut self, t_s: f64, v: u64) {
        let s = t_s.max(0.0).floor() as u64;
        if self.sec.is_some_and(|x| x != s) {
            self.close();
        }
        self.sec = Some(s);
        self.current.record_ns(v);
    }

    fn close(&mut self) {
        if let Some(s) = self.sec.take() {
            let mut buf = Vec::new();
            // serialising a valid histogram into a Vec cannot fail; if it did, the second is left out
            if V2DeflateSerializer::new().serialize(&self.current.h, &mut buf).is_ok() {
                self.done.push((s, buf));
            }
            self.current.h.reset();
        }
    }
}

/// What the analysis kept for the plots and CSV files.
#[derive(Default)]
pub struct Series {
    /// Every sample (runs of at most KEEP_TICKS), or one every `stride`.
    pub samples: Vec<Sample>,
    /// Every tick, or per `stride` ticks their maxima (flags or-ed).
    pub ticks: Vec<TickTiming>,
    /// 1: every row kept (the CSV files can be written from these).
    pub stride: u64,
    bucket: Option<TickTiming>,
}

impl Series {
    fn tick(&mut self, t: &TickTiming, s: Option<&Sample>) {
        let k = t.k as u64;
        if let Some(s) = s.filter(|_| k.is_multiple_of(self.stride)) {
            self.samples.push(*s);
        }
        if self.stride == 1 {
            self.ticks.push(*t);
            return;
        }
        let max = |a: Option<u64>, b: Option<u64>| a.max(b);
        let b = self.bucket.get_or_insert(*t);
        (b.lateness_ns, b.loop_ns, b.compute_ns, b.step_ns) = (
            max(b.lateness_ns, t.lateness_ns),
            max(b.loop_ns, t.loop_ns),
            max(b.compute_ns, t.compute_ns),
            max(b.step_ns, t.step_ns),
        );
        b.missed |= t.missed;
        b.rejected |= t.rejected;
        b.safe_stop |= t.safe_stop;
        if (k + 1).is_multiple_of(self.stride) {
            self.ticks.extend(self.bucket.take());
        }
    }
}

/// The online analysis of one run.
pub struct Analysis {
    lockstep: bool,
    h_ns: u64,
    warmup: u64,
    traj: Trajectory,
    ppf: Ppf,
    metrics: metrics::Online,
    hasher: TraceHasher,
    /// Ticks joined, and whether each had state k and state k+1 (a sample).
    pub ticks: u64,
    pub samples: u64,
    /// Whole-run histograms after the warm-up, in the order of `TIMING_NAMES`.
    pub hists: [Latency; 4],
    pub intervals: [Intervals; 4],
    miss_run: u64,
    pub longest_miss_run: u64,
    per_second: Vec<u64>,
    pub safe_stop_ticks: u64,
    pub first_safe_stop_s: Option<f64>,
    /// The first tick whose next state carries DRIVE_FAULT (same indexing as `first_safe_stop_s`).
    pub first_drive_fault_s: Option<f64>,
    pub clamp_events: u64,
    pub nonfinite_events: u64,
    /// Ticks and misses after the warm-up (what `bench` compares).
    pub warm_ticks: u64,
    pub warm_misses: u64,
    pub windows: Vec<Window>,
    pub series: Series,
}

impl Analysis {
    /// Sized by the scenario only: `ticks` is its N.
    pub fn new(scn: &Scenario, lockstep: bool, h_ns: u64, warmup: u64) -> Self {
        let n = scn.ticks();
        let h_s = h_ns as f64 / 1e9;
        let secs = (n as f64 * h_s).ceil() as usize + 1;
        let stride = if n <= KEEP_TICKS { 1 } else { n.div_ceil(PLOT_POINTS) };
        let keep = (n / stride + 2) as usize;
        Analysis {
            lockstep,
            h_ns,
            warmup,
            traj: scn.trajectory.build(),
            ppf: scn.controller.fpp_nftsmc.ppf(),
            metrics: metrics::Online::new(),
            hasher: TraceHasher::new(),
            ticks: 0,
            samples: 0,
            hists: [Latency::new(), Latency::new(), Latency::new(), Latency::new()],
            intervals: [Intervals::new(), Intervals::new(), Intervals::new(), Intervals::new()],
            miss_run: 0,
            longest_miss_run: 0,
            per_second: vec![0; secs],
            safe_stop_ticks: 0,
            first_safe_stop_s: None,
            first_drive_fault_s: None,
            clamp_events: 0,
            nonfinite_events: 0,
            warm_ticks: 0,
            warm_misses: 0,
            windows: scn.inject.iter().map(|i| Window::new(*i, h_s)).collect(),
            series: Series { samples: Vec::with_capacity(keep), ticks: Vec::with_capacity(keep), stride, bucket: None },
        }
    }

    /// A live injection's window, from its tick on (opened before the join reaches that tick).
    pub fn open_window(&mut self, spec: common::inject::Inject) {
        self.windows.push(Window::new(spec, self.h_ns as f64 / 1e9));
    }

    /// One joined tick (in tick order).
    pub fn tick(&mut self, j: &Joined) {
        let t = tick_timing(j.k as usize, self.lockstep, self.h_ns, j.state, j.torque, j.next);
        self.ticks += 1;
        if j.k >= self.warmup {
            for ((h, iv), v) in self.hists.iter_mut().zip(self.intervals.iter_mut()).zip(t.values()) {
                if let Some(v) = v {
                    h.record_ns(v);
                    iv.record(t.t_s, v);
                }
            }
            self.warm_ticks += 1;
            self.warm_misses += u64::from(t.missed);
        }
        if t.missed {
            self.miss_run += 1;
            self.longest_miss_run = self.longest_miss_run.max(self.miss_run);
            if let Some(c) = self.per_second.get_mut(t.t_s.max(0.0) as usize) {
                *c += 1;
            }
        } else {
            self.miss_run = 0;
        }
        if t.safe_stop {
            self.safe_stop_ticks += 1;
            self.first_safe_stop_s.get_or_insert(t.t_s);
        }
        if t.drive_fault {
            self.first_drive_fault_s.get_or_insert(t.t_s);
        }
        self.clamp_events += u64::from(t.clamp);
        self.nonfinite_events += u64::from(t.nonfinite);
        if let Some(nx) = &j.next {
            self.windows.iter_mut().for_each(|w| w.next_state(nx));
        }
        let sample = match (&j.state, &j.next) {
            (Some(s), Some(nx)) => Some(sample_of(&self.traj, &self.ppf, s, nx, j.torque.as_ref())),
            _ => None,
        };
        if let Some(smp) = &sample {
            self.metrics.push(smp);
            self.hasher.update(smp);
            self.samples += 1;
            self.windows.iter_mut().for_each(|w| w.sample(smp));
        }
        self.series.tick(&t, sample.as_ref());
    }

    /// The end of the run: closes the last histogram intervals.
    pub fn finish(&mut self) {
        self.intervals.iter_mut().for_each(Intervals::close);
        if let Some(b) = self.series.bucket.take() {
            self.series.ticks.push(b);
        }
    }

    pub fn metrics(&self, saturation_events: u64) -> metrics::Metrics {
        self.metrics.finish(self.clamp_events, saturation_events)
    }

    pub fn trace_sha256(&self) -> String {
        self.hasher.clone().finish_hex()
    }

    /// Misses in each second of the ticks joined.
    pub fn per_second(&self) -> Vec<u64> {
        let secs = (self.ticks as f64 * self.h_ns as f64 / 1e9).ceil() as usize;
        self.per_second[..secs.clamp(1, self.per_second.len())].to_vec()
    }

    /// Whether the CSV files can be written from the series (every row kept).
    pub fn has_rows(&self) -> bool {
        self.series.stride == 1
    }
}

#[cfg(test)]
#[path = "analyse_tests.rs"]
mod tests;
