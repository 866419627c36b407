//! Drive telemetry: what a plant-side peer's drives measure (torque target and estimate, bus
//! voltage and current, temperatures, error words), one [`DriveSample`] per axis on the
//! optional service `wmr/drive`, for the record and the report. Nothing in the control loop
//! reads it; a plant that has no drives (plant-proc, the Python plant) never publishes it.
//!
//! A sample is untrusted like every other message: `check::DriveSampleChecker` bounds the axis index,
//! the protocol and the flag bits and checks every present value is finite and physical, before
//! the supervisor uses anything of it.

use crate::payload::{spoken_version, CONTRACT_VERSION};
use iceoryx2::prelude::ZeroCopySend;
use std::mem::{offset_of, size_of};

pub const DRIVE_SAMPLE_TYPE_NAME: &str = "wmr::DriveSample.v1";
const _: () = assert!(crate::payload::version_suffix(DRIVE_SAMPLE_TYPE_NAME) == CONTRACT_VERSION);

/// Axes a sample may name: `axis` is below this.
pub const MAX_AXES: u32 = 16;

/// The drive protocol whose words (`active_errors`, `disarm_reason`, `axis_state`) a sample
/// carries.
pub mod protocol {
    pub const ODRIVE_0_5_6: u32 = 1;
    pub const ODRIVE_0_6: u32 = 2;
    pub fn name(p: u32) -> &'static str {
        match p {
            ODRIVE_0_5_6 => "ODrive CAN Simple 0.5.6",
            ODRIVE_0_6 => "ODrive CAN Simple 0.6",
            _ => "unknown",
        }
    }
}

/// Which values of a sample are present (the others are 0 and mean nothing).
pub mod fields {
    /// `torque_commanded_nm`: what the bridge last sent the axis.
    pub const COMMANDED: u32 = 1 << 0;
    /// `torque_target_nm`, `torque_estimate_nm` (0.6 Get_Torques).
    pub const TORQUES: u32 = 1 << 1;
    /// `bus_voltage_v`, `bus_current_a` (Get_Bus_Voltage_Current).
    pub const BUS: u32 = 1 << 2;
    /// `fet_temp_c`, `motor_temp_c` (0.6 Get_Temperature).
    pub const TEMPERATURE: u32 = 1 << 3;
    /// `disarm_reason` (0.6 Get_Error answered).
    pub const DISARM_REASON: u32 = 1 << 4;
    pub const KNOWN: u32 = COMMANDED | TORQUES | BUS | TEMPERATURE | DISARM_REASON;
}

/// One axis's measurements as the bridge last received them, taken at tick `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct DriveSample {
    /// The tick the sample was taken at.
    pub seq: u64,
    /// When [ns, CLOCK_MONOTONIC].
    pub t_ns: u64,
    /// The axis, as the bridge's config numbers them (< [`MAX_AXES`]).
    pub axis: u32,
    /// [`protocol`].
    pub protocol: u32,
    /// [`fields`] bits.
    pub fields: u32,
    /// Reserved: 0.
    pub _pad: u32,
    /// Motor side [N·m].
    pub torque_commanded_nm: f32,
    pub torque_target_nm: f32,
    pub torque_estimate_nm: f32,
    pub bus_voltage_v: f32,
    pub bus_current_a: f32,
    pub fet_temp_c: f32,
    pub motor_temp_c: f32,
    /// The axis error word of the last heartbeat (0.6: its active errors).
    pub active_errors: u32,
    pub disarm_reason: u32,
    /// The axis state of the last heartbeat.
    pub axis_state: u32,
}

// SAFETY: #[repr(C)], plain numbers only, layout pinned below together with the version.
unsafe impl ZeroCopySend for DriveSample {
    unsafe fn type_name() -> &'static str {
        if spoken_version() == CONTRACT_VERSION {
            DRIVE_SAMPLE_TYPE_NAME
        } else {
            "wmr::DriveSample.v-other"
        }
    }
}

const _: () = assert!(size_of::<DriveSample>() == 72);
const _: () = assert!(offset_of!(DriveSample, axis) == 16);
const _: () = assert!(offset_of!(DriveSample, _pad) == 28);
const _: () = assert!(offset_of!(DriveSample, torque_commanded_nm) == 32);
const _: () = assert!(offset_of!(DriveSample, motor_temp_c) == 56);
const _: () = assert!(offset_of!(DriveSample, axis_state) == 68);

/// Physical bounds of a drive's values: beyond them a value is a lie, not a measurement.
pub mod drive_limits {
    pub const TORQUE_NM: f32 = 1e4;
    pub const BUS_VOLTAGE_V: f32 = 1e4;
    pub const BUS_CURRENT_A: f32 = 1e4;
    /// Above absolute zero, below 10 000 °C.
    pub const TEMP_MIN_C: f32 = -273.15;
    pub const TEMP_MAX_C: f32 = 1e4;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::{DriveSampleChecker, Violation};

    fn good() -> DriveSample {
        DriveSample {
            seq: 10,
            t_ns: 1_000,
            axis: 3,
            protocol: protocol::ODRIVE_0_6,
            fields: fields::KNOWN,
            torque_commanded_nm: 0.5,
            torque_target_nm: 0.5,
            torque_estimate_nm: 0.49,
            bus_voltage_v: 24.0,
            bus_current_a: 1.5,
            fet_temp_c: 40.0,
            motor_temp_c: 35.0,
            ..Default::default()
        }
    }

    #[test]
    fn a_good_sample_passes_and_each_lie_is_named() {
        let c = DriveSampleChecker;
        assert!(c.check(&good(), 2_000).is_empty());
        type Lie = fn(&mut DriveSample);
        let cases: [(Lie, Violation); 7] = [
            (|d| d.axis = MAX_AXES, Violation::DriveSampleBadAxis),
            (|d| d.protocol = 9, Violation::DriveSampleBadAxis),
            (|d| d.fields |= 1 << 20, Violation::DriveSampleUnknownFields),
            (|d| d._pad = 1, Violation::DriveSampleUnknownFields),
            (|d| d.torque_estimate_nm = f32::NAN, Violation::DriveSampleNonFinite),
            (|d| d.bus_voltage_v = -1.0, Violation::DriveSampleAbsurd),
            (|d| d.t_ns = u64::MAX, Violation::DriveSampleTimestampFuture),
        ];
        for (break_it, v) in cases {
            let mut d = good();
            break_it(&mut d);
            let b = c.check(&d, 2_000);
            assert!(b.has(v) && b.iter().count() == 1, "{v:?}: {:?}", b.iter().collect::<Vec<_>>());
        }
        // an absent value is not judged
        let mut d = good();
        d.fields = fields::COMMANDED;
        d.fet_temp_c = f32::NAN;
        assert!(c.check(&d, 2_000).is_empty());
    }
}
