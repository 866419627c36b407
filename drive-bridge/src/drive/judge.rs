//! What the tick judges of the drives each tick, on one snapshot: each axis's encoder values
//! (NaN, infinite, absurd), heartbeat error and state, the silence of its estimates and
//! heartbeat, estimates that arrive but are old (frozen, after a gap, behind a backlog), and
//! each bus's errors and the adapter's refusals. The first fault found is latched by `read`.

use super::{Axis, OdriveDrive, REFUSAL_ALLOWANCE_TICKS, REFUSAL_BUDGET, SLCAN_LINE_BYTES};
use crate::cansimple::{axis_state, names};
use contract::check::limits;
use contract::endpoint::{bus_fault_code, fault_code, fault_kind, invalid, stale, DriveFault};
use std::sync::atomic::Ordering::Relaxed;

impl OdriveDrive {
    /// An axis whose encoder estimates are NaN, infinite or absurd: a position or a wheel
    /// speed beyond the contract's physical ranges ([`limits`]). Named by the axis, so the
    /// report says which encoder lied, before odometry could carry the value into a state.
    fn judge_encoder(&self, i: usize, a: &Axis) -> Option<DriveFault> {
        let (pos, vel) = (f64::from(a.enc.pos_rev), f64::from(a.enc.vel_revps));
        let geo = self.odo.geo;
        // a wheel's travel or speed, back at the ground
        let checks = [
            (invalid::ENCODER_POSITION, pos, geo.wheel_mps(pos, 1.0), limits::POSITION_M),
            (invalid::ENCODER_VELOCITY, vel, geo.wheel_mps(vel, 1.0), limits::SPEED_MPS),
        ];
        checks.iter().find_map(|&(q, raw, at_ground, limit)| {
            let how = invalid::how(raw, f64::MAX).or_else(|| invalid::how(at_ground, limit))?;
            let what = match how {
                invalid::NAN => "encoder estimate NaN",
                invalid::INFINITE => "encoder estimate infinite",
                _ => "encoder estimate out of any physical range",
            };
            Some(DriveFault { code: fault_code(i, fault_kind::FEEDBACK_INVALID, invalid::detail(q, how)), what })
        })
    }

    fn check_axis(&self, i: usize, a: &Axis, now: u64) -> Option<DriveFault> {
        if let Some(f) = self.judge_encoder(i, a) {
            return Some(f);
        }
        let (err, state) = (a.hb.axis_error, a.hb.state);
        if err != 0 {
            return Some(DriveFault {
                code: fault_code(i, fault_kind::AXIS_ERROR, err.trailing_zeros()),
                what: names::lowest_error_name(self.fw, err),
            });
        }
        if state != axis_state::CLOSED_LOOP_CONTROL && !self.stop.leaving() {
            return Some(DriveFault {
                code: fault_code(i, fault_kind::AXIS_STATE, u32::from(state)),
                what: axis_state::name(state),
            });
        }
        if now.saturating_sub(a.enc.at_ns) > self.feedback_timeout_ns {
            return Some(DriveFault {
                code: fault_code(i, fault_kind::FEEDBACK_SILENT, 0),
                what: "encoder estimates silent",
            });
        }
        if now.saturating_sub(a.hb.at_ns) > self.heartbeat_timeout_ns {
            return Some(DriveFault { code: fault_code(i, fault_kind::HEARTBEAT_SILENT, 0), what: "heartbeat silent" });
        }
        None
    }

    /// Estimates that arrive but are old (docs/drive-bridge.md, "Stale feedback"): values that
    /// stand still for [`FROZEN_ESTIMATES`] encoder periods while they say the wheel moves (no
    /// stall of the host explains that: the frames did arrive); against the silence bound, a
    /// gap between two estimates the tick did not see as silence, and frames waiting on the
    /// host side of the bus for longer than the bus takes to carry them. Returns the fault and the age
    /// found [ms]. Takes the receive thread's gap and backlog figures (once per tick).
    fn check_stale(&self, now: u64) -> Option<(DriveFault, f64)> {
        let bound = self.feedback_timeout_ns;
        let fault = |i: usize, why: u32, age_ns: u64| {
            let f = DriveFault { code: fault_code(i, fault_kind::FEEDBACK_STALE, why), what: stale::what(why) };
            (f, age_ns as f64 / 1e6)
        };
        // the axes first: they name the axis whose estimates are old
        let mut found = None;
        for (i, a) in self.axes.iter().enumerate() {
            let gap = a.shared.take_encoder_gap_ns();
            if found.is_some() || self.stop.leaving() {
                continue;
            }
            let still_ns = a.enc.at_ns.saturating_sub(a.enc_changed_ns);
            if now.saturating_sub(a.enc_changed_ns) > self.frozen_bound_ns
                && still_ns > 0
                && self.wheel_speed(a).abs() >= self.at_rest_mps
            {
                found = Some(fault(i, stale::FROZEN, now.saturating_sub(a.enc_changed_ns)));
            } else if gap > bound {
                found = Some(fault(i, stale::GAP, gap));
            }
        }
        for (b, bus) in self.buses.iter().enumerate() {
            let waiting = bus.counters.pending_max_bytes.swap(0, Relaxed);
            let fps = self.rx_frames_per_s.get(b).copied().unwrap_or(0.0);
            // a frame of the drives is one SLCAN line of an 8-byte frame
            let age_ns = if fps > 0.0 { (waiting as f64 / SLCAN_LINE_BYTES / fps * 1e9) as u64 } else { 0 };
            if age_ns > bound && found.is_none() && !self.stop.leaving() {
                // the bus's fault, not one of its axes': every axis on it reads that old
                let f = DriveFault {
                    code: bus_fault_code(fault_kind::BUS_BACKLOG, b),
                    what: "a backlog on the bus older than the feedback timeout",
                };
                found = Some((f, age_ns as f64 / 1e6));
            }
        }
        found
    }

    /// Per tick, each bus: a read or write failure or a full queue, and the adapter's refusals
    /// through the leaky bucket.
    fn check_buses(&mut self) -> Option<DriveFault> {
        for i in 0..self.buses.len() {
            let c = &self.buses[i].counters;
            if c.hard_errors() > self.bus_errors0[i] {
                return Some(DriveFault { code: bus_fault_code(fault_kind::BUS_ERROR, i), what: "bus error" });
            }
            let seen = c.adapter_errors.load(Relaxed);
            let new = seen.saturating_sub(self.refusals_seen[i]);
            self.refusals_seen[i] = seen;
            let b = &mut self.refusal_bucket[i];
            *b = (*b + new * REFUSAL_ALLOWANCE_TICKS).saturating_sub(1);
            if *b > REFUSAL_BUDGET * REFUSAL_ALLOWANCE_TICKS {
                return Some(DriveFault {
                    code: bus_fault_code(fault_kind::ADAPTER_REFUSED, i),
                    what: "the CAN adapter refuses frames (BEL), sustained",
                });
            }
        }
        None
    }

    pub(super) fn check(&mut self, now: u64) -> Option<DriveFault> {
        let axis_fault = self.axes.iter().enumerate().find_map(|(i, a)| self.check_axis(i, a, now));
        // the buses' refusal buckets and the receive threads' figures are kept every tick,
        // whatever an axis says
        let bus_fault = self.check_buses();
        let stale = self.check_stale(now);
        if axis_fault.is_none() && bus_fault.is_none() {
            if let Some((f, ms)) = stale {
                self.stale_ms = ms;
                return Some(f);
            }
        }
        axis_fault.or(bus_fault)
    }
}
