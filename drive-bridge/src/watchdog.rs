//! The drives' own watchdog, checked before any axis is armed.
//!
//! The watchdog is what stops a drive when the bridge cannot (SIGKILL, a power cut of the host,
//! a frozen bridge): a drive without one holds its last torque for ever. So the bridge does not
//! assume it: the config states it (`[drive] watchdog_timeout_ms`, the drives'
//! `axis.config.watchdog_timeout`), and on firmware 0.6, where CAN Simple can read endpoints
//! (RxSdo/TxSdo), start-up reads `axis0.config.enable_watchdog` and
//! `axis0.config.watchdog_timeout` of every axis and refuses to arm one without a watchdog, or
//! with a timeout other than the config's.
//!
//! The endpoint ids are the firmware's own and change between releases (ODrive generates them
//! into each release's `flat_endpoints.json`, published with the firmware at
//! docs.odriverobotics.com/releases/firmware): the config names them
//! (`sdo_enable_watchdog_id`, `sdo_watchdog_timeout_id`), taken from that file for the exact
//! firmware the drives run. Without them, and on 0.5.6 (no endpoint access over CAN Simple),
//! the watchdog is the config's word and the start-up line says it is unchecked.
//! `allow_no_watchdog = true` starts a bench drive without one, loudly.

use crate::bus::{AxisShared, Bus};
use crate::cansimple::{self, Firmware};
use crate::config::DriveConfig;
use crate::drive::Axis;
use crate::stamped::split;
use contract::rt::{now_ns, sleep_until_ns};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

/// Why the check did not pass: start-up (which owns the timeout) turns it into its own error.
#[derive(Debug, thiserror::Error)]
pub enum WatchdogError {
    /// One line per axis whose watchdog is not as the config states.
    #[error("{}", .axes.join("; "))]
    Refused { axes: Vec<String> },
    /// SIGINT or SIGTERM while reading.
    #[error("interrupted (SIGINT/SIGTERM)")]
    Interrupted,
}

/// What start-up checks of the watchdog, from the config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spec {
    /// The drives' watchdog timeout the config states [ms] (None: not stated).
    pub timeout_ms: Option<u64>,
    /// Start even without a watchdog, saying so.
    pub allow_none: bool,
    /// The endpoint ids of `enable_watchdog` and `watchdog_timeout` (0.6).
    pub ids: Option<(u16, u16)>,
}

impl Spec {
    pub fn of(d: &DriveConfig) -> Spec {
        Spec {
            timeout_ms: d.watchdog_timeout_ms,
            allow_none: d.allow_no_watchdog,
            ids: d.sdo_enable_watchdog_id.zip(d.sdo_watchdog_timeout_id),
        }
    }
}

/// How close the drive's timeout must be to the config's [ms] (the drive keeps it as an f32 of
/// seconds).
const TOLERANCE_MS: f64 = 0.5;

/// One axis's answers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Read {
    pub enabled: bool,
    pub timeout_s: f32,
}

/// The verdict on one axis's answers: None if it is as the config states, else why not.
pub fn judge(spec: &Spec, r: Read) -> Option<String> {
    if !r.enabled {
        return Some("its watchdog is disabled (axis0.config.enable_watchdog = False)".into());
    }
    let ms = f64::from(r.timeout_s) * 1e3;
    if !(ms.is_finite() && ms > 0.0) {
        return Some(format!("its watchdog timeout is {} s (no watchdog)", r.timeout_s));
    }
    match spec.timeout_ms {
        Some(want) if (ms - want as f64).abs() > TOLERANCE_MS => {
            Some(format!("its watchdog timeout is {ms:.1} ms, the config states watchdog_timeout_ms = {want}"))
        }
        _ => None,
    }
}

/// The value of endpoint `id` an axis answered after `asked_ns`, if it has.
fn answer(a: &AxisShared, id: u16, asked_ns: u64) -> Option<u32> {
    let (v, t) = a.sdo.read()?;
    let (got_id, value) = split(v);
    (t > asked_ns && got_id == u32::from(id)).then_some(value)
}

/// How long an unanswered read waits before it is asked again (as the version's).
const REASK_NS: u64 = 100_000_000;

/// Reads endpoint `id` of every axis (asked again while unanswered) until `until_ns`; None for
/// an axis that never answered (nothing is armed yet).
fn read_all(
    buses: &mut [Bus],
    axes: &[Axis],
    id: u16,
    until_ns: u64,
    stop: &AtomicBool,
) -> Result<Vec<Option<u32>>, WatchdogError> {
    let asked = now_ns();
    let mut last = 0u64;
    loop {
        let got: Vec<Option<u32>> = axes.iter().map(|a| answer(&a.shared, id, asked)).collect();
        if got.iter().all(Option::is_some) || now_ns() > until_ns {
            return Ok(got);
        }
        if now_ns().saturating_sub(last) > REASK_NS {
            for (a, g) in axes.iter().zip(&got) {
                if g.is_none() {
                    buses[a.bus].try_send(cansimple::rx_sdo_read(a.node, id));
                }
            }
            last = now_ns();
        }
        sleep_until_ns(now_ns() + 2_000_000);
        if stop.load(Relaxed) {
            return Err(WatchdogError::Interrupted);
        }
    }
}

/// The start-up check: Ok(the line start-up prints), or the refusal of every axis that is not
/// as the config states (`where_` names an axis).
pub fn check(
    fw: Firmware,
    spec: &Spec,
    buses: &mut [Bus],
    axes: &[Axis],
    where_: impl Fn(usize, &Axis) -> String,
    until_ns: u64,
    stop: &AtomicBool,
) -> Result<String, WatchdogError> {
    let stated = spec.timeout_ms.map_or("not stated".to_string(), |ms| format!("{ms} ms"));
    let ids = match (fw, spec.ids) {
        (Firmware::V0_6, Some(ids)) => ids,
        (Firmware::V0_6, None) => {
            return Ok(format!(
                "the drives' watchdog is unchecked (no sdo_enable_watchdog_id/sdo_watchdog_timeout_id in the config): {stated}, as the config states"
            ))
        }
        (Firmware::V0_5_6, _) => {
            return Ok(format!(
                "the drives' watchdog is unchecked (firmware 0.5.6 reads no endpoints over CAN Simple): {stated}, as the config states"
            ))
        }
    };
    let enabled = read_all(buses, axes, ids.0, until_ns, stop)?;
    let timeout = read_all(buses, axes, ids.1, until_ns, stop)?;
    let mut wrong = Vec::new();
    for (i, a) in axes.iter().enumerate() {
        let verdict = match (enabled[i], timeout[i]) {
            (Some(e), Some(t)) => judge(spec, Read { enabled: e & 0xFF != 0, timeout_s: f32::from_bits(t) }),
            _ => Some(format!(
                "no TxSdo answer for endpoint {} or {} (the ids of another firmware release? take them from the flat_endpoints.json of the drives' firmware)",
                ids.0, ids.1
            )),
        };
        if let Some(why) = verdict {
            wrong.push(format!("{}: {why}", where_(i, a)));
        }
    }
    if wrong.is_empty() {
        return Ok(format!(
            "the drives' watchdog is checked on every axis over RxSdo (endpoints {} and {}): enabled, {stated}",
            ids.0, ids.1
        ));
    }
    if spec.allow_none {
        return Ok(format!(
            "WARNING: allow_no_watchdog = true: arming without the drives' watchdog as stated: {}",
            wrong.join("; ")
        ));
    }
    Err(WatchdogError::Refused { axes: wrong })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(ms: Option<u64>) -> Spec {
        Spec { timeout_ms: ms, allow_none: false, ids: Some((201, 200)) }
    }

    #[test]
    fn a_watchdog_as_stated_passes_and_each_departure_is_named() {
        let on = |s: f32| Read { enabled: true, timeout_s: s };
        assert_eq!(judge(&spec(Some(50)), on(0.05)), None);
        assert_eq!(judge(&spec(None), on(0.2)), None, "enabled, any timeout, when the config states none");
        let off = judge(&spec(Some(50)), Read { enabled: false, timeout_s: 0.05 }).unwrap();
        assert!(off.contains("disabled"), "{off}");
        let other = judge(&spec(Some(50)), on(0.2)).unwrap();
        assert!(other.contains("200.0 ms") && other.contains("watchdog_timeout_ms = 50"), "{other}");
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert!(judge(&spec(Some(50)), on(bad)).unwrap().contains("no watchdog"), "{bad}");
        }
    }
}
