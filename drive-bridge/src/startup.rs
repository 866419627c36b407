//! Start-up before READY, in the spirit of ODrive's `ros_odrive` hardware interface:
//!
//! 1. **Get_Version** (a remote request) of every axis, answered within the start-up timeout.
//!    On firmware 0.6 an axis that does not answer, or answers with another firmware line, is
//!    refused, naming the axis and both versions. On 0.5.6 (which does not implement
//!    Get_Version) the bridge still asks, and an answer is a 0.6 drive on a 0.5.6 config:
//!    refused the same way.
//! 2. The drives' watchdog ([`crate::watchdog`]): on 0.6 with the endpoint ids in the config,
//!    `enable_watchdog` and `watchdog_timeout` read of every axis; an axis without the
//!    watchdog the config states is refused before anything is armed.
//! 3. Set_Controller_Mode(TORQUE_CONTROL, PASSTHROUGH), Clear_Errors (0.6: identify 0),
//!    Set_Input_Torque 0 and Set_Axis_State(CLOSED_LOOP_CONTROL) on every axis.
//! 4. Wait until every heartbeat sent after the request shows state 8 and no error, and encoder
//!    estimates flow. Otherwise the bridge refuses to start and says which axis, in which
//!    state, with which errors by name; on 0.6 also the procedure result and the disarm reason
//!    (Get_Error is asked of each refused axis).

use crate::bus::AxisShared;
use crate::bus::Bus;
use crate::cansimple::{self, axis_state, cmd, names, Firmware};
use crate::drive::Axis;
use contract::rt::{now_ns, sleep_until_ns};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use thiserror::Error;

/// Why start-up did not bring every axis to closed loop.
#[derive(Debug, Error)]
pub enum StartupError {
    #[error("start-up refused after {timeout_ms} ms: {}", .axes.join("; "))]
    Refused {
        timeout_ms: u64,
        /// One line per axis that did not reach CLOSED_LOOP_CONTROL without error.
        axes: Vec<String>,
    },
    /// SIGINT or SIGTERM while starting up.
    #[error("interrupted during start-up (SIGINT/SIGTERM)")]
    Interrupted,
}

/// The time a heartbeat, an encoder estimate or an answer last arrived (0: never, or a read
/// torn on every try, which the loops below just ask again).
fn arrived(p: &crate::stamped::Stamped) -> u64 {
    p.at_ns()
}

fn where_(i: usize, a: &Axis, bus_names: &[String]) -> String {
    format!("axis {i} (bus {}, node {})", bus_names.get(a.bus).map_or("?", |s| s.as_str()), a.node)
}

/// Keeps every axis's watchdog fed while waiting, then sleeps 5 ms; a signal ends the wait.
fn feed_and_wait(buses: &mut [Bus], axes: &[Axis], stop: &AtomicBool) -> Result<(), StartupError> {
    for a in axes {
        buses[a.bus].try_send(cansimple::set_input_torque(a.node, 0.0));
    }
    sleep_until_ns(now_ns() + 5_000_000);
    if stop.load(Relaxed) {
        return Err(StartupError::Interrupted);
    }
    Ok(())
}

/// How long an unanswered remote request (Get_Version and Get_Error on 0.6) waits before it
/// is asked again. An answer can be lost on the host's side of the bus (a USB-CAN adapter that
/// overflows, a corrupted line), and a drive answers a request once: asking once would turn one
/// lost frame into a refused start-up. Reads only, so asking again changes nothing on the drive.
const REASK_NS: u64 = 100_000_000;

/// Step 1: every axis's firmware line. On 0.5.6 a silent axis is what is expected, so the wait
/// there is only until the heartbeats come (an answer would have arrived with them).
fn check_versions(
    fw: Firmware,
    buses: &mut [Bus],
    axes: &[Axis],
    bus_names: &[String],
    until_ns: u64,
    stop: &AtomicBool,
) -> Result<(), StartupError> {
    let refused = |axes| StartupError::Refused { timeout_ms: 0, axes };
    let asked = now_ns();
    let mut last_asked = asked;
    for a in axes {
        buses[a.bus].send(cansimple::request(a.node, cmd::GET_VERSION));
    }
    loop {
        let mut wrong = Vec::new();
        let mut waiting = Vec::new();
        let reask = now_ns().saturating_sub(last_asked) > REASK_NS;
        for (i, a) in axes.iter().enumerate() {
            let version = a.shared.version().filter(|&(_, t)| t > asked).map(|(v, _)| v);
            // on 0.5.6 once only: there, ID 0x00 is not Get_Version (it is the NMT id), and the
            // one request is sent only to catch a 0.6 drive on a 0.5.6 config
            if version.is_none() && reask && fw == Firmware::V0_6 {
                buses[a.bus].try_send(cansimple::request(a.node, cmd::GET_VERSION));
            }
            let at = where_(i, a, bus_names);
            match (fw, version) {
                (_, Some(v)) if !fw.matches(v.fw[0], v.fw[1], v.fw[2]) => wrong.push(format!(
                    "{at}: firmware {} answers Get_Version, the config says firmware = \"{}\"",
                    v.fw_label(),
                    fw.label()
                )),
                (Firmware::V0_6, None) => waiting.push(format!(
                    "{at}: no Get_Version answer (firmware 0.5.x, which has no Get_Version? the config says firmware = \"0.6\")"
                )),
                (Firmware::V0_5_6, None) if arrived(&a.shared.heartbeat) <= asked => {
                    waiting.push(format!("{at}: no heartbeat"))
                }
                _ => {}
            }
        }
        if reask {
            last_asked = now_ns();
        }
        if !wrong.is_empty() {
            return Err(refused(wrong));
        }
        if waiting.is_empty() {
            return Ok(());
        }
        if now_ns() > until_ns {
            return Err(refused(waiting));
        }
        feed_and_wait(buses, axes, stop)?;
    }
}

/// What keeps axis `a` from closed loop, if anything.
fn pending(fw: Firmware, i: usize, a: &Axis, bus_names: &[String], asked: u64) -> Option<String> {
    let hb = a.shared.heartbeat().unwrap_or_default();
    let (err, state) = (hb.axis_error, hb.state);
    let fresh = hb.at_ns > asked;
    let enc = arrived(&a.shared.encoder) > asked;
    let at = where_(i, a, bus_names);
    if !fresh {
        return Some(format!("{at}: no heartbeat"));
    }
    if err != 0 || state != axis_state::CLOSED_LOOP_CONTROL {
        let mut s = format!(
            "{at}: state {} ({state}), error 0x{err:X} {}",
            axis_state::name(state),
            names::error_names(fw, err)
        );
        if fw == Firmware::V0_6 {
            s += &format!(", procedure result {}", names::procedure_result(hb.procedure_result));
            if let Some((_, disarm, _)) = AxisShared::words(&a.shared.error).filter(|&(_, _, t)| t > asked) {
                s += &format!(", disarm reason {}", names::error_names(fw, disarm));
            }
        }
        return Some(s);
    }
    (!enc).then(|| format!("{at}: no encoder estimates"))
}

/// Brings every axis to closed-loop torque control, or says why not: the [`Armed`] axes and
/// the watchdog's line. SIGINT/SIGTERM (`stop`) end it at the next 5 ms wait. From its first
/// frame on, every way out that is not `Ok` sets every axis IDLE ([`Armed`]'s Drop).
pub fn start(
    fw: Firmware,
    watchdog: &crate::watchdog::Spec,
    buses: Vec<Bus>,
    axes: Vec<Axis>,
    bus_names: &[String],
    timeout_ms: u64,
    stop: &AtomicBool,
) -> Result<(Armed, String), StartupError> {
    // a SIGINT/SIGTERM while the ports and services opened: nothing is asked, nothing armed
    if stop.load(Relaxed) {
        return Err(StartupError::Interrupted);
    }
    let mut armed = Armed { buses, axes, taken: false };
    let line = bring_up(fw, watchdog, &mut armed.buses, &armed.axes, bus_names, timeout_ms, stop)?;
    Ok((armed, line))
}

fn bring_up(
    fw: Firmware,
    watchdog: &crate::watchdog::Spec,
    buses: &mut [Bus],
    axes: &[Axis],
    bus_names: &[String],
    timeout_ms: u64,
    stop: &AtomicBool,
) -> Result<String, StartupError> {
    let until = now_ns() + timeout_ms * 1_000_000;
    let with_timeout = |e| match e {
        StartupError::Refused { axes, .. } => StartupError::Refused { timeout_ms, axes },
        other => other,
    };
    check_versions(fw, buses, axes, bus_names, until, stop).map_err(with_timeout)?;
    // the watchdog before arming: a drive without one is never armed (unless allowed, loudly)
    let at = |i: usize, a: &Axis| where_(i, a, bus_names);
    let watchdog_line = crate::watchdog::check(fw, watchdog, buses, axes, at, until, stop).map_err(|e| match e {
        crate::watchdog::WatchdogError::Refused { axes } => StartupError::Refused { timeout_ms, axes },
        crate::watchdog::WatchdogError::Interrupted => StartupError::Interrupted,
    })?;
    for a in axes {
        let b = &mut buses[a.bus];
        b.send(cansimple::set_controller_mode(
            a.node,
            cansimple::CONTROL_MODE_TORQUE,
            cansimple::INPUT_MODE_PASSTHROUGH,
        ));
        b.send(cansimple::clear_errors(fw, a.node));
        b.send(cansimple::set_input_torque(a.node, 0.0));
        b.send(cansimple::set_axis_state(a.node, u32::from(axis_state::CLOSED_LOOP_CONTROL)));
    }
    let asked = now_ns();
    // when Get_Error was last asked of each axis (0: not yet)
    let mut error_asked_ns = vec![0u64; axes.len()];
    loop {
        let refused: Vec<String> =
            axes.iter().enumerate().filter_map(|(i, a)| pending(fw, i, a, bus_names, asked)).collect();
        if refused.is_empty() {
            return Ok(watchdog_line);
        }
        if fw == Firmware::V0_6 {
            // an axis that came back in IDLE or with errors: ask why (again while unanswered), so
            // the refusal names the disarm reason
            for (i, a) in axes.iter().enumerate() {
                let hb = a.shared.heartbeat().unwrap_or_default();
                let answered = hb.at_ns > asked;
                let known = AxisShared::words(&a.shared.error).is_some_and(|(_, _, t)| t > asked);
                let due = error_asked_ns[i] == 0 || now_ns().saturating_sub(error_asked_ns[i]) > REASK_NS;
                let armed_fine = hb.axis_error == 0 && hb.state == axis_state::CLOSED_LOOP_CONTROL;
                if answered
                    && !armed_fine
                    && !known
                    && due
                    && buses[a.bus].try_send(cansimple::request(a.node, cmd::GET_ERROR))
                {
                    error_asked_ns[i] = now_ns();
                }
            }
        }
        if now_ns() > until {
            return Err(StartupError::Refused { timeout_ms, axes: refused });
        }
        feed_and_wait(buses, axes, stop)?;
    }
}

/// The axes from start-up's first frame until their owner (the drive) takes them: dropped
/// before that (a refused or interrupted start-up, an error, the probe's end), it sets every axis
/// IDLE. Arming returns it, so no path between arming and the drive can leave an axis armed.
pub struct Armed {
    buses: Vec<Bus>,
    axes: Vec<Axis>,
    taken: bool,
}

impl Armed {
    pub fn buses_mut(&mut self) -> &mut [Bus] {
        &mut self.buses
    }
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }
    /// Both at once (the probe writes to the buses of the axes it reads).
    pub fn parts_mut(&mut self) -> (&mut [Bus], &[Axis]) {
        (&mut self.buses, &self.axes)
    }
    /// Hands the armed axes to their owner, whose Drop disarms them from then on.
    pub fn into_parts(mut self) -> (Vec<Bus>, Vec<Axis>) {
        self.taken = true;
        (std::mem::take(&mut self.buses), std::mem::take(&mut self.axes))
    }
}

impl Drop for Armed {
    fn drop(&mut self) {
        if !self.taken {
            idle_all(&mut self.buses, &self.axes);
        }
    }
}

/// Every axis to IDLE, on the priority lane (a refused or interrupted start-up, before the
/// drive that owns the armed state exists).
pub fn idle_all(buses: &mut [Bus], axes: &[Axis]) {
    for a in axes {
        buses[a.bus].discard_queued();
        buses[a.bus].send_urgent(cansimple::set_input_torque(a.node, 0.0));
        buses[a.bus].send_urgent(cansimple::set_axis_state(a.node, u32::from(axis_state::IDLE)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A signal that came while the ports and services opened ends start-up before its first
    /// frame: nothing is asked of a drive, nothing armed.
    #[test]
    fn a_signal_before_start_up_sends_nothing() {
        let (bus, mut rx) = Bus::detached("left");
        let axes = vec![Axis::new(0, 1, crate::config::Side::Left, 1, Arc::new(AxisShared::default()))];
        let spec = crate::watchdog::Spec { timeout_ms: Some(50), allow_none: false, ids: None };
        let stop = AtomicBool::new(true);
        let r = start(Firmware::V0_6, &spec, vec![bus], axes, &["left".into()], 2000, &stop);
        assert!(matches!(r, Err(StartupError::Interrupted)), "{:?}", r.err());
        assert!(rx.drain().is_empty(), "no frame");
    }

    /// Armed axes dropped before the drive takes them are set IDLE (zero torque, then IDLE, on
    /// the priority lane); taken, they are the drive's to disarm.
    #[test]
    fn armed_axes_dropped_are_set_idle_and_taken_are_not() {
        let axis = || vec![Axis::new(0, 1, crate::config::Side::Left, 1, Arc::new(AxisShared::default()))];
        let (bus, mut rx) = Bus::detached("left");
        drop(Armed { buses: vec![bus], axes: axis(), taken: false });
        let idle = u32::from(axis_state::IDLE);
        assert_eq!(rx.drain(), [cansimple::set_input_torque(1, 0.0), cansimple::set_axis_state(1, idle)]);
        let (bus, mut rx) = Bus::detached("left");
        let (buses, axes) = Armed { buses: vec![bus], axes: axis(), taken: false }.into_parts();
        assert!(rx.drain().is_empty(), "taken: nothing sent");
        drop((buses, axes));
    }
}
