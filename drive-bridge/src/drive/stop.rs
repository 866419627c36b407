//! How the bridge stops the drives, and how it knows they stopped.
//!
//! - **At rest** is judged on [`REST_TICKS`] ticks, not one snapshot: every wheel's mean speed
//!   over that window (from its position) below `at_rest_mps`, and its speed estimate below
//!   twice that (the hysteresis): an encoder's standstill jitter of one count per tick (≈ 0.006
//!   m/s for an 8192-CPR encoder at r = 0.08 m and gear 10) averages out instead of keeping the
//!   axes armed with alternating brake torque.
//! - **Braking is bounded**: from its first tick, a safe-stop brakes at most
//!   `contract::timing::STOP_BRAKE_MAX_NS`; then zero torque and IDLE as at rest (the bound is
//!   said in the log).
//! - **A stop is confirmed on the bus** ([`OdriveDrive::confirm_idle`]): after zero torque +
//!   IDLE, the receive threads keep running until a heartbeat of every axis that arrived after
//!   the request says IDLE; an axis not confirmed within [`RESEND_PERIODS`] heartbeat periods
//!   is asked IDLE again, within [`ESTOP_PERIODS`] sent Estop, and one never confirmed within
//!   [`GIVE_UP_PERIODS`] is named in the [`StopReport`] (the bridge's exit code 8). Only then
//!   are the adapters closed.

use super::OdriveDrive;
use crate::cansimple::{self, axis_state};
use contract::rt::now_ns;

/// Where the drive's stop is: one owner of the answer (it used to be four booleans, one of which,
/// `idle_sent`, meant both "IDLE went out" and "the axes were told to leave closed loop").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// No stop yet: the controller's torques go out.
    Running,
    /// Braking since this tick (the torques queued before it discarded).
    Braking { since_tick: u64 },
    /// At rest (or the braking's bound): zero torque and IDLE being queued, not all in yet.
    Idling,
    /// Zero torque and IDLE queued for every axis.
    IdleQueued,
    /// A drive fault: Estop being queued, not all in yet.
    Estopping,
    /// Estop queued for every axis.
    Estopped,
}

impl Stop {
    /// The axes were told to leave closed loop (IDLE queued, or Estop): a state other than
    /// CLOSED_LOOP_CONTROL, and feedback that stops, are what was asked, not a fault.
    pub fn leaving(self) -> bool {
        matches!(self, Stop::IdleQueued | Stop::Estopping | Stop::Estopped)
    }
}

/// Ticks over which at-rest is judged (20 ms at 1 kHz).
pub const REST_TICKS: usize = 20;
/// Heartbeat periods after the IDLE request before it is sent again to an axis not confirmed.
pub const RESEND_PERIODS: f64 = 1.25;
/// … before Estop is sent to it.
pub const ESTOP_PERIODS: f64 = 2.5;
/// … before it is given up on and named.
pub const GIVE_UP_PERIODS: f64 = 3.75;

/// The positions [rev] of the last [`REST_TICKS`] + 1 ticks of one axis (a ring: no allocation
/// on the tick).
#[derive(Debug, Clone, Copy, Default)]
pub struct RestWindow {
    pos_rev: [f64; REST_TICKS + 1],
    next: usize,
    filled: usize,
}

impl RestWindow {
    pub fn push(&mut self, pos_rev: f64) {
        self.pos_rev[self.next] = pos_rev;
        self.next = (self.next + 1) % self.pos_rev.len();
        self.filled = (self.filled + 1).min(self.pos_rev.len());
    }
    /// The position change over the window [rev], once it is full.
    pub fn travel_rev(&self) -> Option<f64> {
        (self.filled == self.pos_rev.len()).then(|| {
            let newest = self.pos_rev[(self.next + REST_TICKS) % self.pos_rev.len()];
            newest - self.pos_rev[self.next]
        })
    }
}

/// How a shutdown ended on the bus.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StopReport {
    /// Every axis reported IDLE in a heartbeat that came after the request.
    pub confirmed: bool,
    /// From the first IDLE request to the last confirmation (or to giving up) [ms].
    pub waited_ms: f64,
    /// IDLE was asked again of an axis that had not confirmed it.
    pub idle_resent: bool,
    /// Estop was sent to an axis that had not confirmed IDLE.
    pub estop_sent: bool,
    /// The axes never confirmed: (axis index, node, the state of its last heartbeat).
    pub unconfirmed: Vec<(usize, u8, u8)>,
}

impl StopReport {
    /// One line for the bridge's log.
    pub fn words(&self) -> String {
        let how = match (self.idle_resent, self.estop_sent) {
            (false, false) => "",
            (true, false) => ", IDLE asked again",
            (_, true) => ", IDLE asked again and Estop sent",
        };
        if self.confirmed {
            return format!("every axis confirmed IDLE on the bus in {:.0} ms{how}", self.waited_ms);
        }
        let axes: Vec<String> = self
            .unconfirmed
            .iter()
            .map(|(i, node, st)| format!("axis {i} (node {node}) last said {}", axis_state::name(*st)))
            .collect();
        format!("NOT CONFIRMED after {:.0} ms{how}: {}", self.waited_ms, axes.join("; "))
    }
}

impl OdriveDrive {
    /// This tick's rest judgement (called once a tick, after the snapshot).
    pub(super) fn note_rest(&mut self) {
        let mut all = true;
        for i in 0..self.axes.len() {
            let v = self.wheel_speed(&self.axes[i]);
            let a = &mut self.axes[i];
            a.rest.push(f64::from(a.enc.pos_rev));
            let mean_mps = a.rest.travel_rev().map(|d| {
                let t_s = REST_TICKS as f64 * self.h_s;
                self.odo.geo.wheel_mps(d, a.direction) / t_s
            });
            all &= v.abs() < 2.0 * self.at_rest_mps && mean_mps.is_some_and(|m| m.abs() < self.at_rest_mps);
        }
        self.rest_now = all;
    }

    /// Whether the braking that began at tick `since` has reached its bound at tick `k`.
    pub(super) fn brake_bound_reached(&self, since: u64, k: u64) -> bool {
        k.saturating_sub(since) >= self.brake_max_ticks
    }

    /// Zero torque and IDLE for every axis ahead of anything queued, then waits (bounded) for
    /// every axis to say IDLE in a heartbeat that came after the request, asking again and then
    /// sending Estop to an axis that does not. Off the tick path (it sleeps); the receive
    /// threads must still run.
    pub(super) fn confirm_idle(&mut self) -> StopReport {
        self.discard_queued();
        let t0 = now_ns();
        let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
        for a in &self.axes {
            self.buses[a.bus].send_urgent(cansimple::set_input_torque(a.node, 0.0));
            self.buses[a.bus].send_urgent(idle(a.node));
        }
        let period_ns = self.heartbeat_period_ns as f64;
        let at = |periods: f64| t0 + (periods * period_ns) as u64;
        let (resend_at, estop_at, give_up_at) = (at(RESEND_PERIODS), at(ESTOP_PERIODS), at(GIVE_UP_PERIODS));
        let mut report = StopReport::default();
        let mut confirmed_at = vec![None::<u64>; self.axes.len()];
        let mut fed_ns = t0;
        loop {
            let now = now_ns();
            for (i, a) in self.axes.iter().enumerate() {
                let hb = a.shared.heartbeat().unwrap_or_default();
                if confirmed_at[i].is_none() && hb.at_ns > t0 && hb.state == axis_state::IDLE {
                    confirmed_at[i] = Some(hb.at_ns);
                }
            }
            let open: Vec<usize> = (0..self.axes.len()).filter(|i| confirmed_at[*i].is_none()).collect();
            if open.is_empty() || now >= give_up_at {
                report.confirmed = open.is_empty();
                let last = confirmed_at.iter().flatten().max().copied().unwrap_or(now);
                report.waited_ms = (if open.is_empty() { last } else { now }).saturating_sub(t0) as f64 / 1e6;
                report.unconfirmed = open
                    .iter()
                    .map(|&i| {
                        let a = &self.axes[i];
                        (i, a.node, a.shared.heartbeat().unwrap_or_default().state)
                    })
                    .collect();
                return report;
            }
            if now.saturating_sub(fed_ns) >= super::KEEP_ALIVE_NS {
                // an axis still armed holds zero torque, its watchdog fed, until its IDLE takes
                // (not left to trip it: the stop is the host's to confirm)
                fed_ns = now;
                for &i in &open {
                    let a = &self.axes[i];
                    self.buses[a.bus].send_urgent(cansimple::set_input_torque(a.node, 0.0));
                }
            }
            if now >= resend_at && !report.idle_resent {
                report.idle_resent = true;
                for &i in &open {
                    let a = &self.axes[i];
                    self.buses[a.bus].send_urgent(idle(a.node));
                }
            }
            if now >= estop_at && !report.estop_sent {
                report.estop_sent = true;
                for &i in &open {
                    let a = &self.axes[i];
                    self.buses[a.bus].send_urgent(cansimple::estop(a.node));
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}
