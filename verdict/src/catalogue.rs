//! What each mode records, in one place: the topics and their fields, the events, the anchors
//! and the report's metric paths. A suite is checked against it when it is loaded (an unknown
//! name is a [`Problem`] with the nearest known one), and the evaluation asks it whether a mode
//! *can* have what a criterion asks — the only reason a criterion is ever skipped. Whether a
//! folder *does* hold it is the recording's business: a topic the mode must have and the folder
//! lacks is an error, never a skip.
//!
//! The supervisor's tests check this table against what it writes: the MCAP messages' fields
//! (`runfile::signals`), the events it emits, the keys of a real report.json.

use crate::metrics::nearest;
use crate::suite::{Criterion, Mode, Problem, Suite, Window};

/// Whether a mode has a topic, and how surely.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// Every run of the mode records it: a folder without it is an error.
    Always,
    /// Only a run with a drive bridge records it (`/wmr/drive`): report.json's `recording`
    /// says whether any were written.
    WithDrive,
}

/// How often a topic has a sample: what "covered" means for a window of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Period {
    /// Every n ticks (a state's, a torque's: 1; the drive samples: `TELEMETRY_EVERY` = 10).
    Ticks(u32),
    /// Every so many seconds, on no tick (the peers' status beats: `HEARTBEAT_PERIOD_NS`).
    Seconds(f64),
}

/// A topic of a mode.
#[derive(Debug, Clone, Copy)]
pub struct Topic {
    pub name: &'static str,
    pub fields: &'static [&'static str],
    /// Fields that are wall-clock figures: meaningless without a clock (lockstep), so skipped there.
    pub clock_fields: &'static [&'static str],
    pub need: Need,
    pub period: Period,
    /// Its last sample is the last tick's, at (N−1)·h (a torque, a tick's timing, every row of
    /// SIL's trace), not the final state's at N·h: a window ending at the run's planned end
    /// ends there for it.
    pub last_tick: bool,
}

impl Topic {
    /// (how far a window's edge may be from a sample, the longest gap inside) [s] for a run of
    /// step `h_s`: a per-tick topic ½h and 2h, a slower one its period and two.
    pub fn coverage_s(&self, h_s: f64) -> (f64, f64) {
        match self.period {
            Period::Ticks(1) => (h_s / 2.0, 2.0 * h_s),
            Period::Ticks(n) => (f64::from(n) * h_s, 2.0 * f64::from(n) * h_s),
            Period::Seconds(p) => (p, 2.0 * p),
        }
    }
}

/// `/wmr/state`'s fields as the rig records them (`StateMsg`).
pub const STATE_FIELDS: &[&str] = &[
    "seq",
    "t_nominal_ns",
    "t_wake_ns",
    "t_publish_ns",
    "t_s",
    "x_m",
    "y_m",
    "xdot_mps",
    "ydot_mps",
    "theta_rad",
    "u_mps",
    "r_radps",
    "skid_vs_mps",
    "skid_dvs_mps2",
    "slip_dul_mps2",
    "slip_dur_mps2",
    "px_n",
    "py_n",
    "md_nm",
    "prev_applied_left_nm",
    "prev_applied_right_nm",
    "prev_step_ns",
    "flags",
    "misses_total",
    "rejected_total",
    "late_total",
    "saturated_total",
    "received_ns",
];
/// `/wmr/torque` (`TorqueMsg`).
pub const TORQUE_FIELDS: &[&str] = &[
    "seq",
    "tau_l_nm",
    "tau_r_nm",
    "t_receive_ns",
    "t_send_ns",
    "sigma_x",
    "sigma_y",
    "flags",
    "controller_id",
    "received_ns",
];
/// `/wmr/tracking` (`TrackingMsg`); SIL has the same fields from its trace.
pub const TRACKING_FIELDS: &[&str] =
    &["seq", "t_s", "x_m", "y_m", "xd_m", "yd_m", "e_x_m", "e_y_m", "e_norm_m", "p_m", "minus_p_m", "e_to_p"];
/// `/wmr/timing` (`TimingMsg`).
pub const TIMING_FIELDS: &[&str] = &[
    "seq",
    "t_s",
    "wake_lateness_us",
    "loop_latency_us",
    "controller_compute_us",
    "plant_step_us",
    "missed",
    "rejected",
    "safe_stop",
    "clamp",
    "nonfinite",
];
const TIMING_CLOCK: &[&str] = &["wake_lateness_us", "loop_latency_us", "controller_compute_us", "plant_step_us"];
/// `/wmr/status/plant` and `/wmr/status/controller` (`StatusMsg`).
pub const STATUS_FIELDS: &[&str] = &[
    "role",
    "phase",
    "pid",
    "contract_version",
    "beat",
    "t_ns",
    "last_seq",
    "loop_allocations",
    "loop_allocations_ipc",
    "rt_flags",
    "detail",
];
/// `/wmr/drive` (`DriveMsg`).
pub const DRIVE_FIELDS: &[&str] = &[
    "seq",
    "t_ns",
    "axis",
    "protocol",
    "fields",
    "torque_commanded_nm",
    "torque_target_nm",
    "torque_estimate_nm",
    "bus_voltage_v",
    "bus_current_a",
    "fet_temp_c",
    "motor_temp_c",
    "active_errors",
    "disarm_reason",
    "axis_state",
    "received_ns",
];

const fn always(name: &'static str, fields: &'static [&'static str]) -> Topic {
    Topic { name, fields, clock_fields: &[], need: Need::Always, period: Period::Ticks(1), last_tick: false }
}

/// A per-tick topic whose last sample is tick N−1's.
const fn per_tick(name: &'static str, fields: &'static [&'static str]) -> Topic {
    Topic { last_tick: true, ..always(name, fields) }
}

/// The peers' status beat (contract::timing::HEARTBEAT_PERIOD_NS; the supervisor's tests
/// check the two agree).
pub const STATUS_PERIOD_S: f64 = 0.1;
/// Drive samples every this many ticks (drive-bridge's `TELEMETRY_EVERY`, checked likewise).
pub const DRIVE_PERIOD_TICKS: u32 = 10;

const fn status(name: &'static str) -> Topic {
    Topic { period: Period::Seconds(STATUS_PERIOD_S), ..always(name, STATUS_FIELDS) }
}

const RIG: [Topic; 7] = [
    always("/wmr/state", STATE_FIELDS),
    per_tick("/wmr/torque", TORQUE_FIELDS),
    always("/wmr/tracking", TRACKING_FIELDS),
    Topic { clock_fields: TIMING_CLOCK, ..per_tick("/wmr/timing", TIMING_FIELDS) },
    status("/wmr/status/plant"),
    status("/wmr/status/controller"),
    Topic { need: Need::WithDrive, period: Period::Ticks(DRIVE_PERIOD_TICKS), ..always("/wmr/drive", DRIVE_FIELDS) },
];

/// What SIL's trace gives (`supervisor/src/runfile/signals.rs`, `read_sil`).
const SIL: [Topic; 3] = [
    per_tick("/wmr/state", &["x_m", "y_m", "theta_rad", "u_mps", "r_radps"]),
    per_tick(
        "/wmr/tracking",
        &["x_m", "y_m", "xd_m", "yd_m", "e_x_m", "e_y_m", "e_norm_m", "p_m", "minus_p_m", "e_to_p"],
    ),
    per_tick("/wmr/torque", &["tau_l_nm", "tau_r_nm", "sigma_x", "sigma_y"]),
];

/// The topics `mode` records.
pub fn topics(mode: Mode) -> &'static [Topic] {
    match mode {
        Mode::Sil => &SIL,
        Mode::Lockstep | Mode::Rt | Mode::Bench => &RIG,
    }
}

/// `mode`'s topic of this name.
pub fn topic(mode: Mode, name: &str) -> Option<&'static Topic> {
    topics(mode).iter().find(|t| t.name == name)
}

/// The names of the events the rig records (docs/testing.md, "Events"): the supervisor, the
/// plant's state flags and the link emit them by these constants, so a criterion and the
/// recording cannot spell one differently.
pub mod ev {
    pub const START: &str = "start";
    pub const STALL: &str = "stall";
    pub const KILL: &str = "kill";
    pub const RESUME: &str = "resume";
    pub const INJECT_SENT: &str = "inject_sent";
    pub const INJECT_APPLIED: &str = "inject_applied";
    pub const INJECT_REFUSED: &str = "inject_refused";
    pub const MISS: &str = "miss";
    pub const DEADLINE: &str = "deadline";
    pub const CONTROLLER_LOST: &str = "controller_lost";
    pub const PLANT_LOST: &str = "plant_lost";
    pub const CONTRACT_VIOLATION: &str = "contract_violation";
    pub const DRIVE_FAULT: &str = "drive_fault";
    pub const INTERRUPTED: &str = "interrupted";
    pub const SAFE_STOP_SENT: &str = "safe_stop_sent";
    pub const STOP_SENT: &str = "stop_sent";
    pub const STOP: &str = "stop";
    pub const PLANT_SAFE_STOP: &str = "plant_safe_stop";
    pub const PLANT_STOPPING: &str = "plant_stopping";
    pub const AT_REST: &str = "at_rest";
    pub const FINAL: &str = "final";
    pub const DRIVE_FAULT_FLAGGED: &str = "drive_fault_flagged";
    pub const PEER_VIOLATION_FLAGGED: &str = "peer_violation_flagged";
    pub const INJECTED: &str = "injected";
    pub const LINK_HANDSHAKE_REFUSED: &str = "link_handshake_refused";
    pub const LINK_ACCESS_DENIED: &str = "link_access_denied";
    pub const LINK_SECOND_PEER_REFUSED: &str = "link_second_peer_refused";
    pub const LINK_PEER_CONNECTED: &str = "link_peer_connected";
    pub const LINK_PEER_DISCONNECTED: &str = "link_peer_disconnected";
    pub const LINK_SAMPLE_REFUSED: &str = "link_sample_refused";
    pub const LINK_EVENT: &str = "link_event";
}

/// Every event a criterion may name; `injection:N` is an anchor of report.json's injections.
pub const EVENTS: &[&str] = &[
    ev::START,
    ev::STALL,
    ev::KILL,
    ev::RESUME,
    ev::INJECT_SENT,
    ev::INJECT_APPLIED,
    ev::INJECT_REFUSED,
    ev::MISS,
    ev::DEADLINE,
    ev::CONTROLLER_LOST,
    ev::PLANT_LOST,
    ev::CONTRACT_VIOLATION,
    ev::DRIVE_FAULT,
    ev::INTERRUPTED,
    ev::SAFE_STOP_SENT,
    ev::STOP_SENT,
    ev::STOP,
    ev::PLANT_SAFE_STOP,
    ev::PLANT_STOPPING,
    ev::AT_REST,
    ev::FINAL,
    ev::DRIVE_FAULT_FLAGGED,
    ev::PEER_VIOLATION_FLAGGED,
    ev::INJECTED,
    ev::LINK_HANDSHAKE_REFUSED,
    ev::LINK_ACCESS_DENIED,
    ev::LINK_SECOND_PEER_REFUSED,
    ev::LINK_PEER_CONNECTED,
    ev::LINK_PEER_DISCONNECTED,
    ev::LINK_SAMPLE_REFUSED,
    ev::LINK_EVENT,
];

/// An event name of a criterion: `name` or `name:K` (K ≥ 1, its K-th from t = 0).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventRef {
    pub name: String,
    /// The K of `name:K`.
    pub nth: Option<usize>,
}

/// Reads `name` / `name:K` / `injection:N`; None: not an event this rig records.
pub fn event_ref(s: &str) -> Result<EventRef, String> {
    let (name, nth) = match s.rsplit_once(':') {
        Some((n, k)) => match k.parse::<usize>() {
            Ok(k) if k >= 1 => (n, Some(k)),
            _ => return Err(format!("`{s}`: K of `name:K` is a whole number ≥ 1")),
        },
        None => (s, None),
    };
    if name == "injection" {
        return match nth {
            Some(_) => Ok(EventRef { name: s.to_string(), nth: None }),
            None => Err("`injection` takes its number: injection:1 is the first of the case's `inject`".into()),
        };
    }
    if !EVENTS.contains(&name) {
        return Err(format!("`{name}` is no event the rig records{}", nearest(name, EVENTS.iter().copied())));
    }
    Ok(EventRef { name: name.to_string(), nth })
}

/// An anchor: `t=SECONDS` (a finite time ≥ 0) or an event reference.
#[derive(Debug, Clone, PartialEq)]
pub enum Anchor {
    At(f64),
    Event(EventRef),
}

pub fn anchor(s: &str) -> Result<Anchor, String> {
    if let Some(t) = s.strip_prefix("t=") {
        return match t.trim().trim_end_matches('s').parse::<f64>() {
            Ok(t) if t.is_finite() && t >= 0.0 => Ok(Anchor::At(t)),
            _ => Err(format!("`{s}`: t=SECONDS takes a time ≥ 0 in seconds (t=2.5)")),
        };
    }
    event_ref(s).map(Anchor::Event)
}

/// Every signal name any mode records (`/topic.field`).
fn all_signals() -> Vec<String> {
    let mut v: Vec<String> = Mode::ALL
        .iter()
        .flat_map(|m| topics(*m))
        .flat_map(|t| t.fields.iter().map(|f| format!("{}.{f}", t.name)))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// Whether some mode records `signal`; the problem's range if none does.
fn known_signal(signal: &str) -> Result<(), String> {
    let all = all_signals();
    if all.iter().any(|s| s == signal) {
        return Ok(());
    }
    let (topic, _) = signal.rsplit_once('.').unwrap_or((signal, ""));
    let topic_known = Mode::ALL.iter().any(|m| topics(*m).iter().any(|t| t.name == topic));
    let what = if topic_known { "a field of that topic" } else { "a topic the rig records" };
    Err(format!("{what}{}", nearest(signal, all.iter().map(String::as_str))))
}

/// The suite's names against the catalogue: signals, events, anchors, metrics; an
/// `injection:N` beyond the case's injections.
pub fn check(suite: &Suite) -> Vec<Problem> {
    let mut bad = Vec::new();
    for (i, case) in suite.cases.iter().enumerate() {
        for (j, e) in case.expect.iter().enumerate() {
            let key = |k: &str| format!("case[{i}].expect[{j}].{k}");
            let anchor_ok = |k: &str, a: &str, bad: &mut Vec<Problem>| match anchor(a) {
                Err(r) => bad.push(Problem::new(key(k), format!("{a:?}"), r)),
                Ok(Anchor::Event(EventRef { name, .. })) if name.starts_with("injection:") => {
                    let n: usize = name["injection:".len()..].parse().unwrap_or(0);
                    if n > case.inject.len() {
                        let range = format!(
                            "injection:1 … injection:{} (the case has {} injections)",
                            case.inject.len(),
                            case.inject.len()
                        );
                        bad.push(Problem::new(key(k), format!("{a:?}"), range));
                    }
                }
                Ok(_) => {}
            };
            match &e.criterion {
                Criterion::Signal { signal, window, .. } => {
                    if let Err(r) = known_signal(signal) {
                        bad.push(Problem::new(key("signal"), format!("{signal:?}"), r));
                    }
                    if let Window::After { after, .. } = window {
                        anchor_ok("window.after", after, &mut bad);
                    }
                }
                Criterion::Event { event, after, .. } => {
                    match event_ref(event) {
                        Err(r) => bad.push(Problem::new(key("event"), format!("{event:?}"), r)),
                        Ok(r) if r.name.starts_with("injection:") => bad.push(Problem::new(
                            key("event"),
                            format!("{event:?}"),
                            "an event (an injection is an anchor, `after`)",
                        )),
                        Ok(_) => {}
                    }
                    anchor_ok("after", after, &mut bad);
                }
                Criterion::Metric { path, .. } => {
                    if let Err(r) = crate::metrics::known(path) {
                        bad.push(Problem::new(key("metric"), format!("{path:?}"), r));
                    }
                }
                Criterion::Outcome { outcome } => {
                    if !OUTCOMES.contains(&outcome.as_str()) {
                        let range =
                            format!("one of {}{}", OUTCOMES.join(", "), nearest(outcome, OUTCOMES.iter().copied()));
                        bad.push(Problem::new(key("outcome"), format!("{outcome:?}"), range));
                    }
                }
            }
        }
    }
    bad
}

/// The outcomes a run's report can have (report.json `outcome`; SIL: passed or failed_nonfinite).
pub const OUTCOMES: &[&str] =
    &["passed", "failed_deadline", "peer_lost", "contract_violation", "drive_fault", "interrupted", "failed_nonfinite"];
