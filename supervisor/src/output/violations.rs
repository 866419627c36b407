//! Present contract violations: the report's `contract_violations` list and its text lines.
//! Formatting happens once, at the end of the run, from the fixed-size log the collector kept.

use crate::run::collect::Tally;
use contract::check::{Example, ViolationLog};
use serde::Serialize;
use serde_json::{json, Value};

/// One class of violation in the report.
#[derive(Debug, Clone, Serialize)]
pub struct ViolationReport {
    /// Stable class name (see docs/contract.md, "Contract violations").
    pub class: &'static str,
    /// The rule broken, in words.
    pub rule: &'static str,
    pub count: u64,
    /// The tick (seq) the first offending message named.
    pub first_tick: Option<u64>,
    /// When the supervisor saw it [ns, CLOCK_MONOTONIC].
    pub first_seen_ns: u64,
    /// The first offending message, field by field (a float that is not finite as the string
    /// "NaN", "inf" or "-inf"; null when the class has no message).
    pub example: serde_json::Value,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Messages {
    pub states: Tally,
    pub torques: Tally,
    pub statuses: Tally,
    /// A drive bridge's `wmr/drive` samples (0 used, 0 refused: the plant has no drives).
    pub drive_samples: Tally,
}

/// A float as JSON: a number, or the string naming what it is (JSON has no NaN).
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else if v.is_nan() {
        json!("NaN")
    } else {
        json!(if v > 0.0 { "inf" } else { "-inf" })
    }
}

fn nums(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|&x| num(x)).collect())
}

fn example(e: &Example) -> Value {
    match e {
        Example::None => Value::Null,
        Example::State(s) => json!({
            "seq": s.seq, "t_nominal_ns": s.t_nominal_ns, "t_wake_ns": s.t_wake_ns, "t_publish_ns": s.t_publish_ns,
            "t_s": num(s.t_s), "x_m": num(s.x_m), "y_m": num(s.y_m), "xdot_mps": num(s.xdot_mps),
            "ydot_mps": num(s.ydot_mps), "theta_rad": num(s.theta_rad), "u_mps": num(s.u_mps), "r_radps": num(s.r_radps),
            "disturbance": nums(&s.disturbance), "prev_applied_wheel_nm": nums(&s.prev_applied_wheel_nm),
            "prev_step_ns": s.prev_step_ns, "flags": s.flags, "_pad": s._pad, "misses_total": s.misses_total,
            "rejected_total": s.rejected_total, "late_total": s.late_total, "saturated_total": s.saturated_total,
        }),
        Example::Torque(t) => json!({
            "seq": t.seq, "tau_l_nm": num(t.tau_l_nm), "tau_r_nm": num(t.tau_r_nm), "t_receive_ns": t.t_receive_ns,
            "t_send_ns": t.t_send_ns, "sigma": nums(&t.sigma), "flags": t.flags, "controller_id": t.controller_id,
        }),
        Example::Status(s) => json!({
            "role": s.role, "phase": s.phase, "pid": s.pid, "contract_version": s.contract_version, "beat": s.beat,
            "t_ns": s.t_ns, "last_seq": s.last_seq, "loop_allocations": s.loop_allocations,
            "loop_allocations_ipc": s.loop_allocations_ipc, "rt_flags": s.rt_flags, "detail": s.detail,
        }),
        Example::Command(c) => json!({
            "seq": c.seq, "kind": c.kind, "_pad": c._pad, "t0_ns": c.t0_ns, "ticks": c.ticks, "args": nums(&c.args),
        }),
        Example::Drive(d) => {
            let f = |v: f32| num(f64::from(v));
            json!({
                "seq": d.seq, "t_ns": d.t_ns, "axis": d.axis, "protocol": d.protocol, "fields": d.fields, "_pad": d._pad,
                "torque_commanded_nm": f(d.torque_commanded_nm), "torque_target_nm": f(d.torque_target_nm),
                "torque_estimate_nm": f(d.torque_estimate_nm), "bus_voltage_v": f(d.bus_voltage_v),
                "bus_current_a": f(d.bus_current_a), "fet_temp_c": f(d.fet_temp_c), "motor_temp_c": f(d.motor_temp_c),
                "active_errors": d.active_errors, "disarm_reason": d.disarm_reason, "axis_state": d.axis_state,
            })
        }
    }
}

pub fn reports(log: &ViolationLog) -> Vec<ViolationReport> {
    log.iter()
        .map(|(v, e)| ViolationReport {
            class: v.name(),
            rule: v.rule(),
            count: e.count,
            first_tick: e.first_tick,
            first_seen_ns: e.first_ns,
            example: example(&e.example),
        })
        .collect()
}
