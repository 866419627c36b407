//! What the drives measure, as the contract's [`DriveSample`]s: every [`TELEMETRY_EVERY`]
//! ticks, and at once when an axis's Get_Error answer arrives. A value the drive sent that is
//! not finite, or not physical, stays out of the sample (the field is absent, never passed on).

use super::OdriveDrive;
use crate::bus::{floats, AxisShared};
use crate::cansimple::Firmware;
use crate::stamped::Stamped;
use contract::telemetry::{fields, protocol, DriveSample};

/// Drive samples go out every this many ticks (100 Hz at 1 kHz).
pub const TELEMETRY_EVERY: u64 = 10;

impl OdriveDrive {
    /// Axis `i`'s sample at the tick's time (no allocation).
    pub fn sample(&self, i: usize, k: u64) -> DriveSample {
        let a = &self.axes[i];
        let sh = &a.shared;
        let mut d = DriveSample {
            seq: k,
            t_ns: self.tick_ns,
            axis: i as u32,
            protocol: match self.fw {
                Firmware::V0_5_6 => protocol::ODRIVE_0_5_6,
                Firmware::V0_6 => protocol::ODRIVE_0_6,
            },
            fields: fields::COMMANDED,
            torque_commanded_nm: a.last_sent_nm,
            active_errors: a.hb.axis_error,
            axis_state: u32::from(a.hb.state),
            ..Default::default()
        };
        let ok = |x: f32, lim: f32| x.is_finite() && x.abs() <= lim;
        let mut take = |p: &Stamped, f: u32, lim: [f32; 2]| -> Option<(f32, f32)> {
            let (v, at) = p.read()?;
            let (x, y) = floats(v);
            (at != 0 && ok(x, lim[0]) && ok(y, lim[1]) && (f != fields::BUS || x >= 0.0)).then(|| {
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
        if let Some((_, disarm, _)) = AxisShared::words(&sh.error) {
            d.fields |= fields::DISARM_REASON;
            d.disarm_reason = disarm;
        }
        d
    }

    /// Drive samples of tick k: every axis each [`TELEMETRY_EVERY`] ticks, and an axis whose
    /// Get_Error answer is new at once.
    pub(super) fn publish_telemetry(&mut self, k: u64) {
        if self.telemetry.is_none() {
            return;
        }
        for i in 0..self.axes.len() {
            let err_ns = self.axes[i].shared.error.at_ns();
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
}
