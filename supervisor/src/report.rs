//! The run report of `supervisor run`: control metrics and `trace_sha256` under the same keys as
//! `simulate`, timing percentiles, deadline misses, what was lost and when, the pids, and what
//! the processes allocated in their loops. Written as report.json with the trace CSV and plots.

use crate::hist::{Latency, Percentiles};
use crate::output::ControlResult;
use common::contract::{state_flags, State, Status, Torque};
use common::control::ControllerKind;
use common::metrics;
use common::plant::wheel_to_body;
use common::scenario::{MissPolicy, Scenario};
use common::trace::{trace_sha256, Sample};
use serde::Serialize;
use std::path::Path;

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Pids {
    pub supervisor: u32,
    pub plant: Option<u32>,
    pub controller: Option<u32>,
}

/// A peer lost during the run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Loss {
    pub what: String,
    pub how: String,
    /// When the supervisor noticed [ns, CLOCK_MONOTONIC].
    pub detected_ns: u64,
    /// Detection latency: from the last state the supervisor had received to the detection [µs].
    pub detection_latency_us: f64,
    pub safe_stop_commanded_ns: Option<u64>,
    pub stale_nodes_cleaned: Vec<String>,
}

impl Loss {
    pub fn new(what: &str, how: &str, detected_ns: u64, last_state_ns: u64) -> Self {
        Loss {
            what: what.to_string(),
            how: how.to_string(),
            detected_ns,
            detection_latency_us: detected_ns.saturating_sub(last_state_ns) as f64 / 1000.0,
            ..Default::default()
        }
    }
}

/// What the supervisor knows about the run besides the samples.
#[derive(Debug, Clone)]
pub struct RunInfo {
    pub run_id: String,
    pub scenario_file: String,
    pub controller: ControllerKind,
    pub lockstep: bool,
    pub deadline_ns: u64,
    pub h_ns: u64,
    pub initial: [f64; 3],
    pub miss_policy: MissPolicy,
    pub pids: Pids,
    pub t0_ns: u64,
    pub loss: Option<Loss>,
    pub interrupted: bool,
    pub stale_runs_cleaned: Vec<String>,
    pub residue: Vec<String>,
    pub exit_plant: Option<String>,
    pub exit_controller: Option<String>,
    pub status_plant: Option<Status>,
    pub status_controller: Option<Status>,
}

/// Every state and torque message the supervisor received, by tick.
pub struct Collected {
    pub states: Vec<Option<State>>,
    pub torques: Vec<Option<Torque>>,
    pub final_state: Option<State>,
    pub last_state: Option<State>,
    /// When the last state arrived here [ns].
    pub last_state_ns: u64,
    pub first_state_ns: u64,
    pub out_of_range: u64,
}

impl Collected {
    pub fn new(ticks: u64) -> Self {
        Collected {
            states: vec![None; ticks as usize + 1],
            torques: vec![None; ticks as usize],
            final_state: None,
            last_state: None,
            last_state_ns: 0,
            first_state_ns: 0,
            out_of_range: 0,
        }
    }

    pub fn drain(&mut self, states: &common::ipc::Sub<State>, torques: &common::ipc::Sub<Torque>) {
        while let Ok(Some(s)) = states.receive() {
            let s: State = *s;
            let now = common::rt::now_ns();
            if self.first_state_ns == 0 {
                self.first_state_ns = now;
            }
            self.last_state_ns = now;
            self.last_state = Some(s);
            match self.states.get_mut(s.seq as usize) {
                Some(slot) => *slot = Some(s),
                None => self.out_of_range += 1,
            }
            if s.flags & state_flags::FINAL != 0 {
                self.final_state = Some(s);
            }
        }
        while let Ok(Some(t)) = torques.receive() {
            let t: Torque = *t;
            match self.torques.get_mut(t.seq as usize) {
                Some(slot) => *slot = Some(t),
                None => self.out_of_range += 1,
            }
        }
    }

    /// Ticks integrated: those with a successor state.
    pub fn cycles(&self) -> u64 {
        match self.final_state {
            Some(f) => f.seq,
            None => self.states.iter().rposition(|s| s.is_some()).unwrap_or(0) as u64,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Misses {
    pub total: u64,
    pub longest_consecutive: u64,
    /// Torques that arrived in time but were rejected (non-finite or out of range).
    pub rejected: u64,
    /// Torques that arrived after their deadline and were discarded.
    pub late_discarded: u64,
    /// Misses in each second of the run.
    pub per_second: Vec<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub mode: &'static str,
    pub cycles: u64,
    pub step_us: f64,
    pub deadline_us: f64,
    pub deadline_misses: Misses,
    /// t_wake − t_nominal of each tick (real-time mode only).
    pub wake_lateness_us: Percentiles,
    /// t_send of τ_k − t_publish of state k.
    pub loop_latency_us: Percentiles,
    /// t_send − t_receive in the controller.
    pub controller_compute_us: Percentiles,
    /// Plant integration time per tick.
    pub plant_step_us: Percentiles,
    /// Wall time from the first to the last state received [s].
    pub wall_s: f64,
    /// cycles / wall_s (the lockstep throughput).
    pub ticks_per_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Allocations {
    pub plant_loop: Option<u64>,
    pub controller_loop: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    #[serde(flatten)]
    pub control: ControlResult,
    pub run_id: String,
    /// passed, interrupted, peer_lost.
    pub outcome: &'static str,
    pub exit_code: u8,
    pub trace_complete: bool,
    pub samples: u64,
    pub timing: Timing,
    pub pids: Pids,
    pub loss: Option<Loss>,
    pub allocations: Allocations,
    pub rt_flags: (Option<u32>, Option<u32>),
    pub child_exit: (Option<String>, Option<String>),
    pub stale_runs_cleaned: Vec<String>,
    pub residue_after_cleanup: Vec<String>,
    pub miss_policy: MissPolicy,
    pub versions: Versions,
    pub scenario_file: String,
    pub scenario_resolved: Scenario,
}

#[derive(Debug, Clone, Serialize)]
pub struct Versions {
    pub wmr_hil: &'static str,
    pub contract: u32,
}

/// The trace the rig produced: sample k is state k's z and the torque the plant integrated over
/// [t_k, t_{k+1}) (from state k+1), exactly as `simulate` records it.
pub fn trace(scn: &Scenario, col: &Collected) -> (Vec<Sample>, bool) {
    let traj = scn.trajectory.build();
    let ppf = scn.controller.fpp_nftsmc.ppf();
    let n = col.cycles() as usize;
    let mut out = Vec::with_capacity(n);
    let mut complete = col.final_state.is_some();
    for k in 0..n {
        let (Some(s), Some(next)) = (col.states[k], col.states.get(k + 1).copied().flatten()) else {
            complete = false;
            continue;
        };
        let tq = col.torques.get(k).copied().flatten();
        let r = traj.eval(s.t_s);
        let body = wheel_to_body(next.prev_applied_wheel_nm);
        out.push(Sample {
            t_s: s.t_s,
            xd_m: [r.pos.x, r.pos.y],
            z: [s.x_m, s.y_m, s.theta_rad, s.u_mps, s.r_radps],
            tau_wheel_nm: next.prev_applied_wheel_nm,
            tau_body_nm: [body.x, body.y],
            sigma: tq.map_or([f64::NAN; 2], |t| t.sigma),
            p_m: ppf.eval(s.t_s).p,
        });
    }
    (out, complete)
}

pub fn build(scn: &Scenario, info: &RunInfo, col: &Collected) -> RunReport {
    let (samples, complete) = trace(scn, col);
    let n = col.cycles() as usize;
    let mut lateness = Latency::new();
    let mut loop_lat = Latency::new();
    let mut compute = Latency::new();
    let mut step = Latency::new();
    let mut run = 0u64;
    let mut longest = 0u64;
    let secs = (n as f64 * info.h_ns as f64 / 1e9).ceil() as usize;
    let mut per_second = vec![0u64; secs.max(1)];
    let mut clamp_events = 0;
    let mut nonfinite = 0;
    for k in 0..n {
        let s = col.states[k];
        let next = col.states.get(k + 1).copied().flatten();
        let tq = col.torques[k];
        if let Some(s) = s {
            if !info.lockstep && s.t_nominal_ns > 0 {
                lateness.record_ns(s.t_wake_ns.saturating_sub(s.t_nominal_ns));
            }
            if let Some(t) = tq {
                loop_lat.record_ns(t.t_send_ns.saturating_sub(s.t_publish_ns));
            }
        }
        if let Some(t) = tq {
            compute.record_ns(t.t_send_ns.saturating_sub(t.t_receive_ns));
            if t.flags & (common::control::flags::CLAMP_X | common::control::flags::CLAMP_Y) != 0 {
                clamp_events += 1;
            }
            if t.flags & (common::control::flags::NONFINITE_INPUT | common::control::flags::NONFINITE_INTERNAL) != 0 {
                nonfinite += 1;
            }
        }
        if let Some(nx) = next {
            step.record_ns(nx.prev_step_ns);
            if nx.flags & state_flags::PREV_MISSED != 0 {
                run += 1;
                longest = longest.max(run);
                let sec = (k as f64 * info.h_ns as f64 / 1e9) as usize;
                if let Some(c) = per_second.get_mut(sec) {
                    *c += 1;
                }
            } else {
                run = 0;
            }
        }
    }
    let last = col.final_state.or(col.last_state).unwrap_or_default();
    let m = metrics::compute(&samples, &scn.controller.fpp_nftsmc.ppf(), clamp_events, last.saturated_total);
    let wall_s = col.last_state_ns.saturating_sub(col.first_state_ns) as f64 / 1e9;
    let (outcome, code) = if info.interrupted {
        ("interrupted", crate::exit::INTERRUPTED)
    } else if info.loss.is_some() {
        ("peer_lost", crate::exit::PEER_LOST)
    } else if col.final_state.is_none() {
        ("incomplete", crate::exit::INTERNAL)
    } else {
        ("passed", crate::exit::OK)
    };
    RunReport {
        control: ControlResult {
            controller: info.controller,
            scenario: scn.name.clone(),
            initial: info.initial,
            metrics: m,
            nonfinite_events: nonfinite,
            final_state: [last.x_m, last.y_m, last.theta_rad, last.u_mps, last.r_radps],
            trace_sha256: complete.then(|| trace_sha256(&samples)),
        },
        run_id: info.run_id.clone(),
        outcome,
        exit_code: code,
        trace_complete: complete,
        samples: samples.len() as u64,
        timing: Timing {
            mode: if info.lockstep { "lockstep" } else { "real-time" },
            cycles: n as u64,
            step_us: info.h_ns as f64 / 1000.0,
            deadline_us: info.deadline_ns as f64 / 1000.0,
            deadline_misses: Misses {
                total: last.misses_total,
                longest_consecutive: longest,
                rejected: last.rejected_total,
                late_discarded: last.late_total,
                per_second,
            },
            wake_lateness_us: lateness.percentiles(),
            loop_latency_us: loop_lat.percentiles(),
            controller_compute_us: compute.percentiles(),
            plant_step_us: step.percentiles(),
            wall_s,
            ticks_per_s: if wall_s > 0.0 { n as f64 / wall_s } else { 0.0 },
        },
        pids: info.pids,
        loss: info.loss.clone(),
        allocations: Allocations {
            plant_loop: info.status_plant.map(|s| s.loop_allocations),
            controller_loop: info.status_controller.map(|s| s.loop_allocations),
        },
        rt_flags: (info.status_plant.map(|s| s.rt_flags), info.status_controller.map(|s| s.rt_flags)),
        child_exit: (info.exit_plant.clone(), info.exit_controller.clone()),
        stale_runs_cleaned: info.stale_runs_cleaned.clone(),
        residue_after_cleanup: info.residue.clone(),
        miss_policy: info.miss_policy,
        versions: Versions { wmr_hil: env!("CARGO_PKG_VERSION"), contract: common::contract::CONTRACT_VERSION },
        scenario_file: info.scenario_file.clone(),
        scenario_resolved: scn.clone(),
    }
}

pub fn write_folder(dir: &Path, scn: &Scenario, rep: &RunReport, col: &Collected, plots: bool) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(rep)?)?;
    let (samples, _) = trace(scn, col);
    crate::simulate::write_csv(&dir.join("trace.csv"), &samples)?;
    if plots && !samples.is_empty() {
        crate::plots::controller_plots(dir, rep.control.controller.name(), &samples)?;
    }
    Ok(())
}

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
    s += &crate::output::table(std::slice::from_ref(&r.control));
    s += &format!("  trace_sha256 {}\n", r.control.trace_sha256.as_deref().unwrap_or("(incomplete trace)"));
    if let Some(l) = &r.loss {
        s +=
            &format!("  LOST {}: {} (detected {:.0} µs after its last state)\n", l.what, l.how, l.detection_latency_us);
    }
    s
}
