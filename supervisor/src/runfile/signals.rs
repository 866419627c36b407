//! A run folder as the evaluation reads it ([`verdict::Recording`]): report.json (rebuilt from
//! run.mcap when the supervisor died, as `report` does), every numeric field of the rig's own
//! channels in run.mcap as a `/topic.field` signal, and the events (docs/testing.md, "Events").
//! A SIL folder (`supervisor test` writes it from `simulate --out`) has report.json and the
//! trace CSV instead, from which it gives the signals SIL has: `/wmr/state`, `/wmr/tracking` and
//! `/wmr/torque`.
//!
//! Only channels whose schema is byte for byte one this build writes are decoded (the folder is
//! outside input: prost-reflect is never handed a descriptor from a file). What the folder
//! cannot give is said, never left silent: a topic of another build's schema, or of a run.mcap
//! that is missing, is [`Recording::unreadable`] with the reason; a file cut short, or a
//! recording report.json says stopped, is a [`Lost`] span; the evaluation turns either into an
//! error of the criteria that need it.
//!
//! One time base (docs/testing.md, "Time"): the run's clock, seconds from t_0. A per-tick message
//! (state, torque, tracking, timing) is at its tick's time k·h; an event is at the instant it
//! happened on that clock — a supervisor event at its log time, a state's flag at the instant
//! the state was published — so a response and its cause are measured on one clock. Lockstep
//! has no clock: there every event is at the tick of the newest state before it (t = 0 before
//! the first).

use crate::output::mcap_msgs::{DriveMsg, StateMsg, StatusMsg, TimingMsg, TorqueMsg, TrackingMsg};
use crate::runfile::mcap::{check_header, own, Own, RECORD_LENGTH_LIMIT};
use anyhow::{Context, Result};
use contract::state_flags as sf;
use prost_reflect::{DynamicMessage, ReflectMessage, Value as PValue};
use std::collections::BTreeMap;
use std::path::Path;
use verdict::catalogue::ev;
use verdict::{Event, Lost, Mode, Recording, Signal};

/// The name of a SIL folder's trace (one controller per case).
pub fn sil_trace(dir: &Path, controller: &str) -> std::path::PathBuf {
    dir.join(format!("trace-{controller}.csv"))
}

/// Reads `dir` as a run of `mode`.
pub fn read(dir: &Path, mode: Mode) -> Result<Recording> {
    if mode == Mode::Sil {
        return read_sil(dir);
    }
    crate::runfile::recover::ensure_report(dir)?;
    let report = read_json(&dir.join("report.json"))?;
    let (step_s, end_s) = planned(&report);
    let mut rec = Recording::new(mode, report, step_s, end_s);
    let h_ns = (step_s * 1e9).round() as u64;
    let mcap = dir.join("run.mcap");
    if mcap.exists() {
        read_mcap(&mcap, h_ns, mode == Mode::Lockstep, &mut rec)?;
    } else {
        for t in verdict::catalogue::topics(mode) {
            rec.unreadable.insert(t.name.to_string(), format!("{} is missing", mcap.display()));
        }
    }
    stopped(&mut rec);
    injections(&mut rec);
    rec.events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(rec)
}

/// The run's step h and planned end [s] as its report says (its resolved scenario; the cycles
/// run; the SIL runner's `planned`).
fn planned(report: &serde_json::Value) -> (f64, f64) {
    let num = |p: &str| verdict::eval::lookup(report, p).and_then(serde_json::Value::as_f64);
    let step_s = num("planned.step_s")
        .or_else(|| num("timing.step_us").map(|us| us * 1e-6))
        .or_else(|| num("scenario_resolved.sim.step_s"))
        .unwrap_or(1e-3);
    let end_s = num("planned.duration_s")
        .or_else(|| num("scenario_resolved.sim.duration_s"))
        .or_else(|| num("timing.cycles").map(|n| n * step_s))
        .unwrap_or(0.0);
    (step_s, end_s)
}

/// A recording that report.json says stopped (a full disk): what came after its last tick is lost.
fn stopped(rec: &mut Recording) {
    let r = &rec.report["recording"];
    if r["stopped_at_s"].is_null() {
        return;
    }
    let from_s = r["last_tick_written"].as_f64().map_or(0.0, |k| k * rec.step_s);
    let why = format!(
        "the recording stopped (report.json `recording`: {}; {} records lost)",
        r["error"].as_str().unwrap_or("a write failed"),
        r["records_lost"]
    );
    rec.lost.push(Lost { from_s, to_s: rec.end_s.max(from_s), why });
}

fn read_json(p: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", p.display()))
}

/// The scheduled injections of report.json as `injection:N` (N from 1, in the report's order).
fn injections(rec: &mut Recording) {
    let Some(list) = rec.report["injections"].as_array() else { return };
    let at: Vec<f64> = list.iter().filter_map(|i| i["spec"]["at_s"].as_f64()).collect();
    for (i, t) in at.into_iter().enumerate() {
        rec.events.push(Event { name: format!("injection:{}", i + 1), t_s: t });
    }
}

fn read_sil(dir: &Path) -> Result<Recording> {
    let report = read_json(&dir.join("report.json"))?;
    let controller = report["controller"].as_str().unwrap_or("fpp-nftsmc").to_string();
    let samples = crate::runfile::folder::load_trace(&sil_trace(dir, &controller))?;
    let mut signals: BTreeMap<String, Signal> = BTreeMap::new();
    let mut put = |name: &str, t: f64, v: f64| {
        let s = signals.entry(name.to_string()).or_default();
        s.t_s.push(t);
        s.v.push(v);
    };
    for s in &samples {
        let t = s.t_s;
        let [ex, ey] = s.error_m();
        for (f, v) in ["x_m", "y_m", "theta_rad", "u_mps", "r_radps"].iter().zip(s.z) {
            put(&format!("/wmr/state.{f}"), t, v);
        }
        let tracking = [
            ("x_m", s.z[0]),
            ("y_m", s.z[1]),
            ("xd_m", s.xd_m[0]),
            ("yd_m", s.xd_m[1]),
            ("e_x_m", ex),
            ("e_y_m", ey),
            ("e_norm_m", ex.hypot(ey)),
            ("p_m", s.p_m),
            ("minus_p_m", -s.p_m),
            ("e_to_p", ex.abs().max(ey.abs()) / s.p_m),
        ];
        for (f, v) in tracking {
            put(&format!("/wmr/tracking.{f}"), t, v);
        }
        let torque = [
            ("tau_l_nm", s.tau_wheel_nm[0]),
            ("tau_r_nm", s.tau_wheel_nm[1]),
            ("sigma_x", s.sigma[0]),
            ("sigma_y", s.sigma[1]),
        ];
        for (f, v) in torque {
            put(&format!("/wmr/torque.{f}"), t, v);
        }
    }
    let (step_s, end_s) = planned(&report);
    let mut rec = Recording::new(Mode::Sil, report, step_s, end_s);
    rec.topics = verdict::catalogue::topics(Mode::Sil).iter().map(|t| t.name.to_string()).collect();
    rec.signals = signals;
    injections(&mut rec);
    Ok(rec)
}

/// A message's numeric fields as f64 (bools as 0/1; an absent optional field: none).
fn numbers(m: &DynamicMessage) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for fd in m.descriptor().fields() {
        if fd.supports_presence() && !m.has_field(&fd) {
            continue;
        }
        let v = match m.get_field(&fd).as_ref() {
            PValue::F64(x) => *x,
            PValue::F32(x) => f64::from(*x),
            PValue::U64(x) => *x as f64,
            PValue::U32(x) => f64::from(*x),
            PValue::I64(x) => *x as f64,
            PValue::I32(x) => f64::from(*x),
            PValue::Bool(b) => f64::from(u8::from(*b)),
            _ => continue,
        };
        out.push((fd.name().to_string(), v));
    }
    out
}

/// A message without a `t_s` of its own: its topic, fields and log time [ns, wall].
struct Untimed {
    topic: String,
    fields: Vec<(String, f64)>,
    log_ns: u64,
}

/// The run's clock, from the states: (log time, t_s) of each, for lockstep, and the mapping of a
/// log time [ns, wall] to seconds from t_0 (log time = the wall clock of t_publish; t_0 =
/// t_nominal − seq·h on the monotonic clock).
#[derive(Default)]
struct Clock {
    states: Vec<(u64, f64)>,
    /// (wall − monotonic offset, t_0 on the monotonic clock) [ns]
    map: Option<(i128, i128)>,
    lockstep: bool,
}

impl Clock {
    fn state(&mut self, log_ns: u64, t_s: f64, seq: f64, t_nom: f64, t_pub: f64, h_ns: u64) {
        self.states.push((log_ns, t_s));
        if self.map.is_none() && t_nom > 0.0 {
            let offset = i128::from(log_ns) - t_pub as i128;
            self.map = Some((offset, t_nom as i128 - (seq as i128) * i128::from(h_ns)));
        }
    }
    /// A log time on the run's clock; lockstep: the newest state's t_s before it (0 before any).
    fn at(&self, log_ns: u64) -> f64 {
        match self.map.filter(|_| !self.lockstep) {
            Some((offset, t0)) => (i128::from(log_ns) - offset - t0) as f64 / 1e9,
            None => {
                let i = self.states.partition_point(|s| s.0 <= log_ns);
                i.checked_sub(1).map_or(0.0, |i| self.states[i].1)
            }
        }
    }
}

/// Every message of the rig's own channels; events from `/wmr/events` and from the states'
/// flags, on the clock above. A channel of ours whose schema is not this build's is said in
/// `unreadable`; a file cut short is a [`Lost`] span from its last complete state on.
fn read_mcap(path: &Path, h_ns: u64, lockstep: bool, rec: &mut Recording) -> Result<()> {
    check_header(path)?;
    let known: Vec<Own> = vec![
        own::<StateMsg>()?,
        own::<TorqueMsg>()?,
        own::<TimingMsg>()?,
        own::<TrackingMsg>()?,
        own::<StatusMsg>()?,
        own::<DriveMsg>()?,
        own::<foxglove::schemas::Log>()?,
    ];
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let options = mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(RECORD_LENGTH_LIMIT);
    let reader = mcap::io::MessageReader::new_with_options(std::io::BufReader::with_capacity(1 << 20, file), options);
    let (mut untimed, mut logs, mut flag_events) = (Vec::new(), Vec::new(), Vec::new());
    let mut clock = Clock { lockstep, ..Clock::default() };
    let mut flags_seen = 0u32;
    let mut cut: Option<String> = None;
    for m in reader {
        let m = match m {
            Ok(m) => m,
            // a file cut short (its writer killed) is read up to its last complete record
            Err(e) => {
                cut = Some(e.to_string());
                break;
            }
        };
        let topic = m.channel.topic.clone();
        let Some(schema) = m.channel.schema.as_ref() else { continue };
        let Some(k) = known.iter().find(|k| k.name == schema.name && k.data == schema.data.as_ref()) else {
            if verdict::catalogue::topic(rec.mode, &topic).is_some() && !rec.topics.contains(&topic) {
                let why = format!("its channel's schema (`{}`) is not this build's: a folder from another build, read it with that one", schema.name);
                rec.unreadable.insert(topic, why);
            }
            continue;
        };
        let Ok(msg) = DynamicMessage::decode(k.desc.clone(), m.data.as_ref()) else { continue };
        if topic == "/wmr/events" {
            let text =
                msg.get_field_by_name("message").and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default();
            logs.push((m.log_time, text));
            continue;
        }
        rec.topics.insert(topic.clone());
        rec.unreadable.remove(&topic);
        let fields = numbers(&msg);
        let t_s = fields.iter().find(|(n, _)| n == "t_s").map(|f| f.1);
        if topic == "/wmr/state" {
            let get = |n: &str| fields.iter().find(|f| f.0 == n).map_or(0.0, |f| f.1);
            let t = t_s.unwrap_or(0.0);
            clock.state(m.log_time, t, get("seq"), get("t_nominal_ns"), get("t_publish_ns"), h_ns);
            for name in state_events(get("flags") as u32, &mut flags_seen) {
                flag_events.push((m.log_time, t, name));
            }
        }
        match t_s {
            Some(t) => push_all(&mut rec.signals, &topic, &fields, t),
            None => untimed.push(Untimed { topic, fields, log_ns: m.log_time }),
        }
    }
    for u in untimed {
        push_all(&mut rec.signals, &u.topic, &u.fields, clock.at(u.log_ns));
    }
    for (log_ns, t_s, name) in flag_events {
        let t = if lockstep { t_s } else { clock.at(log_ns) };
        rec.events.push(Event { name: name.into(), t_s: t });
    }
    for (log_ns, text) in logs {
        log_events(&text, clock.at(log_ns), &mut rec.events);
    }
    if let Some(why) = cut {
        let from_s = clock.states.last().map_or(0.0, |s| s.1);
        let why = format!("{} is cut short after t = {from_s:.3} s ({why})", path.display());
        rec.lost.push(Lost { from_s, to_s: rec.end_s.max(from_s), why });
    }
    Ok(())
}

fn push_all(signals: &mut BTreeMap<String, Signal>, topic: &str, fields: &[(String, f64)], t: f64) {
    for (f, v) in fields {
        let s = signals.entry(format!("{topic}.{f}")).or_default();
        s.t_s.push(t);
        s.v.push(*v);
    }
}

/// The events a state's flags carry (docs/testing.md; each in the catalogue's
/// `verdict::catalogue::EVENTS`, a test checks).
pub const STATE_EVENTS: [&str; 8] = [
    "miss",
    "plant_safe_stop",
    "plant_stopping",
    "at_rest",
    "drive_fault_flagged",
    "peer_violation_flagged",
    "injected",
    "final",
];

/// The events a state's flags carry (by the catalogue's names): each first occurrence of a
/// flag, and every miss.
fn state_events(flags: u32, seen: &mut u32) -> Vec<&'static str> {
    let mut events = Vec::new();
    if flags & sf::PREV_MISSED != 0 {
        events.push(ev::MISS);
    }
    let named = [
        (sf::SAFE_STOP, ev::PLANT_SAFE_STOP),
        (sf::STOPPING, ev::PLANT_STOPPING),
        (sf::AT_REST, ev::AT_REST),
        (sf::DRIVE_FAULT, ev::DRIVE_FAULT_FLAGGED),
        (sf::PEER_VIOLATION, ev::PEER_VIOLATION_FLAGGED),
        (sf::INJECTED, ev::INJECTED),
        (sf::FINAL, ev::FINAL),
    ];
    for (bit, name) in named {
        // AT_REST counts once the robot was stopped (a robot at rest before it moves is no event)
        let stopping = *seen & (sf::SAFE_STOP | sf::STOPPING) != 0 || flags & (sf::SAFE_STOP | sf::STOPPING) != 0;
        if flags & bit != 0 && *seen & bit == 0 && (bit != sf::AT_REST || stopping) {
            *seen |= bit;
            events.push(name);
        }
    }
    events
}

/// A supervisor event (`kind: detail`) by its kind.
fn log_events(text: &str, t_s: f64, events: &mut Vec<Event>) {
    let kind = text.split_once(": ").map_or(text, |(k, _)| k);
    events.push(Event { name: kind.to_string(), t_s });
}
