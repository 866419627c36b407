//! ODrive CAN Simple (firmware 0.5.6): 11-bit standard frames, id = node_id << 5 | cmd_id,
//! little-endian payloads. Only the messages a torque-controlled drive bridge needs. The DBC of
//! the firmware (`shared/odrive/odrive-cansimple.dbc`) is the independent cross-check in tests.

/// A classic CAN frame: 11-bit id, up to 8 data bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Frame {
    pub id: u16,
    pub len: u8,
    pub data: [u8; 8],
}

impl Frame {
    pub fn new(id: u16, data: &[u8]) -> Frame {
        let mut d = [0u8; 8];
        let n = data.len().min(8);
        d[..n].copy_from_slice(&data[..n]);
        Frame { id: id & 0x7FF, len: n as u8, data: d }
    }
    pub fn node(&self) -> u8 {
        (self.id >> 5) as u8
    }
    pub fn cmd(&self) -> u8 {
        (self.id & 0x1F) as u8
    }
    fn u32_at(&self, i: usize) -> u32 {
        u32::from_le_bytes([self.data[i], self.data[i + 1], self.data[i + 2], self.data[i + 3]])
    }
    fn f32_at(&self, i: usize) -> f32 {
        f32::from_bits(self.u32_at(i))
    }
}

pub mod cmd {
    pub const HEARTBEAT: u8 = 0x001;
    pub const ESTOP: u8 = 0x002;
    pub const SET_AXIS_STATE: u8 = 0x007;
    pub const GET_ENCODER_ESTIMATES: u8 = 0x009;
    pub const SET_CONTROLLER_MODE: u8 = 0x00B;
    pub const SET_INPUT_TORQUE: u8 = 0x00E;
    pub const GET_IQ: u8 = 0x014;
    pub const CLEAR_ERRORS: u8 = 0x018;
}

pub mod axis_state {
    pub const UNDEFINED: u8 = 0;
    pub const IDLE: u8 = 1;
    pub const CLOSED_LOOP_CONTROL: u8 = 8;
    pub fn name(s: u8) -> &'static str {
        match s {
            0 => "UNDEFINED",
            1 => "IDLE",
            2 => "STARTUP_SEQUENCE",
            3 => "FULL_CALIBRATION_SEQUENCE",
            4 => "MOTOR_CALIBRATION",
            6 => "ENCODER_INDEX_SEARCH",
            7 => "ENCODER_OFFSET_CALIBRATION",
            8 => "CLOSED_LOOP_CONTROL",
            9 => "LOCKIN_SPIN",
            10 => "ENCODER_DIR_FIND",
            11 => "HOMING",
            _ => "UNKNOWN",
        }
    }
}

/// Axis error bits (firmware 0.5.6, the DBC's value table).
pub mod axis_error {
    pub const WATCHDOG_TIMER_EXPIRED: u32 = 0x800;
    pub const ESTOP_REQUESTED: u32 = 0x4000;
    pub const NAMES: [(u32, &str); 13] = [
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
        (0x0, "NONE"),
    ];
    /// The name of the lowest set bit (the full word is printed beside it).
    pub fn name(e: u32) -> &'static str {
        NAMES.iter().find(|(b, _)| *b != 0 && e & b != 0).map_or(if e == 0 { "NONE" } else { "UNKNOWN" }, |(_, n)| n)
    }
}

pub const CONTROL_MODE_TORQUE: u32 = 1;
pub const INPUT_MODE_PASSTHROUGH: u32 = 1;

pub fn id(node: u8, cmd: u8) -> u16 {
    (u16::from(node & 0x3F) << 5) | u16::from(cmd & 0x1F)
}

pub fn estop(node: u8) -> Frame {
    Frame::new(id(node, cmd::ESTOP), &[])
}
pub fn clear_errors(node: u8) -> Frame {
    Frame::new(id(node, cmd::CLEAR_ERRORS), &[])
}
/// Host frames carry the DLC the DBC declares (8 bytes, zero-padded), as ODrive's tools send them.
fn padded(v: &[u8]) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[..v.len()].copy_from_slice(v);
    d
}

pub fn set_axis_state(node: u8, state: u32) -> Frame {
    Frame::new(id(node, cmd::SET_AXIS_STATE), &padded(&state.to_le_bytes()))
}
pub fn set_controller_mode(node: u8, control: u32, input: u32) -> Frame {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&control.to_le_bytes());
    d[4..].copy_from_slice(&input.to_le_bytes());
    Frame::new(id(node, cmd::SET_CONTROLLER_MODE), &d)
}
/// Motor-side torque [N·m] (the drive computes Iq = torque / torque_constant).
pub fn set_input_torque(node: u8, motor_nm: f32) -> Frame {
    Frame::new(id(node, cmd::SET_INPUT_TORQUE), &padded(&motor_nm.to_le_bytes()))
}
pub fn heartbeat(node: u8, axis_error: u32, state: u8) -> Frame {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&axis_error.to_le_bytes());
    d[4] = state;
    Frame::new(id(node, cmd::HEARTBEAT), &d)
}
pub fn encoder_estimates(node: u8, pos_rev: f32, vel_revps: f32) -> Frame {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&pos_rev.to_le_bytes());
    d[4..].copy_from_slice(&vel_revps.to_le_bytes());
    Frame::new(id(node, cmd::GET_ENCODER_ESTIMATES), &d)
}

/// A frame from or to a drive, decoded. Anything else is `Other` (counted, ignored).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Msg {
    Heartbeat { node: u8, axis_error: u32, state: u8 },
    Encoder { node: u8, pos_rev: f32, vel_revps: f32 },
    Estop { node: u8 },
    SetAxisState { node: u8, state: u32 },
    SetControllerMode { node: u8, control: u32, input: u32 },
    SetInputTorque { node: u8, motor_nm: f32 },
    ClearErrors { node: u8 },
    Other { id: u16 },
}

/// Decodes a frame; a known id with a short payload is `Other` (never read past `len`).
pub fn decode(f: &Frame) -> Msg {
    let node = f.node();
    let need = |n: u8| f.len >= n;
    match f.cmd() {
        cmd::HEARTBEAT if need(5) => Msg::Heartbeat { node, axis_error: f.u32_at(0), state: f.data[4] },
        cmd::GET_ENCODER_ESTIMATES if need(8) => Msg::Encoder { node, pos_rev: f.f32_at(0), vel_revps: f.f32_at(4) },
        cmd::ESTOP => Msg::Estop { node },
        cmd::SET_AXIS_STATE if need(4) => Msg::SetAxisState { node, state: f.u32_at(0) },
        cmd::SET_CONTROLLER_MODE if need(8) => {
            Msg::SetControllerMode { node, control: f.u32_at(0), input: f.u32_at(4) }
        }
        cmd::SET_INPUT_TORQUE if need(4) => Msg::SetInputTorque { node, motor_nm: f.f32_at(0) },
        cmd::CLEAR_ERRORS => Msg::ClearErrors { node },
        _ => Msg::Other { id: f.id },
    }
}

/// Bits of one classic frame on the wire, worst case with bit stuffing: 47 bits of frame
/// overhead + 8 per data byte, plus up to (34 + 8n − 1)/4 stuff bits.
pub fn frame_bits(data_len: u8) -> u32 {
    let n = u32::from(data_len.min(8));
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

#[cfg(test)]
#[path = "cansimple_tests.rs"]
mod tests;
