//! Present contract violations: the report's `contract_violations` list and its text lines.
//! Formatting happens once, at the end of the run, from the fixed-size log the collector kept.

use crate::collect::Tally;
use contract::check::{Example, ViolationLog};
use serde::Serialize;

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
    /// The first offending message, field by field.
    pub example: String,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Messages {
    pub states: Tally,
    pub torques: Tally,
    pub statuses: Tally,
}

fn example(e: &Example) -> String {
    match e {
        Example::None => String::new(),
        Example::State(s) => format!("{s:?}"),
        Example::Torque(t) => format!("{t:?}"),
        Example::Status(s) => format!("{s:?}"),
        Example::Command(c) => format!("{c:?}"),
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

/// Text lines for the run report (empty when there were none).
pub fn text(list: &[ViolationReport]) -> String {
    let mut s = String::new();
    if list.is_empty() {
        return s;
    }
    s += &format!("  CONTRACT VIOLATIONS ({} classes): the rig was safe-stopped and stopped\n", list.len());
    for v in list {
        let tick = v.first_tick.map_or("-".to_string(), |t| t.to_string());
        s += &format!("    {} ×{} (first at tick {}): {}\n", v.class, v.count, tick, v.rule);
    }
    s
}
