//! Start-up before READY: Clear_Errors, Set_Controller_Mode(TORQUE_CONTROL, PASSTHROUGH) and
//! Set_Axis_State(CLOSED_LOOP_CONTROL) on every axis, then wait until every heartbeat sent after
//! the request shows state 8 and no error, and encoder estimates flow. Otherwise the bridge
//! refuses to start and says which axis, in which state, with which error.

use crate::bus::Bus;
use crate::cansimple::{self, axis_error, axis_state};
use crate::drive::Axis;
use contract::rt::{now_ns, sleep_until_ns};
use std::sync::atomic::Ordering::Relaxed;
use thiserror::Error;

#[derive(Debug, Error)]
#[error("start-up refused after {timeout_ms} ms: {}", .axes.join("; "))]
pub struct StartupRefused {
    pub timeout_ms: u64,
    /// One line per axis that did not reach CLOSED_LOOP_CONTROL without error.
    pub axes: Vec<String>,
}

/// Brings every axis to closed-loop torque control, or says why not.
pub fn start(buses: &mut [Bus], axes: &[Axis], bus_names: &[String], timeout_ms: u64) -> Result<(), StartupRefused> {
    for a in axes {
        let b = &mut buses[a.bus];
        b.send(cansimple::clear_errors(a.node));
        b.send(cansimple::set_controller_mode(
            a.node,
            cansimple::CONTROL_MODE_TORQUE,
            cansimple::INPUT_MODE_PASSTHROUGH,
        ));
        b.send(cansimple::set_input_torque(a.node, 0.0));
        b.send(cansimple::set_axis_state(a.node, u32::from(axis_state::CLOSED_LOOP_CONTROL)));
    }
    let asked = now_ns();
    let until = asked + timeout_ms * 1_000_000;
    loop {
        let pending: Vec<String> = axes
            .iter()
            .enumerate()
            .filter_map(|(i, a)| {
                let (err, state) = a.shared.heartbeat();
                let fresh = a.shared.heartbeat_ns.load(Relaxed) > asked;
                let enc = a.shared.encoder_ns.load(Relaxed) > asked;
                let where_ = format!("axis {i} (bus {}, node {})", bus_names[a.bus], a.node);
                if !fresh {
                    Some(format!("{where_}: no heartbeat"))
                } else if err != 0 || state != axis_state::CLOSED_LOOP_CONTROL {
                    Some(format!(
                        "{where_}: state {} ({state}), error 0x{err:X} {}",
                        axis_state::name(state),
                        axis_error::name(err)
                    ))
                } else if !enc {
                    Some(format!("{where_}: no encoder estimates"))
                } else {
                    None
                }
            })
            .collect();
        if pending.is_empty() {
            return Ok(());
        }
        if now_ns() > until {
            return Err(StartupRefused { timeout_ms, axes: pending });
        }
        // keep the axes' watchdogs fed while waiting
        for a in axes {
            buses[a.bus].try_send(cansimple::set_input_torque(a.node, 0.0));
        }
        sleep_until_ns(now_ns() + 5_000_000);
    }
}
