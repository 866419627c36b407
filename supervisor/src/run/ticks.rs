//! Analyse: the timing of one tick, joined from state k, torque k and state k+1. The report
//! (timing.csv, histograms) and the recording (`/wmr/timing`) both use this one definition.

use contract::{state_flags, State, Torque};

/// Timing of one tick, from state k, torque k and state k+1.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickTiming {
    pub k: usize,
    pub t_s: f64,
    /// t_wake − t_nominal (real-time mode only).
    pub lateness_ns: Option<u64>,
    /// t_send of τ_k − t_publish of state k.
    pub loop_ns: Option<u64>,
    /// t_send − t_receive in the controller.
    pub compute_ns: Option<u64>,
    /// The plant's integration of tick k.
    pub step_ns: Option<u64>,
    pub missed: bool,
    pub rejected: bool,
    pub safe_stop: bool,
    /// State k+1 carries DRIVE_FAULT: the plant's drive had failed by then.
    pub drive_fault: bool,
    pub clamp: bool,
    pub nonfinite: bool,
}

/// The four latencies, in the order of [`TIMING_NAMES`].
impl TickTiming {
    pub fn values(&self) -> [Option<u64>; 4] {
        [self.lateness_ns, self.loop_ns, self.compute_ns, self.step_ns]
    }
}

/// Tick k's timing from state k, torque k and state k+1 (each may be missing). The report and
/// the recording both use this one definition.
pub fn tick_timing(
    k: usize,
    lockstep: bool,
    h_ns: u64,
    s: Option<State>,
    tq: Option<Torque>,
    next: Option<State>,
) -> TickTiming {
    use common::control::flags as cf;
    let mut t = TickTiming { k, t_s: k as f64 * h_ns as f64 / 1e9, ..Default::default() };
    if let Some(s) = s {
        t.t_s = s.t_s;
        if !lockstep && s.t_nominal_ns > 0 {
            t.lateness_ns = Some(s.t_wake_ns.saturating_sub(s.t_nominal_ns));
        }
        t.loop_ns = tq.map(|q| q.t_send_ns.saturating_sub(s.t_publish_ns));
    }
    if let Some(q) = tq {
        t.compute_ns = Some(q.t_send_ns.saturating_sub(q.t_receive_ns));
        t.clamp = q.flags & (cf::CLAMP_X | cf::CLAMP_Y) != 0;
        t.nonfinite = q.flags & (cf::NONFINITE_INPUT | cf::NONFINITE_INTERNAL) != 0;
    }
    if let Some(nx) = next {
        t.step_ns = Some(nx.prev_step_ns);
        t.missed = nx.flags & state_flags::PREV_MISSED != 0;
        t.rejected = nx.flags & state_flags::PREV_REJECTED != 0;
        t.safe_stop = nx.flags & state_flags::SAFE_STOP != 0;
        t.drive_fault = nx.flags & state_flags::DRIVE_FAULT != 0;
    }
    t
}

/// Names of the four latencies: report keys, `.hlog` tags and file names.
pub const TIMING_NAMES: [&str; 4] = ["wake_lateness", "loop_latency", "controller_compute", "plant_step"];
