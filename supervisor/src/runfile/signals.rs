//! A run folder as the evaluation reads it ([`verdict::Recording`]): report.json (rebuilt from
//! run.mcap when the supervisor died, as `report` does), every numeric field of the rig's own
//! channels in run.mcap as a `/topic.field` signal, and the events (docs/testing.md, "Events").
//! A SIL folder (`supervisor test` writes it from `simulate --out`) has report.json and the
//! trace CSV instead, from which it gives the signals SIL has: `/wmr/state`, `/wmr/tracking` and
//! `/wmr/torque`.
//!
//! Only channels whose schema is byte for byte one this build writes are decoded (the folder is
//! outside input: prost-reflect is never handed a descriptor from a file); others are left out.

use crate::output::mcap_msgs::{DriveMsg, StateMsg, StatusMsg, TimingMsg, TorqueMsg, TrackingMsg};
use crate::runfile::mcap::{check_header, own, Own, RECORD_LENGTH_LIMIT};
use anyhow::{Context, Result};
use contract::state_flags as sf;
use prost_reflect::{DynamicMessage, ReflectMessage, Value as PValue};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use verdict::{Event, Mode, Recording, Signal};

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
    let mut rec = Recording { mode, report, signals: BTreeMap::new(), topics: BTreeSet::new(), events: Vec::new() };
    let h_ns = (rec.report["timing"]["step_us"].as_f64().unwrap_or(1000.0) * 1e3).round() as u64;
    let mcap = dir.join("run.mcap");
    if mcap.exists() {
        read_mcap(&mcap, h_ns, mode == Mode::Lockstep, &mut rec)?;
    }
    injections(&mut rec);
    rec.events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    Ok(rec)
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
    let topics = ["/wmr/state", "/wmr/tracking", "/wmr/torque"].map(String::from).into();
    let mut rec = Recording { mode: Mode::Sil, report, signals, topics, events: Vec::new() };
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

/// Every message of the rig's own channels; events from `/wmr/events` and from the states'
/// flags. Times: a message's own `t_s`; otherwise its log time on the run's clock, from the
/// states (log time = the wall clock of t_publish; t_0 = t_nominal − seq·h); in lockstep, which
/// has no clock, the `t_s` of the newest state published before it.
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
    let mut untimed = Vec::new();
    let mut logs = Vec::new();
    // (log time, t_s) of each state, for lockstep; the clock mapping from the first state
    let mut states: Vec<(u64, f64)> = Vec::new();
    // (wall − monotonic offset, t_0 on the monotonic clock) [ns]
    let mut clock: Option<(i128, i128)> = None;
    let mut flags_seen = 0u32;
    for m in reader {
        // a file cut short (its writer killed) is read up to its last complete record
        let Ok(m) = m else { break };
        let topic = m.channel.topic.clone();
        let Some(schema) = m.channel.schema.as_ref() else { continue };
        let Some(k) = known.iter().find(|k| k.name == schema.name && k.data == schema.data.as_ref()) else {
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
        let fields = numbers(&msg);
        let t_s = fields.iter().find(|(n, _)| n == "t_s").map(|f| f.1);
        if topic == "/wmr/state" {
            let get = |n: &str| fields.iter().find(|f| f.0 == n).map_or(0.0, |f| f.1);
            let (seq, t_nom, t_pub, flags) =
                (get("seq"), get("t_nominal_ns"), get("t_publish_ns"), get("flags") as u32);
            let t = t_s.unwrap_or(0.0);
            states.push((m.log_time, t));
            if clock.is_none() && t_nom > 0.0 {
                let offset = i128::from(m.log_time) - t_pub as i128;
                clock = Some((offset, t_nom as i128 - (seq as i128) * i128::from(h_ns)));
            }
            state_events(flags, &mut flags_seen, t, &mut rec.events);
        }
        match t_s {
            Some(t) => push_all(&mut rec.signals, &topic, &fields, t),
            None => untimed.push(Untimed { topic, fields, log_ns: m.log_time }),
        }
    }
    let time_of = |log_ns: u64| -> Option<f64> {
        if lockstep || clock.is_none() {
            let i = states.partition_point(|s| s.0 <= log_ns);
            return i.checked_sub(1).map(|i| states[i].1);
        }
        let (offset, t0) = clock?;
        Some((i128::from(log_ns) - offset - t0) as f64 / 1e9)
    };
    for u in untimed {
        if let Some(t) = time_of(u.log_ns) {
            push_all(&mut rec.signals, &u.topic, &u.fields, t);
        }
    }
    for (log_ns, text) in logs {
        let Some(t) = time_of(log_ns) else { continue };
        log_events(&text, t, &mut rec.events);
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

/// The events a state's flags carry: each first occurrence of a flag, and every miss.
fn state_events(flags: u32, seen: &mut u32, t_s: f64, events: &mut Vec<Event>) {
    if flags & sf::PREV_MISSED != 0 {
        events.push(Event { name: "miss".into(), t_s });
    }
    let named = [
        (sf::SAFE_STOP, "plant_safe_stop"),
        (sf::STOPPING, "plant_stopping"),
        (sf::AT_REST, "at_rest"),
        (sf::DRIVE_FAULT, "drive_fault_flagged"),
        (sf::PEER_VIOLATION, "peer_violation_flagged"),
        (sf::INJECTED, "injected"),
        (sf::FINAL, "final"),
    ];
    for (bit, name) in named {
        // AT_REST counts once the robot was stopped (a robot at rest before it moves is no event)
        let stopping = *seen & (sf::SAFE_STOP | sf::STOPPING) != 0 || flags & (sf::SAFE_STOP | sf::STOPPING) != 0;
        if flags & bit != 0 && *seen & bit == 0 && (bit != sf::AT_REST || stopping) {
            *seen |= bit;
            events.push(Event { name: name.into(), t_s });
        }
    }
}

/// A supervisor event (`kind: detail`) by its kind.
fn log_events(text: &str, t_s: f64, events: &mut Vec<Event>) {
    let kind = text.split_once(": ").map_or(text, |(k, _)| k);
    events.push(Event { name: kind.to_string(), t_s });
}
