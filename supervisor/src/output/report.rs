//! The run report of `supervisor run`: control metrics and `trace_sha256` under the same keys as
//! `simulate`, timing percentiles, deadline misses, what was lost and when, the pids, and what
//! the processes allocated in their loops. Written as report.json with the trace CSV and plots.

use crate::output::results::ControlResult;
pub use crate::run::collect::Collected;
use crate::run::hist::Percentiles;
use common::control::ControllerKind;
use common::scenario::{MissPolicy, Scenario};
use contract::Status;
use serde::Serialize;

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
    /// From detection to the safe-stop command [µs].
    pub safe_stop_after_detection_us: Option<f64>,
    /// For an injected kill: from the signal to the detection [µs].
    pub detected_after_kill_us: Option<f64>,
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
    /// An outside controller (`--attach-controller`, or the far host's behind the link).
    pub controller_attached: bool,
    pub lockstep: bool,
    pub deadline_ns: u64,
    pub h_ns: u64,
    pub initial: [f64; 3],
    pub miss_policy: MissPolicy,
    pub pids: Pids,
    pub t0_ns: u64,
    pub loss: Option<Loss>,
    pub interrupted: bool,
    pub escalated: Option<Escalation>,
    /// Tick time of the first state flagged DRIVE_FAULT.
    pub drive_fault_at_s: Option<f64>,
    pub faults: Vec<SupervisorFault>,
    pub stale_runs_cleaned: Vec<String>,
    pub residue: Vec<String>,
    pub exit_plant: Option<String>,
    pub exit_controller: Option<String>,
    pub status_plant: Option<Status>,
    pub status_controller: Option<Status>,
    /// The plant's first drive-fault detail seen in the run.
    pub plant_fault_detail: Option<u32>,
    pub rt_supervisor: Option<String>,
    /// Command sends that failed and were retried (STOP, SAFE_STOP, START).
    pub command_send_retries: u64,
    /// What `run.mcap` holds (None if the recording could not start; the reason is on stderr).
    pub recording: Option<crate::output::mcap::RecordingSummary>,
    /// `--remote-controller ENDPOINT`: the controller ran on another host, through wmr-gateway.
    pub remote_controller: Option<String>,
    /// How the run's state machine ended it, and every cause in order (None: it never started).
    pub run_end: Option<crate::run::monitor::machine::RunEnd>,
    /// The link to a remote controller: security, peer, who was kept out.
    pub link: Option<crate::run::link::LinkReport>,
}

/// The run's end as the report shows it.
#[derive(Debug, Clone, Serialize)]
pub struct RunEndReport {
    /// final, final_refused, plant_gone, no_final_after_stop, second_interrupt,
    /// interrupted_connecting.
    pub ending: crate::run::monitor::machine::Ending,
    /// Each cause with its time after t_0 [s] (negative: before START; 0 when it never started).
    pub causes: Vec<CauseAt>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CauseAt {
    pub cause: &'static str,
    pub at_s: f64,
}

impl RunEndReport {
    fn new(e: &crate::run::monitor::machine::RunEnd, t0_ns: u64) -> Self {
        // a run that never started has no t_0: its causes are at 0
        let at = |ns: u64| if t0_ns == 0 { 0.0 } else { (ns as f64 - t0_ns as f64) / 1e9 };
        let causes = e.causes.iter().map(|&(c, ns)| CauseAt { cause: c.name(), at_s: at(ns) }).collect();
        RunEndReport { ending: e.ending, causes }
    }
}

/// A run whose controller was on another host.
#[derive(Debug, Clone, Serialize)]
pub struct RemoteReport {
    /// The Zenoh endpoint the plant-side gateway listened on.
    pub endpoint: String,
    /// Ticks whose torque reached the plant after t_k + D (every one a deadline miss), as a share
    /// of the cycles.
    pub late_share: f64,
    pub clocks: &'static str,
}

/// A drive fault as the report shows it.
#[derive(Debug, Clone, Serialize)]
pub struct DriveFaultReport {
    /// Tick time of the first state flagged DRIVE_FAULT [s].
    pub at_s: f64,
    /// The plant's `Status::detail` (0x1_0000 | the drive's code).
    pub status_detail: u32,
    /// Which axis, and what, in words; with a drive bridge's samples, in the drive's own words
    /// too (its errors by name, and the disarm reason on ODrive 0.6).
    pub what: String,
}

/// The deadline policy's escalation to safe-stop.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Escalation {
    /// Simulation time of the state that completed the run of misses [s].
    pub at_s: f64,
    pub consecutive_misses: u64,
    pub commanded_ns: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Misses {
    pub total: u64,
    /// Ticks spent in safe-stop (no torque taken, so not misses).
    pub safe_stop_ticks: u64,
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
    /// Torques that reached the supervisor after their tick was analysed (more than
    /// `join::JOIN_LAG` states late): counted, left out of the tick's timing (0 in a healthy run).
    pub torques_after_join: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Allocations {
    /// Made by our own code in the tick loop (must be 0).
    pub plant_loop: Option<u64>,
    pub controller_loop: Option<u64>,
    /// Made inside iceoryx2 calls in the tick loop (its loan allocates one Arc per sample sent).
    pub plant_loop_iceoryx2: Option<u64>,
    pub controller_loop_iceoryx2: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    #[serde(flatten)]
    pub control: ControlResult,
    pub run_id: String,
    /// passed, interrupted, contract_violation, peer_lost, failed_deadline, incomplete.
    pub outcome: &'static str,
    pub exit_code: u8,
    /// How the run ended and every cause in the order the supervisor noted it (the first leads
    /// the outcome; a run of misses followed by a lost peer is the loss).
    pub run_end: Option<RunEndReport>,
    pub trace_complete: bool,
    pub samples: u64,
    pub timing: Timing,
    pub pids: Pids,
    pub loss: Option<Loss>,
    /// A drive fault the plant reported (a drive bridge: which axis, what), and when.
    pub drive_fault: Option<DriveFaultReport>,
    /// Per axis, what a drive bridge's drives measured (empty for a plant without drives).
    pub drives: Vec<crate::run::drives::AxisReport>,
    /// Command sends that failed and were retried (0 on a healthy rig).
    pub command_send_retries: u64,
    /// Every class of contract violation a peer committed, with its first tick and an example.
    pub contract_violations: Vec<crate::output::violations::ViolationReport>,
    /// Messages received from the peers, used, and refused for breaking the contract.
    pub messages: crate::output::violations::Messages,
    /// The supervisor's own shortfalls, never a peer's: states its monitor lost while it was
    /// held up (its buffer overflowed: the trace is incomplete, the robot was not affected),
    /// and terminal lines dropped because stderr was not read (a paused terminal).
    pub monitor: MonitorReport,
    /// `run.mcap`: its size, messages per channel and records dropped (0 in a healthy run).
    pub recording: Option<crate::output::mcap::RecordingSummary>,
    /// The controller on another host (`--remote-controller`), and how its timing is measured.
    pub remote_controller: Option<RemoteReport>,
    /// Its link: mutual TLS or plaintext, the peer's certificate, and who was kept out (knocks
    /// never change the outcome).
    pub link: Option<crate::run::link::LinkReport>,
    /// The deadline policy's escalation to safe-stop, if it happened.
    pub escalation: Option<Escalation>,
    /// Tick time at which the plant safe-stopped on its own (its watchdog: no valid torque for
    /// `plant_watchdog_ticks`), when the supervisor had not commanded it; also when a drive
    /// fault followed (the drive failed while the plant braked), which `drive_fault` names.
    pub plant_watchdog_safe_stop_at_s: Option<f64>,
    /// Every scheduled disturbance and fault, then every applied live one (at its tick), with
    /// what the rig did about it.
    pub injections: Vec<InjectionReport>,
    /// Every live injection request (`supervisor inject`): the tick it was sent for, the tick it
    /// hit, or why not. `simulate --injections-from` reproduces the applied ones.
    pub live_injections: Vec<crate::run::live::LiveInjection>,
    /// Live requests refused because the run already had `live::MAX_LIVE`.
    pub live_injections_overflow: u64,
    /// Ticks at the start left out of the latency histograms.
    pub warmup_ticks_discarded: u64,
    pub allocations: Allocations,
    /// Real-time settings the OS accepted, per process (empty without --rt or when refused).
    pub rt_in_effect: RtInEffect,
    /// What each peer stated it runs in its statuses (compared with the supervisor's before
    /// START; `stated: false` from a peer that states nothing: unverified).
    pub peer_settings: serde_json::Value,
    pub child_exit: (Option<String>, Option<String>),
    pub stale_runs_cleaned: Vec<String>,
    pub residue_after_cleanup: Vec<String>,
    pub miss_policy: MissPolicy,
    pub versions: Versions,
    pub scenario_file: String,
    pub scenario_resolved: Scenario,
}

/// One injection of the run and its effect.
#[derive(Debug, Clone, Serialize)]
pub struct InjectionReport {
    pub spec: common::inject::Inject,
    /// Deadline misses on ticks in the injection's window: [at, at + for + 0.1 s); one-shot
    /// faults: the ticks they hit + 0.1 s; steps without a duration: 2 s.
    pub misses_in_window: u64,
    /// Torques the plant rejected in that window (corrupt values).
    pub rejected_in_window: u64,
    /// Peak position error ‖e‖ in that window and its tick time [m, s] (physical injections).
    pub peak_error_m: f64,
    pub peak_error_at_s: f64,
    /// Simulation time at which the plant reported safe-stop, if it did within the window.
    pub safe_stop_at_s: Option<f64>,
    /// Supervisor faults: when the signal was sent and (stall) when the controller was resumed [ns].
    pub applied_ns: Option<u64>,
    pub resumed_ns: Option<u64>,
    /// What the rig did, in words.
    pub outcome: String,
}

fn injection_reports(info: &RunInfo, col: &Collected) -> Vec<InjectionReport> {
    col.analysis
        .windows
        .iter()
        .enumerate()
        .map(|(index, w)| {
            let sup = info.faults.iter().find(|f| f.index == index);
            InjectionReport {
                spec: w.spec,
                misses_in_window: w.misses,
                rejected_in_window: w.rejected,
                peak_error_m: w.peak_error_m,
                peak_error_at_s: w.peak_error_at_s,
                safe_stop_at_s: w.safe_stop_at_s,
                applied_ns: sup.and_then(|f| f.applied_ns),
                resumed_ns: sup.and_then(|f| f.resumed_ns),
                outcome: describe(w.spec.kind, w.misses, w.rejected, w.safe_stop_at_s, info, w.peak_error_m),
            }
        })
        .collect()
}

fn describe(
    kind: common::inject::InjectKind,
    misses: u64,
    rejected: u64,
    safe_stop: Option<f64>,
    info: &RunInfo,
    peak: f64,
) -> String {
    use common::inject::InjectKind::*;
    let stop = safe_stop.map_or("no safe-stop".to_string(), |t| format!("safe-stop engaged at t = {t:.3} s"));
    match kind {
        Force | Slip | Skid | Payload => {
            format!("physical disturbance; peak tracking error {peak:.2e} m in its window")
        }
        Kill => match &info.loss {
            Some(l) => format!(
                "controller lost ({}), detected {:.0} µs after its last torque; {stop}",
                l.how, l.detection_latency_us
            ),
            None => "kill sent but no loss detected".to_string(),
        },
        Stall | Delay | Drop => format!(
            "{misses} deadline misses in the window ({}); {stop}",
            if info.escalated.is_some() { "escalated by the deadline policy" } else { "not escalated" }
        ),
        Corrupt => format!("{rejected} torques rejected by the plant (never integrated), {misses} misses; {stop}"),
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RtInEffect {
    pub requested: bool,
    pub plant: Vec<&'static str>,
    pub controller: Vec<&'static str>,
    pub supervisor_monitor: String,
    /// The profile asked for (priorities, CPUs).
    pub profile: common::scenario::RtConfig,
}

#[derive(Debug, Clone, Serialize)]
pub struct MonitorReport {
    pub overruns: crate::run::overrun::Overruns,
    pub terminal_lines_dropped: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Versions {
    pub wmr_hil: &'static str,
    pub contract: u32,
}

pub fn warmup_ticks(scn: &Scenario, info: &RunInfo) -> usize {
    ((scn.rig.warmup_s * 1e9) / info.h_ns as f64).round() as usize
}

/// The report of a run whose messages `col` collected (after `Collected::finish`).
pub fn build(scn: &Scenario, info: &RunInfo, col: &Collected) -> RunReport {
    let an = &col.analysis;
    let n = an.ticks;
    let warmup_ticks = warmup_ticks(scn, info);
    // safe-stop the supervisor did not command: the plant's watchdog fired. A drive fault
    // safe-stops the plant at its own tick; a safe-stop before it was the watchdog's (e.g. a
    // stall, then a drive that failed while braking), and both are reported
    let plant_safe_stop =
        if info.escalated.is_none() && info.loss.is_none() && !info.interrupted && col.violations.is_empty() {
            an.first_safe_stop_s.filter(|s| an.first_drive_fault_s.is_none_or(|d| *s < d))
        } else {
            None
        };
    let complete = col.final_state.is_some() && an.samples == col.cycles();
    let last = col.final_state.or(col.last_state).unwrap_or_default();
    let m = an.metrics(last.saturated_total);
    let wall_s = col.last_state_ns.saturating_sub(col.first_state_ns) as f64 / 1e9;
    let (outcome, code) = outcome(info, col, plant_safe_stop);
    RunReport {
        control: ControlResult {
            controller: if info.controller_attached {
                format!("attached (controller_id {})", col.controller_id)
            } else {
                info.controller.name().to_string()
            },
            scenario: scn.name.clone(),
            initial: info.initial,
            metrics: m,
            nonfinite_events: an.nonfinite_events,
            final_state: [last.x_m, last.y_m, last.theta_rad, last.u_mps, last.r_radps],
            trace_sha256: complete.then(|| an.trace_sha256()),
        },
        run_id: info.run_id.clone(),
        outcome,
        exit_code: code,
        run_end: info.run_end.as_ref().map(|e| RunEndReport::new(e, info.t0_ns)),
        trace_complete: complete,
        samples: an.samples,
        timing: timing(info, col, &last, wall_s),
        pids: info.pids,
        loss: loss(info),
        drive_fault: drive_fault(info, col),
        drives: col.drives.report(),
        command_send_retries: info.command_send_retries,
        contract_violations: crate::output::violations::reports(&col.violations),
        monitor: MonitorReport { overruns: col.overruns, terminal_lines_dropped: crate::run::printer::dropped() },
        messages: crate::output::violations::Messages {
            states: col.state_tally,
            torques: col.torque_tally,
            statuses: col.status_tally,
            drive_samples: col.drive_tally,
        },
        recording: info.recording.clone(),
        link: info.link.clone(),
        remote_controller: info.remote_controller.clone().map(|endpoint| RemoteReport {
            endpoint,
            late_share: if n > 0 { last.misses_total as f64 / n as f64 } else { 0.0 },
            clocks: "two hosts, two clocks: loop latency is measured on the plant's clock only, from the state's \
                     publish to the torque's arrival at the plant-side wmr-gateway (which restamps the controller's \
                     t_send/t_receive onto this clock, keeping its compute time); controller_compute_us is the \
                     controller's own duration",
        }),
        escalation: info.escalated,
        plant_watchdog_safe_stop_at_s: plant_safe_stop,
        injections: injection_reports(info, col),
        live_injections: col.live.done.clone(),
        live_injections_overflow: col.live.overflow,
        warmup_ticks_discarded: (warmup_ticks as u64).min(n),
        allocations: Allocations {
            plant_loop: info.status_plant.map(|s| s.loop_allocations),
            controller_loop: info.status_controller.map(|s| s.loop_allocations),
            plant_loop_iceoryx2: info.status_plant.map(|s| s.loop_allocations_ipc),
            controller_loop_iceoryx2: info.status_controller.map(|s| s.loop_allocations_ipc),
        },
        peer_settings: serde_json::json!({
            "plant": info.status_plant.map(|s| crate::run::settings::view(&s.settings)),
            "controller": info.status_controller.map(|s| crate::run::settings::view(&s.settings)),
        }),
        rt_in_effect: RtInEffect {
            requested: scn.rig.rt.enabled,
            plant: info.status_plant.map(|s| contract::rt::flag_names(s.rt_flags)).unwrap_or_default(),
            controller: info.status_controller.map(|s| contract::rt::flag_names(s.rt_flags)).unwrap_or_default(),
            supervisor_monitor: info.rt_supervisor.clone().unwrap_or_else(|| "normal".to_string()),
            profile: scn.rig.rt,
        },
        child_exit: (info.exit_plant.clone(), info.exit_controller.clone()),
        stale_runs_cleaned: info.stale_runs_cleaned.clone(),
        residue_after_cleanup: info.residue.clone(),
        miss_policy: info.miss_policy,
        versions: Versions { wmr_hil: env!("CARGO_PKG_VERSION"), contract: contract::CONTRACT_VERSION },
        scenario_file: info.scenario_file.clone(),
        scenario_resolved: scn.clone(),
    }
}

/// The run's outcome and exit code: the cause its state machine noted first leads.
fn outcome(info: &RunInfo, col: &Collected, plant_safe_stop: Option<f64>) -> (&'static str, u8) {
    use crate::run::monitor::machine::Cause;
    // the cause the run's state machine noted first leads; the flags below only decide what
    // it did not see (a violation in the last drain, after the FINAL state)
    let primary = info.run_end.as_ref().and_then(|e| e.primary());
    if info.interrupted {
        ("interrupted", crate::exit::INTERRUPTED)
    } else if let Some(c) = primary {
        match c {
            Cause::ContractViolation => ("contract_violation", crate::exit::CONTRACT_VIOLATION),
            Cause::DriveFault => ("drive_fault", crate::exit::DRIVE_FAULT),
            Cause::ControllerLost | Cause::PlantLost => ("peer_lost", crate::exit::PEER_LOST),
            Cause::Deadline => ("failed_deadline", crate::exit::DEADLINE_FAILED),
            Cause::Interrupted => ("interrupted", crate::exit::INTERRUPTED),
        }
    } else if !col.violations.is_empty() {
        ("contract_violation", crate::exit::CONTRACT_VIOLATION)
    } else if info.drive_fault_at_s.is_some() {
        ("drive_fault", crate::exit::DRIVE_FAULT)
    } else if info.loss.is_some() {
        ("peer_lost", crate::exit::PEER_LOST)
    } else if info.escalated.is_some() || plant_safe_stop.is_some() {
        // the supervisor escalated, or the plant's own watchdog had to stop the robot
        ("failed_deadline", crate::exit::DEADLINE_FAILED)
    } else if col.final_state.is_none() {
        ("incomplete", crate::exit::INTERNAL)
    } else if info.recording.as_ref().is_some_and(|r| r.stopped_at_s.is_some()) {
        // the robot's run passed; only the record of it is short
        ("passed_recording_incomplete", crate::exit::RECORDING_INCOMPLETE)
    } else {
        ("passed", crate::exit::OK)
    }
}

/// The run's timing: misses, the latency histograms' percentiles, the wall time.
fn timing(info: &RunInfo, col: &Collected, last: &contract::payload::State, wall_s: f64) -> Timing {
    let an = &col.analysis;
    let n = an.ticks;
    let [lateness, loop_lat, compute, step] = &an.hists;
    Timing {
        mode: if info.lockstep { "lockstep" } else { "real-time" },
        cycles: n,
        step_us: info.h_ns as f64 / 1000.0,
        deadline_us: info.deadline_ns as f64 / 1000.0,
        deadline_misses: Misses {
            total: last.misses_total,
            safe_stop_ticks: an.safe_stop_ticks,
            longest_consecutive: an.longest_miss_run,
            rejected: last.rejected_total,
            late_discarded: last.late_total,
            per_second: an.per_second(),
        },
        wake_lateness_us: lateness.percentiles(),
        loop_latency_us: loop_lat.percentiles(),
        controller_compute_us: compute.percentiles(),
        plant_step_us: step.percentiles(),
        wall_s,
        ticks_per_s: if wall_s > 0.0 { n as f64 / wall_s } else { 0.0 },
        torques_after_join: col.join.torques_unjoined,
    }
}

/// The drive fault, named: the axis, the kind and, for an error or a state the drive
/// reported, its own words from the drive samples.
fn drive_fault(info: &RunInfo, col: &Collected) -> Option<DriveFaultReport> {
    info.drive_fault_at_s.map(|at_s| {
        let detail = info.plant_fault_detail.unwrap_or_else(|| info.status_plant.map_or(0, |s| s.detail));
        let what = if detail & contract::detail::DRIVE_FAULT_BASE != 0 {
            let code = (detail & 0xFFFF) as u16;
            // the drive's own words belong to an error or a state it reported, not to a
            // silence or a value the bridge judged
            let kind = (code >> 6) & 0xF;
            use contract::endpoint::fault_kind::{AXIS_ERROR, AXIS_STATE};
            let words = [AXIS_ERROR, AXIS_STATE]
                .contains(&kind)
                .then(|| col.drives.fault_words(usize::from(code >> 10)))
                .flatten();
            let base = contract::endpoint::describe_fault(code);
            words.map_or(base.clone(), |w| format!("{base}: {w}"))
        } else {
            "drive fault (the plant's status gave no code)".to_string()
        };
        DriveFaultReport { at_s, status_detail: detail, what }
    })
}

/// The lost peer, with how soon it was seen and stopped for.
fn loss(info: &RunInfo) -> Option<Loss> {
    info.loss.clone().map(|mut l| {
        l.safe_stop_after_detection_us =
            l.safe_stop_commanded_ns.map(|t| t.saturating_sub(l.detected_ns) as f64 / 1000.0);
        l.detected_after_kill_us = info
            .faults
            .iter()
            .filter(|f| f.spec.kind == common::inject::InjectKind::Kill)
            .find_map(|f| f.applied_ns)
            .map(|t| l.detected_ns.saturating_sub(t) as f64 / 1000.0);
        l
    })
}

/// A fault the supervisor itself carries out (stall, kill), and what became of it.
#[derive(Debug, Clone, Copy)]
pub struct SupervisorFault {
    /// Index of the entry in the scenario's `inject` list.
    pub index: usize,
    pub spec: common::inject::Inject,
    pub applied_ns: Option<u64>,
    pub resumed_ns: Option<u64>,
}
