//! Present: a run's report as text for a terminal. One presenter, over the report as JSON, for
//! both `supervisor run` (its report serialised) and `supervisor report RUN_DIR` (report.json
//! read back), so the two print the same lines. Nothing measured prints as "–" or "no
//! samples", never as 0.0 µs, "null" or NaN.

use serde_json::Value;

/// A number with `digits` decimals, or "–" when there is none (null, absent, not finite).
fn num(v: &Value, digits: usize) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "–".into(),
    }
}

/// A whole number, or "–".
fn int(v: &Value) -> String {
    v.as_u64().map_or("–".into(), |n| n.to_string())
}

fn text_of(v: &Value) -> &str {
    v.as_str().unwrap_or("–")
}

/// A latency's percentiles [µs], or "no samples".
fn pct(h: &Value) -> String {
    if h["count"].as_u64().unwrap_or(0) == 0 {
        return "no samples".into();
    }
    format!(
        "p50 {}  p90 {}  p99 {}  p99.9 {}  max {}",
        num(&h["p50"], 1),
        num(&h["p90"], 1),
        num(&h["p99"], 1),
        num(&h["p999"], 1),
        num(&h["max"], 1)
    )
}

pub fn text(r: &Value) -> String {
    let mut s = format!(
        "run {} ({}, {}): {} — exit code {}\n",
        text_of(&r["run_id"]),
        text_of(&r["scenario"]),
        text_of(&r["controller"]),
        text_of(&r["outcome"]),
        int(&r["exit_code"])
    );
    if let Some(causes) = r["run_end"]["causes"].as_array().filter(|c| !c.is_empty()) {
        let c: Vec<String> =
            causes.iter().map(|c| format!("{} at t = {} s", text_of(&c["cause"]), num(&c["at_s"], 3))).collect();
        s += &format!("  brought down by {}; ended: {}\n", c.join(", then "), text_of(&r["run_end"]["ending"]));
    }
    s += &timing(&r["timing"]);
    s += &control(r);
    s += &recording(&r["recording"]);
    s += &link(&r["link"]);
    if let Some(t) = r["plant_watchdog_safe_stop_at_s"].as_f64() {
        s += &format!("  SAFE-STOP by the plant's watchdog at t = {t:.3} s (no valid torque for too long)\n");
    }
    s += &violations(&r["contract_violations"]);
    let o = &r["monitor"]["overruns"];
    if o["events"].as_u64().unwrap_or(0) > 0 {
        s += &format!(
            "  MONITOR OVERRUN: the supervisor was held up and lost {} states in {} overruns (the trace is incomplete; not the plant's doing)\n",
            o["states_lost"], o["events"]
        );
    }
    if let Some(n) = r["monitor"]["terminal_lines_dropped"].as_u64().filter(|&n| n > 0) {
        s += &format!("  {n} terminal lines dropped: stderr was not read (a paused terminal?)\n");
    }
    for d in r["drives"].as_array().into_iter().flatten() {
        s += &drive(d);
    }
    if r["drive_fault"].is_object() {
        let d = &r["drive_fault"];
        s += &format!(
            "  DRIVE FAULT at t = {} s: {} (the plant safe-stopped)\n",
            num(&d["at_s"], 3),
            text_of(&d["what"])
        );
    }
    if r["loss"].is_object() {
        let l = &r["loss"];
        s += &format!(
            "  LOST {}: {} (detected {} µs after its last state)\n",
            text_of(&l["what"]),
            text_of(&l["how"]),
            num(&l["detection_latency_us"], 0)
        );
    }
    if r["escalation"].is_object() {
        let e = &r["escalation"];
        s += &format!(
            "  ESCALATED to safe-stop at t = {} s after {} consecutive misses\n",
            num(&e["at_s"], 3),
            int(&e["consecutive_misses"])
        );
    }
    for i in r["injections"].as_array().into_iter().flatten() {
        s += &format!(
            "  inject {} at {} s: {}\n",
            text_of(&i["spec"]["kind"]),
            num(&i["spec"]["at_s"], 3),
            text_of(&i["outcome"])
        );
    }
    s
}

fn timing(t: &Value) -> String {
    let m = &t["deadline_misses"];
    let mut s = format!(
        "  {} mode, {} cycles, step {} µs, deadline {} µs: {} misses (longest run {}, rejected {}, late {})\n",
        text_of(&t["mode"]),
        int(&t["cycles"]),
        num(&t["step_us"], 0),
        num(&t["deadline_us"], 0),
        int(&m["total"]),
        int(&m["longest_consecutive"]),
        int(&m["rejected"]),
        int(&m["late_discarded"])
    );
    if t["mode"] == "real-time" {
        s += &format!("  wake-up lateness µs:   {}\n", pct(&t["wake_lateness_us"]));
    } else {
        s += &format!("  lockstep throughput: {} ticks/s\n", num(&t["ticks_per_s"], 0));
    }
    s += &format!("  loop latency µs:       {}\n", pct(&t["loop_latency_us"]));
    s += &format!("  controller compute µs: {}\n", pct(&t["controller_compute_us"]));
    s += &format!("  plant step µs:         {}\n", pct(&t["plant_step_us"]));
    s
}

fn control(r: &Value) -> String {
    let mut s = format!(
        "  settling 10 mm / 2 mm: {} / {} s, RMS e after 1 s {} m, max e after 3 s {} m, max e/P {}, TV after 1 s {}, peak torque {} N·m, clamps {}, saturations {}\n",
        num(&r["settling_time_s_10mm"], 3),
        num(&r["settling_time_s_2mm"], 3),
        sci(&r["rms_error_m_after_1s"]),
        sci(&r["max_error_m_after_3s"]),
        num(&r["max_error_to_bound_ratio"], 3),
        num(&r["torque_total_variation_after_1s"], 0),
        num(&r["peak_torque_nm"], 2),
        int(&r["clamp_events"]),
        int(&r["saturation_events"])
    );
    s += &format!("  trace_sha256 {}\n", r["trace_sha256"].as_str().unwrap_or("– (incomplete trace)"));
    s
}

fn sci(v: &Value) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => format!("{x:.2e}"),
        _ => "–".into(),
    }
}

fn recording(rec: &Value) -> String {
    if !rec.is_object() {
        return String::new();
    }
    let n: u64 = rec["messages"].as_object().map_or(0, |m| m.values().filter_map(Value::as_u64).sum());
    let mb = rec["bytes"].as_f64().unwrap_or(0.0) / 1e6;
    match rec["error"].as_str() {
        None => format!("  recording {}: {mb:.1} MB, {n} messages, {} dropped\n", text_of(&rec["file"]), int(&rec["dropped"])),
        Some(e) => match rec["stopped_at_s"].as_f64() {
            Some(t) => format!(
                "  RECORDING INCOMPLETE: {e}, {t:.3} s after it started (newest tick written {}); {} records not written after, {mb:.1} MB kept\n",
                rec["last_tick_written"].as_u64().map_or("none".to_string(), |k| k.to_string()),
                int(&rec["records_lost"])
            ),
            None => format!("  recording failed: {e}\n"),
        },
    }
}

fn link(l: &Value) -> String {
    if !l.is_object() {
        return String::new();
    }
    let mode = match l["security"].as_str() {
        Some("mutual_tls") => "mutual TLS + access control".to_string(),
        other => format!("{} (NO authentication, NO encryption)", other.unwrap_or("–").to_uppercase()),
    };
    let peers: Vec<String> = l["peers"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|p| {
            let name = p["certificate"].as_str().unwrap_or("no certificate");
            match p["sha256"].as_str() {
                Some(fp) => format!("{name} (sha256 {}…)", fp.get(..16).unwrap_or(fp)),
                None => name.to_string(),
            }
        })
        .collect();
    let refused: u64 =
        l["samples_refused"].as_object().map_or(0, |m| m.values().filter_map(Value::as_u64).sum::<u64>())
            + l["wrong_direction"].as_u64().unwrap_or(0);
    format!(
        "  link {}: {mode}; peer {}; kept out: {} handshakes refused, {} denied by access control, {} second peers; {refused} samples refused\n",
        text_of(&l["endpoint"]),
        if peers.is_empty() { "none".to_string() } else { peers.join(", ") },
        int(&l["handshakes_refused"]),
        int(&l["access_denied"]),
        int(&l["second_peers_refused"]),
    )
}

fn violations(list: &Value) -> String {
    let Some(list) = list.as_array().filter(|l| !l.is_empty()) else {
        return String::new();
    };
    let mut s = format!("  CONTRACT VIOLATIONS ({} classes): the rig was safe-stopped and stopped\n", list.len());
    for v in list {
        let tick = v["first_tick"].as_u64().map_or("–".to_string(), |t| t.to_string());
        s += &format!(
            "    {} ×{} (first at tick {tick}): {}\n",
            text_of(&v["class"]),
            int(&v["count"]),
            text_of(&v["rule"])
        );
    }
    s
}

fn drive(a: &Value) -> String {
    let mut s =
        format!("  drive axis {} ({}, {} samples):", int(&a["axis"]), text_of(&a["protocol"]), int(&a["samples"]));
    let (c, t) = (&a["torque_estimate_vs_commanded_nm"], &a["torque_estimate_vs_target_nm"]);
    if c.is_object() && t.is_object() {
        s += &format!(
            " torque estimate vs commanded p50 {} / p99 {} N·m, vs target p99 {} N·m;",
            num(&c["p50"], 4),
            num(&c["p99"], 4),
            num(&t["p99"], 4)
        );
    }
    if a["min_bus_voltage_v"].is_number() {
        s += &format!(" bus ≥ {} V;", num(&a["min_bus_voltage_v"], 2));
    }
    if a["max_fet_temp_c"].is_number() {
        s += &format!(" FET ≤ {} °C;", num(&a["max_fet_temp_c"], 1));
    }
    s += &format!(" {} {}", text_of(&a["last_state"]), text_of(&a["last_errors"]));
    if let Some(d) = a["disarm_reason"].as_str() {
        s += &format!(", disarm reason {d}");
    }
    s + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run with no timing samples and no settling: "no samples" and "–", never 0.0 or null.
    #[test]
    fn nothing_measured_prints_as_nothing() {
        let r = serde_json::json!({
            "run_id": "x", "scenario": "u", "controller": "c", "outcome": "plant_lost", "exit_code": 4,
            "timing": {"mode": "real-time", "cycles": 0, "step_us": 1000.0, "deadline_us": 500.0,
                "deadline_misses": {"total": 0, "longest_consecutive": 0, "rejected": 0, "late_discarded": 0},
                "wake_lateness_us": {"count": 0, "p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0},
                "loop_latency_us": {"count": 0}, "controller_compute_us": {"count": 0}, "plant_step_us": {"count": 0}},
            "settling_time_s_10mm": null, "rms_error_m_after_1s": null, "max_error_m_after_3s": f64::NAN,
            "trace_sha256": null,
            "drive_fault": {"at_s": 2.0, "status_detail": 65536, "what": "axis 2: axis error (lowest error bit 9: 0x200)"},
        });
        let t = text(&r);
        assert!(!t.contains("0.0 µs") && !t.contains("null") && !t.contains("NaN"), "{t}");
        assert!(t.contains("wake-up lateness µs:   no samples"), "{t}");
        assert!(t.contains("settling 10 mm / 2 mm: – / – s"), "{t}");
        assert!(t.contains("DRIVE FAULT at t = 2.000 s: axis 2: axis error"), "{t}");
    }
}
