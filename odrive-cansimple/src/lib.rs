//! ODrive's CAN Simple protocol as a torque-controlled drive bridge speaks it, for both firmware
//! lines in use: **0.5.6** (the last firmware of the ODrive v3.6) and **0.6.x** (ODrive S1, Pro
//! and Micro). 11-bit standard frames, id = node_id << 5 | cmd_id, little-endian payloads; a
//! "Get_" message is asked for with a remote (RTR) frame of its id or sent cyclically by the
//! drive at a rate set on it. No I/O here: frames in, frames out ([`decode`]), and the names the
//! firmwares give their states, errors and disarm reasons ([`names`]). ODrive's own DBC of each
//! firmware (`dbc/`) is the independent cross-check in the tests.
//!
//! What changed from 0.5.6 to 0.6 for a bridge: the heartbeat's bytes 5–6 (error flags of motor,
//! encoder and controller → procedure result and trajectory-done), 0x00 Get_Version and 0x03
//! Get_Error (active errors + disarm reason) are new, Clear_Errors carries one byte (identify),
//! Get_Temperature (0x15), Get_Torques (0x1C) and Get_Powers (0x1D) are new, and the error bits
//! are renumbered. Set_Input_Torque, Set_Axis_State, Set_Controller_Mode,
//! Get_Encoder_Estimates, Get_Bus_Voltage_Current and Estop keep their layout.

pub mod decode;
pub mod names;
pub mod words;

pub use decode::{decode, Msg, Version};
pub use names::{axis_error, axis_state};

/// The firmware line a drive runs: the protocol differs between them (see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Firmware {
    /// 0.5.6: ODrive v3.6.
    #[serde(rename = "0.5.6")]
    V0_5_6,
    /// 0.6.x: ODrive S1, Pro, Micro.
    #[serde(rename = "0.6")]
    V0_6,
}

impl Firmware {
    pub fn label(self) -> &'static str {
        match self {
            Firmware::V0_5_6 => "0.5.6",
            Firmware::V0_6 => "0.6",
        }
    }
    /// Whether a drive that reports firmware `major.minor.revision` speaks this line's protocol.
    pub fn matches(self, major: u8, minor: u8, revision: u8) -> bool {
        match self {
            Firmware::V0_5_6 => (major, minor, revision) == (0, 5, 6),
            Firmware::V0_6 => (major, minor) == (0, 6),
        }
    }
}

/// A classic CAN frame: 11-bit id, up to 8 data bytes; `rtr` marks a remote request (no data,
/// `len` is the DLC asked for).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Frame {
    pub id: u16,
    pub len: u8,
    pub data: [u8; 8],
    pub rtr: bool,
}

impl Frame {
    pub fn new(id: u16, data: &[u8]) -> Frame {
        let mut d = [0u8; 8];
        let n = data.len().min(8);
        d[..n].copy_from_slice(&data[..n]);
        Frame { id: id & 0x7FF, len: n as u8, data: d, rtr: false }
    }
    /// A remote request for the message `id` with DLC `len`.
    pub fn remote(id: u16, len: u8) -> Frame {
        Frame { id: id & 0x7FF, len: len.min(8), data: [0; 8], rtr: true }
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

/// Command ids. Where the two firmwares give an id different meanings, the name says which.
pub mod cmd {
    /// 0.6: Get_Version (0.5.6: CANopen NMT, not answered by the axis).
    pub const GET_VERSION: u8 = 0x000;
    pub const HEARTBEAT: u8 = 0x001;
    pub const ESTOP: u8 = 0x002;
    /// 0.6: Get_Error (0.5.6: Get_Motor_Error).
    pub const GET_ERROR: u8 = 0x003;
    /// 0.6: RxSdo, the host reads or writes an endpoint by its id (0.5.6: Get_Encoder_Error).
    pub const RX_SDO: u8 = 0x004;
    /// 0.6: TxSdo, the drive's answer to an RxSdo read (0.5.6: Get_Sensorless_Error).
    pub const TX_SDO: u8 = 0x005;
    pub const SET_AXIS_STATE: u8 = 0x007;
    pub const GET_ENCODER_ESTIMATES: u8 = 0x009;
    pub const SET_CONTROLLER_MODE: u8 = 0x00B;
    pub const SET_INPUT_TORQUE: u8 = 0x00E;
    pub const GET_IQ: u8 = 0x014;
    /// 0.6: Get_Temperature (0.5.6: Get_Sensorless_Estimates).
    pub const GET_TEMPERATURE: u8 = 0x015;
    pub const GET_BUS_VOLTAGE_CURRENT: u8 = 0x017;
    pub const CLEAR_ERRORS: u8 = 0x018;
    /// 0.6: Get_Torques (0.5.6: Get_ADC_Voltage).
    pub const GET_TORQUES: u8 = 0x01C;
    /// 0.6: Get_Powers (0.5.6: Get_Controller_Error).
    pub const GET_POWERS: u8 = 0x01D;
}

pub const CONTROL_MODE_TORQUE: u32 = 1;
pub const INPUT_MODE_PASSTHROUGH: u32 = 1;

pub fn id(node: u8, cmd: u8) -> u16 {
    (u16::from(node & 0x3F) << 5) | u16::from(cmd & 0x1F)
}

/// Host frames carry the DLC the DBC declares (8 bytes, zero-padded), as ODrive's tools send them.
fn padded(v: &[u8]) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[..v.len()].copy_from_slice(v);
    d
}

fn two_words(a: [u8; 4], b: [u8; 4]) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&a);
    d[4..].copy_from_slice(&b);
    d
}

pub fn estop(node: u8) -> Frame {
    Frame::new(id(node, cmd::ESTOP), &[])
}
/// Clear_Errors: no payload on 0.5.6, one byte on 0.6 (`identify`: 1 blinks the LED; the bridge
/// sends 0).
pub fn clear_errors(fw: Firmware, node: u8) -> Frame {
    match fw {
        Firmware::V0_5_6 => Frame::new(id(node, cmd::CLEAR_ERRORS), &[]),
        Firmware::V0_6 => Frame::new(id(node, cmd::CLEAR_ERRORS), &[0]),
    }
}
/// A remote request for a "Get_" message (the drive answers with the message).
pub fn request(node: u8, cmd: u8) -> Frame {
    Frame::remote(id(node, cmd), 8)
}
/// 0.6 RxSdo read of endpoint `endpoint_id` (opcode 0; the id's meaning is the firmware's own,
/// from its `flat_endpoints.json`).
pub fn rx_sdo_read(node: u8, endpoint_id: u16) -> Frame {
    let [lo, hi] = endpoint_id.to_le_bytes();
    Frame::new(id(node, cmd::RX_SDO), &[0, lo, hi, 0, 0, 0, 0, 0])
}
pub fn set_axis_state(node: u8, state: u32) -> Frame {
    Frame::new(id(node, cmd::SET_AXIS_STATE), &padded(&state.to_le_bytes()))
}
pub fn set_controller_mode(node: u8, control: u32, input: u32) -> Frame {
    Frame::new(id(node, cmd::SET_CONTROLLER_MODE), &two_words(control.to_le_bytes(), input.to_le_bytes()))
}
/// Motor-side torque [N·m] (the drive computes Iq = torque / torque_constant).
pub fn set_input_torque(node: u8, motor_nm: f32) -> Frame {
    Frame::new(id(node, cmd::SET_INPUT_TORQUE), &padded(&motor_nm.to_le_bytes()))
}

// What the drives send (drive-sim builds these; the bridge only decodes them).

/// 0.6 TxSdo: the value of endpoint `endpoint_id` (a bool in the low byte, a float as its bits).
pub fn tx_sdo(node: u8, endpoint_id: u16, value: u32) -> Frame {
    let [lo, hi] = endpoint_id.to_le_bytes();
    let v = value.to_le_bytes();
    Frame::new(id(node, cmd::TX_SDO), &[0, lo, hi, 0, v[0], v[1], v[2], v[3]])
}

/// Heartbeat. On 0.6 byte 5 is the procedure result and byte 6 bit 0 trajectory-done; on 0.5.6
/// bytes 5–7 are the motor, encoder and controller error flags (sent as 0 here).
pub fn heartbeat(fw: Firmware, node: u8, axis_error: u32, state: u8, procedure_result: u8) -> Frame {
    let mut d = [0u8; 8];
    d[..4].copy_from_slice(&axis_error.to_le_bytes());
    d[4] = state;
    if fw == Firmware::V0_6 {
        d[5] = procedure_result;
    }
    Frame::new(id(node, cmd::HEARTBEAT), &d)
}
pub fn encoder_estimates(node: u8, pos_rev: f32, vel_revps: f32) -> Frame {
    Frame::new(id(node, cmd::GET_ENCODER_ESTIMATES), &two_words(pos_rev.to_le_bytes(), vel_revps.to_le_bytes()))
}
/// 0.6 Get_Version: protocol, hardware major.minor.variant, firmware major.minor.revision.unreleased.
pub fn version(node: u8, v: &Version) -> Frame {
    let d = [v.protocol, v.hw[0], v.hw[1], v.hw[2], v.fw[0], v.fw[1], v.fw[2], v.fw_unreleased];
    Frame::new(id(node, cmd::GET_VERSION), &d)
}
/// 0.6 Get_Error.
pub fn error(node: u8, active_errors: u32, disarm_reason: u32) -> Frame {
    Frame::new(id(node, cmd::GET_ERROR), &two_words(active_errors.to_le_bytes(), disarm_reason.to_le_bytes()))
}
/// 0.6 Get_Torques: the torque target and the drive's estimate [N·m, motor side].
pub fn torques(node: u8, target_nm: f32, estimate_nm: f32) -> Frame {
    Frame::new(id(node, cmd::GET_TORQUES), &two_words(target_nm.to_le_bytes(), estimate_nm.to_le_bytes()))
}
/// Get_Bus_Voltage_Current [V, A].
pub fn bus_voltage_current(node: u8, voltage_v: f32, current_a: f32) -> Frame {
    Frame::new(id(node, cmd::GET_BUS_VOLTAGE_CURRENT), &two_words(voltage_v.to_le_bytes(), current_a.to_le_bytes()))
}
/// 0.6 Get_Temperature: FET (inverter) and motor temperature [°C].
pub fn temperature(node: u8, fet_c: f32, motor_c: f32) -> Frame {
    Frame::new(id(node, cmd::GET_TEMPERATURE), &two_words(fet_c.to_le_bytes(), motor_c.to_le_bytes()))
}

/// Bits of one classic frame on the wire, worst case with bit stuffing: 47 bits of frame
/// overhead + 8 per data byte, plus up to (34 + 8n − 1)/4 stuff bits. A remote frame carries no
/// data: pass 0.
pub fn frame_bits(data_len: u8) -> u32 {
    let n = u32::from(data_len.min(8));
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

#[cfg(test)]
mod tests_dbc;
