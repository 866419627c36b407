//! The names each firmware gives its axis states, error bits, disarm reasons and procedure
//! results, as ODrive publishes them (the DBCs' value tables, `odrive/enums.py` of the `odrive`
//! PyPI package). The tests hold every table to the DBC of its firmware.

use crate::Firmware;

pub mod axis_state {
    pub const UNDEFINED: u8 = 0;
    pub const IDLE: u8 = 1;
    pub const CLOSED_LOOP_CONTROL: u8 = 8;
    /// The same numbers on both firmwares (0.6 adds 12–14 and names 5).
    pub fn name(s: u8) -> &'static str {
        match s {
            0 => "UNDEFINED",
            1 => "IDLE",
            2 => "STARTUP_SEQUENCE",
            3 => "FULL_CALIBRATION_SEQUENCE",
            4 => "MOTOR_CALIBRATION",
            5 => "SENSORLESS_CONTROL",
            6 => "ENCODER_INDEX_SEARCH",
            7 => "ENCODER_OFFSET_CALIBRATION",
            8 => "CLOSED_LOOP_CONTROL",
            9 => "LOCKIN_SPIN",
            10 => "ENCODER_DIR_FIND",
            11 => "HOMING",
            12 => "ENCODER_HALL_POLARITY_CALIBRATION",
            13 => "ENCODER_HALL_PHASE_CALIBRATION",
            14 => "ANTICOGGING_CALIBRATION",
            _ => "UNKNOWN",
        }
    }
}

/// Axis error bits of each firmware. On 0.6 the heartbeat's word is the axis's active errors,
/// and a disarm reason uses the same bits.
pub mod axis_error {
    /// 0.5.6 (`AxisError` of the legacy enums).
    pub const NAMES_0_5_6: [(u32, &str); 12] = [
        (0x1, "INVALID_STATE"),
        (0x40, "MOTOR_FAILED"),
        (0x80, "SENSORLESS_ESTIMATOR_FAILED"),
        (0x100, "ENCODER_FAILED"),
        (0x200, "CONTROLLER_FAILED"),
        (0x800, "WATCHDOG_TIMER_EXPIRED"),
        (0x1000, "MIN_ENDSTOP_PRESSED"),
        (0x2000, "MAX_ENDSTOP_PRESSED"),
        (0x4000, "ESTOP_REQUESTED"),
        (0x20000, "HOMING_WITHOUT_ENDSTOP"),
        (0x40000, "OVER_TEMP"),
        (0x80000, "UNKNOWN_POSITION"),
    ];
    /// 0.6 (`ODriveError`).
    pub const NAMES_0_6: [(u32, &str); 22] = [
        (0x1, "INITIALIZING"),
        (0x2, "SYSTEM_LEVEL"),
        (0x4, "TIMING_ERROR"),
        (0x8, "MISSING_ESTIMATE"),
        (0x10, "BAD_CONFIG"),
        (0x20, "DRV_FAULT"),
        (0x40, "MISSING_INPUT"),
        (0x100, "DC_BUS_OVER_VOLTAGE"),
        (0x200, "DC_BUS_UNDER_VOLTAGE"),
        (0x400, "DC_BUS_OVER_CURRENT"),
        (0x800, "DC_BUS_OVER_REGEN_CURRENT"),
        (0x1000, "CURRENT_LIMIT_VIOLATION"),
        (0x2000, "MOTOR_OVER_TEMP"),
        (0x4000, "INVERTER_OVER_TEMP"),
        (0x8000, "VELOCITY_LIMIT_VIOLATION"),
        (0x10000, "POSITION_LIMIT_VIOLATION"),
        (0x100_0000, "WATCHDOG_TIMER_EXPIRED"),
        (0x200_0000, "ESTOP_REQUESTED"),
        (0x400_0000, "SPINOUT_DETECTED"),
        (0x800_0000, "BRAKE_RESISTOR_DISARMED"),
        (0x1000_0000, "THERMISTOR_DISCONNECTED"),
        (0x4000_0000, "CALIBRATION_ERROR"),
    ];
    // the bits the bridge and drive-sim act on
    pub const WATCHDOG_TIMER_EXPIRED_0_5_6: u32 = 0x800;
    pub const ESTOP_REQUESTED_0_5_6: u32 = 0x4000;
    pub const WATCHDOG_TIMER_EXPIRED_0_6: u32 = 0x100_0000;
    pub const ESTOP_REQUESTED_0_6: u32 = 0x200_0000;
    pub const DC_BUS_UNDER_VOLTAGE_0_6: u32 = 0x200;
    pub const INVERTER_OVER_TEMP_0_6: u32 = 0x4000;
}

fn table(fw: Firmware) -> &'static [(u32, &'static str)] {
    match fw {
        Firmware::V0_5_6 => &axis_error::NAMES_0_5_6,
        Firmware::V0_6 => &axis_error::NAMES_0_6,
    }
}

/// The bit the watchdog sets, and the one Estop sets, on `fw`.
pub fn watchdog_bit(fw: Firmware) -> u32 {
    match fw {
        Firmware::V0_5_6 => axis_error::WATCHDOG_TIMER_EXPIRED_0_5_6,
        Firmware::V0_6 => axis_error::WATCHDOG_TIMER_EXPIRED_0_6,
    }
}
pub fn estop_bit(fw: Firmware) -> u32 {
    match fw {
        Firmware::V0_5_6 => axis_error::ESTOP_REQUESTED_0_5_6,
        Firmware::V0_6 => axis_error::ESTOP_REQUESTED_0_6,
    }
}

/// The name of the lowest set bit (allocation-free, for the tick path); "NONE" for 0 and
/// "UNKNOWN" for a bit the firmware does not define.
pub fn lowest_error_name(fw: Firmware, word: u32) -> &'static str {
    if word == 0 {
        return "NONE";
    }
    let low = word & word.wrapping_neg();
    table(fw).iter().find(|(b, _)| *b == low).map_or("UNKNOWN", |(_, n)| n)
}

/// Every set bit by name, lowest first, joined by `|` ("NONE" for 0; an undefined bit as its
/// hex value). Off the tick path: it allocates.
pub fn error_names(fw: Firmware, word: u32) -> String {
    if word == 0 {
        return "NONE".into();
    }
    (0..32)
        .map(|i| 1u32 << i)
        .filter(|b| word & b != 0)
        .map(|b| table(fw).iter().find(|(t, _)| *t == b).map_or_else(|| format!("0x{b:X}"), |(_, n)| n.to_string()))
        .collect::<Vec<_>>()
        .join("|")
}

/// 0.6 procedure results (heartbeat byte 5).
pub fn procedure_result(r: u8) -> &'static str {
    const NAMES: [&str; 16] = [
        "SUCCESS",
        "BUSY",
        "CANCELLED",
        "DISARMED",
        "NO_RESPONSE",
        "POLE_PAIR_CPR_MISMATCH",
        "PHASE_RESISTANCE_OUT_OF_RANGE",
        "PHASE_INDUCTANCE_OUT_OF_RANGE",
        "UNBALANCED_PHASES",
        "INVALID_MOTOR_TYPE",
        "ILLEGAL_HALL_STATE",
        "TIMEOUT",
        "HOMING_WITHOUT_ENDSTOP",
        "INVALID_STATE",
        "NOT_CALIBRATED",
        "NOT_CONVERGING",
    ];
    NAMES.get(usize::from(r)).copied().unwrap_or("UNKNOWN")
}

/// One axis's fault in words: "DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE" on 0.6
/// (the disarm reason only once Get_Error has answered), the error names on 0.5.6.
pub fn describe_fault(fw: Firmware, active_errors: u32, disarm_reason: Option<u32>) -> String {
    let errors = error_names(fw, active_errors);
    match (fw, disarm_reason) {
        (Firmware::V0_6, Some(d)) => format!("{errors}, disarm reason {}", error_names(fw, d)),
        _ => errors,
    }
}
