//! The ODrive drive behind the plant endpoint. `read` checks every axis (heartbeat error and
//! state, feedback and heartbeat age, bus errors) and runs the odometry; `write` splits each
//! side's wheel torque over that side's axes, divides by the gear ratio, applies the direction,
//! clamps, and queues one Set_Input_Torque per axis; `safe_stop` brakes to rest within the
//! contract's limit and then sets IDLE, or, on a drive fault, sends Estop at once.
//! No call blocks: frames go through the bus send queues, feedback comes from atomics.
//!
//! Every [`TELEMETRY_EVERY`] ticks, and at once when an axis's Get_Error answer arrives, each
//! axis's measurements go out as a [`DriveSample`] on the contract's `wmr/drive` service: the
//! torque last sent, and on 0.6 the drive's torque target and estimate, bus voltage and current,
//! temperatures and error words. On a fault of an axis, a 0.6 bridge asks it for Get_Error so
//! that the disarm reason reaches the record and the report.

use crate::bus::{AxisShared, Bus, Pair};
use crate::cansimple::{self, axis_state, cmd, names, Firmware};
use crate::config::{BridgeConfig, Side};
use crate::odometry::{Geometry, Odometry};
use contract::check::limits;
use contract::endpoint::{fault_code, fault_kind, invalid, Applied, Drive, DriveFault, Feedback};
use contract::rt::now_ns;
use contract::telemetry::{fields, protocol, DriveSample};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;

/// One axis as the tick sees it.
pub struct Axis {
    pub bus: usize,
    pub node: u8,
    pub side: Side,
    pub direction: f64,
    pub shared: Arc<AxisShared>,
    last_pos_rev: f64,
    /// The motor torque last handed to the bus for this axis [N·m].
    last_sent_nm: f32,
    /// Get_Error was asked of this axis (once per fault).
    error_asked: bool,
    /// When the Get_Error answer last published arrived [ns].
    error_published_ns: u64,
}

/// Drive samples go out every this many ticks (100 Hz at 1 kHz).
pub const TELEMETRY_EVERY: u64 = 10;

pub struct OdriveDrive {
    pub fw: Firmware,
    pub buses: Vec<Bus>,
    pub axes: Vec<Axis>,
    odo: Odometry,
    motor_limit_nm: f64,
    feedback_timeout_ns: u64,
    heartbeat_timeout_ns: u64,
    /// Braking torque per axis, motor side [N·m], and the speed below which it ramps down.
    brake_motor_nm: f64,
    at_rest_mps: f64,
    n_side: [f64; 2],
    bus_errors0: Vec<u64>,
    fault: Option<DriveFault>,
    /// The faulted axis's error word when the fault was latched (before our Estop adds
    /// ESTOP_REQUESTED to it).
    fault_errors: u32,
    estop_sent: bool,
    idle_sent: bool,
    keep_alive_beats: u64,
    telemetry: Option<contract::ipc::Pub<DriveSample>>,
    /// Samples that could not be sent (the service refused a loan or a send).
    pub telemetry_failed: u64,
}

fn side_index(s: Side) -> usize {
    match s {
        Side::Left => 0,
        Side::Right => 1,
    }
}

impl OdriveDrive {
    /// `mass_kg` sizes the braking torque (deceleration × mass over the wheels).
    pub fn new(
        cfg: &BridgeConfig,
        buses: Vec<Bus>,
        axes: Vec<Axis>,
        geo: Geometry,
        t_pose: [f64; 3],
        mass_kg: f64,
    ) -> Self {
        let n_side = [Side::Left, Side::Right].map(|s| axes.iter().filter(|a| a.side == s).count().max(1) as f64);
        let n_axes = axes.len().max(1) as f64;
        let brake_wheel_nm = mass_kg * cfg.drive.brake_decel_mps2 * geo.wheel_radius_m / n_axes;
        let d = &cfg.drive;
        let bus_errors0 = buses.iter().map(|b| b.counters.hard_errors()).collect();
        OdriveDrive {
            fw: cfg.firmware(),
            buses,
            axes,
            odo: Odometry::new(geo, t_pose),
            motor_limit_nm: d.motor_torque_limit_nm,
            feedback_timeout_ns: d.feedback_timeout_ms * 1_000_000,
            heartbeat_timeout_ns: d.heartbeat_timeout_ms.unwrap_or(3 * d.heartbeat_rate_ms) * 1_000_000,
            brake_motor_nm: (brake_wheel_nm / geo.gear_ratio).min(d.motor_torque_limit_nm),
            at_rest_mps: d.at_rest_mps,
            n_side,
            bus_errors0,
            fault: None,
            fault_errors: 0,
            estop_sent: false,
            idle_sent: false,
            keep_alive_beats: 0,
            telemetry: None,
            telemetry_failed: 0,
        }
    }

    /// Publishes drive samples on `p` from now on.
    pub fn with_telemetry(mut self, p: contract::ipc::Pub<DriveSample>) -> Self {
        self.telemetry = Some(p);
        self
    }

    /// Axis `i`'s sample now (no allocation).
    pub fn sample(&self, i: usize, k: u64) -> DriveSample {
        let a = &self.axes[i];
        let sh = &a.shared;
        let (err, state) = sh.heartbeat();
        let mut d = DriveSample {
            seq: k,
            t_ns: now_ns(),
            axis: i as u32,
            protocol: match self.fw {
                Firmware::V0_5_6 => protocol::ODRIVE_0_5_6,
                Firmware::V0_6 => protocol::ODRIVE_0_6,
            },
            fields: fields::COMMANDED,
            torque_commanded_nm: a.last_sent_nm,
            active_errors: err,
            axis_state: u32::from(state),
            ..Default::default()
        };
        // a value the drive sent that is not finite, or not physical, stays out of the sample
        // (and so out of the report): the field is left absent, never passed on
        let ok = |x: f32, lim: f32| x.is_finite() && x.abs() <= lim;
        let mut take = |p: &Pair, f: u32, lim: [f32; 2]| -> Option<(f32, f32)> {
            let (x, y) = p.floats();
            (p.seen() && ok(x, lim[0]) && ok(y, lim[1]) && (f != fields::BUS || x >= 0.0)).then(|| {
                d.fields |= f;
                (x, y)
            })
        };
        use contract::telemetry::drive_limits as l;
        if let Some((t, e)) = take(&sh.torques, fields::TORQUES, [l::TORQUE_NM; 2]) {
            (d.torque_target_nm, d.torque_estimate_nm) = (t, e);
        }
        if let Some((v, c)) = take(&sh.bus, fields::BUS, [l::BUS_VOLTAGE_V, l::BUS_CURRENT_A]) {
            (d.bus_voltage_v, d.bus_current_a) = (v, c);
        }
        if let Some((f, m)) = take(&sh.temperature, fields::TEMPERATURE, [l::TEMP_MAX_C; 2]) {
            if f >= l::TEMP_MIN_C && m >= l::TEMP_MIN_C {
                (d.fet_temp_c, d.motor_temp_c) = (f, m);
            } else {
                d.fields &= !fields::TEMPERATURE;
            }
        }
        if sh.error.seen() {
            d.fields |= fields::DISARM_REASON;
            d.disarm_reason = sh.error.words().1;
        }
        d
    }

    /// Drive samples of tick k: every axis each [`TELEMETRY_EVERY`] ticks, and an axis whose
    /// Get_Error answer is new at once.
    fn publish_telemetry(&mut self, k: u64) {
        if self.telemetry.is_none() {
            return;
        }
        for i in 0..self.axes.len() {
            let err_ns = self.axes[i].shared.error.at_ns.load(Relaxed);
            let fresh_error = err_ns != self.axes[i].error_published_ns;
            if !(k.is_multiple_of(TELEMETRY_EVERY) || fresh_error) {
                continue;
            }
            self.axes[i].error_published_ns = err_ns;
            let d = self.sample(i, k);
            if let Some(p) = &self.telemetry {
                if contract::ipc::send(p, d).is_err() {
                    self.telemetry_failed += 1;
                }
            }
        }
    }

    /// On 0.6, asks a faulted axis for Get_Error (once): the answer names the disarm reason.
    fn ask_why(&mut self, code: u16) {
        let i = usize::from(code >> 10);
        if self.fw != Firmware::V0_6 || i >= self.axes.len() || self.axes[i].error_asked {
            return;
        }
        let (bus, node) = (self.axes[i].bus, self.axes[i].node);
        self.axes[i].error_asked = self.buses[bus].try_send(cansimple::request(node, cmd::GET_ERROR));
    }

    /// One line of the fault for the bridge's log: the axis, its errors by name and, on 0.6,
    /// the disarm reason (off the tick path: it allocates).
    pub fn fault_words(&self) -> Option<String> {
        let f = self.fault?;
        let i = usize::from(f.code >> 10);
        let a = self.axes.get(i)?;
        let state = a.shared.heartbeat().1;
        let disarm = a.shared.error.seen().then(|| a.shared.error.words().1);
        Some(format!(
            "axis {i} (node {}): state {}, {}",
            a.node,
            axis_state::name(state),
            names::describe_fault(self.fw, self.fault_errors, disarm)
        ))
    }

    /// Positions now become the odometry's zero (call right before the run).
    pub fn zero_odometry(&mut self) {
        for a in &mut self.axes {
            a.last_pos_rev = f64::from(a.shared.encoder().0);
        }
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<DriveFault> {
        self.fault
    }

    /// An axis whose encoder estimates are NaN, infinite or absurd: a position or a wheel
    /// speed beyond the contract's physical ranges ([`limits`]). Named by the axis, so the
    /// report says which encoder lied, before odometry could carry the value into a state.
    fn judge_encoder(&self, i: usize, a: &Axis) -> Option<DriveFault> {
        let (pos, vel) = a.shared.encoder();
        let geo = self.odo.geo;
        // a wheel's travel or speed, back at the ground
        let checks = [
            (invalid::ENCODER_POSITION, f64::from(pos), geo.wheel_mps(f64::from(pos), 1.0), limits::POSITION_M),
            (invalid::ENCODER_VELOCITY, f64::from(vel), geo.wheel_mps(f64::from(vel), 1.0), limits::SPEED_MPS),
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

    fn check(&self, now: u64) -> Option<DriveFault> {
        for (i, a) in self.axes.iter().enumerate() {
            if let Some(f) = self.judge_encoder(i, a) {
                return Some(f);
            }
            let (err, state) = a.shared.heartbeat();
            if err != 0 {
                return Some(DriveFault {
                    code: fault_code(i, fault_kind::AXIS_ERROR, err.trailing_zeros()),
                    what: names::lowest_error_name(self.fw, err),
                });
            }
            if state != axis_state::CLOSED_LOOP_CONTROL && !self.idle_sent {
                return Some(DriveFault {
                    code: fault_code(i, fault_kind::AXIS_STATE, u32::from(state)),
                    what: axis_state::name(state),
                });
            }
            if now.saturating_sub(a.shared.encoder_ns.load(Relaxed)) > self.feedback_timeout_ns {
                return Some(DriveFault {
                    code: fault_code(i, fault_kind::FEEDBACK_SILENT, 0),
                    what: "encoder estimates silent",
                });
            }
            if now.saturating_sub(a.shared.heartbeat_ns.load(Relaxed)) > self.heartbeat_timeout_ns {
                return Some(DriveFault {
                    code: fault_code(i, fault_kind::HEARTBEAT_SILENT, 0),
                    what: "heartbeat silent",
                });
            }
        }
        for (i, b) in self.buses.iter().enumerate() {
            if b.counters.hard_errors() > self.bus_errors0[i] {
                // named by the first axis on that bus; the detail is the bus index
                let axis = self.axes.iter().position(|a| a.bus == i).unwrap_or(0);
                return Some(DriveFault { code: fault_code(axis, fault_kind::BUS_ERROR, i as u32), what: "bus error" });
            }
        }
        None
    }

    fn wheel_speed(&self, a: &Axis) -> f64 {
        self.odo.geo.wheel_mps(f64::from(a.shared.encoder().1), a.direction)
    }

    /// Queues one frame per axis without waiting; true if every one was queued.
    fn send_all(&mut self, f: impl Fn(u8) -> cansimple::Frame) -> bool {
        let mut all = true;
        for a in &self.axes {
            all &= self.buses[a.bus].try_send(f(a.node));
        }
        all
    }
}

impl Drive for OdriveDrive {
    fn name(&self) -> &str {
        "ODrive (CAN Simple)"
    }

    fn read(&mut self, k: u64, _t_s: f64) -> Result<Feedback, DriveFault> {
        if self.fault.is_none() {
            self.fault = self.check(now_ns());
            if let Some(a) = self.fault.and_then(|f| self.axes.get(usize::from(f.code >> 10))) {
                self.fault_errors = a.shared.heartbeat().0;
            }
        }
        self.publish_telemetry(k);
        if let Some(f) = self.fault {
            self.ask_why(f.code);
            return Err(f);
        }
        let (mut ds, mut v) = ([0.0f64; 2], [0.0f64; 2]);
        for i in 0..self.axes.len() {
            let (pos, vel) = self.axes[i].shared.encoder();
            let a = &self.axes[i];
            let s = side_index(a.side);
            let dpos = f64::from(pos) - a.last_pos_rev;
            ds[s] += self.odo.geo.wheel_mps(dpos, a.direction) / self.n_side[s];
            v[s] += self.odo.geo.wheel_mps(f64::from(vel), a.direction) / self.n_side[s];
            self.axes[i].last_pos_rev = f64::from(pos);
        }
        let p = self.odo.update(ds[0], ds[1], v[0], v[1]);
        Ok(Feedback {
            x_m: p.x_m,
            y_m: p.y_m,
            xdot_mps: p.xdot_mps,
            ydot_mps: p.ydot_mps,
            theta_rad: p.theta_rad,
            u_mps: p.u_mps,
            r_radps: p.r_radps,
            disturbance: [0.0; 7],
        })
    }

    fn write(&mut self, _k: u64, _t_s: f64, wheel_nm: [f64; 2]) -> Applied {
        let mut applied = Applied::default();
        let gear = self.odo.geo.gear_ratio;
        for a in &mut self.axes {
            let s = side_index(a.side);
            let want = wheel_nm[s] / self.n_side[s] / gear * a.direction;
            let motor = want.clamp(-self.motor_limit_nm, self.motor_limit_nm);
            applied.saturated |= motor != want;
            let sent = motor as f32;
            self.buses[a.bus].try_send(cansimple::set_input_torque(a.node, sent));
            a.last_sent_nm = sent;
            // what the drive was told, back at the wheel
            applied.wheel_nm[s] += f64::from(sent) * gear * a.direction;
        }
        applied
    }

    fn safe_stop(&mut self, _k: u64, _t_s: f64) -> Applied {
        if self.fault.is_some() {
            // a drive fault: no braking we can trust; every axis to Estop (→ IDLE) at once
            // a full queue is one of the faults that get here: Estop is queued again each tick
            // until every axis's frame is in (Estop is idempotent)
            if !self.estop_sent {
                self.idle_sent = true;
                self.estop_sent = self.send_all(cansimple::estop);
            }
            return Applied::default();
        }
        if self.at_rest() {
            if !self.idle_sent {
                // again next tick if any frame found the queue full
                let zero = self.send_all(|n| cansimple::set_input_torque(n, 0.0));
                self.idle_sent = zero & self.send_all(|n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE)));
            }
            return Applied::default();
        }
        // brake: torque against each wheel's motion, ramped down over the last 0.05 m/s
        let mut applied = Applied::default();
        let gear = self.odo.geo.gear_ratio;
        let geo = self.odo.geo;
        for a in &mut self.axes {
            let v = geo.wheel_mps(f64::from(a.shared.encoder().1), a.direction);
            let motor = -(self.brake_motor_nm * (v / 0.05).clamp(-1.0, 1.0)) * a.direction;
            let sent = motor as f32;
            self.buses[a.bus].try_send(cansimple::set_input_torque(a.node, sent));
            a.last_sent_nm = sent;
            applied.wheel_nm[side_index(a.side)] += f64::from(sent) * gear * a.direction;
        }
        applied
    }

    fn at_rest(&self) -> bool {
        self.axes.iter().all(|a| self.wheel_speed(a).abs() < self.at_rest_mps)
    }

    fn keep_alive(&mut self) {
        // feed each axis's watchdog every 10 ms while READY (a beat is every 2 ms)
        self.keep_alive_beats += 1;
        if self.keep_alive_beats % 5 == 1 {
            self.send_all(|n| cansimple::set_input_torque(n, 0.0));
        }
    }

    fn shutdown(&mut self) {
        // on every exit: every axis to IDLE, and the queues flushed before the ports close
        for a in &self.axes {
            self.buses[a.bus].send(cansimple::set_input_torque(a.node, 0.0));
            self.buses[a.bus].send(cansimple::set_axis_state(a.node, u32::from(axis_state::IDLE)));
        }
        for b in &mut self.buses {
            b.close();
        }
    }
}

impl Axis {
    pub fn new(bus: usize, node: u8, side: Side, direction: i8, shared: Arc<AxisShared>) -> Axis {
        Axis {
            bus,
            node,
            side,
            direction: f64::from(direction),
            shared,
            last_pos_rev: 0.0,
            last_sent_nm: 0.0,
            error_asked: false,
            error_published_ns: 0,
        }
    }
}

#[cfg(test)]
#[path = "drive_tests.rs"]
mod tests;
