//! Frames to messages, by firmware. Every read is bounded by the frame's own `len`: a known id
//! with a short payload, a remote request where data is due, or an id the firmware does not give
//! that meaning is [`Msg::Other`] (counted and ignored by a bridge), never a guess.

use crate::{cmd, Firmware, Frame};

/// What a 0.6 drive answers to Get_Version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Version {
    pub protocol: u8,
    /// Hardware major, minor, variant.
    pub hw: [u8; 3],
    /// Firmware major, minor, revision.
    pub fw: [u8; 3],
    pub fw_unreleased: u8,
}

impl Version {
    /// `0.6.10` (with `-dev` for an unreleased build).
    pub fn fw_label(&self) -> String {
        let [a, b, c] = self.fw;
        format!("{a}.{b}.{c}{}", if self.fw_unreleased != 0 { "-dev" } else { "" })
    }
}

/// A frame from or to a drive, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Msg {
    /// `procedure_result` on 0.6 only.
    Heartbeat {
        node: u8,
        axis_error: u32,
        state: u8,
        procedure_result: Option<u8>,
    },
    Encoder {
        node: u8,
        pos_rev: f32,
        vel_revps: f32,
    },
    Version {
        node: u8,
        version: Version,
    },
    Error {
        node: u8,
        active_errors: u32,
        disarm_reason: u32,
    },
    Torques {
        node: u8,
        target_nm: f32,
        estimate_nm: f32,
    },
    BusVoltageCurrent {
        node: u8,
        voltage_v: f32,
        current_a: f32,
    },
    Temperature {
        node: u8,
        fet_c: f32,
        motor_c: f32,
    },
    /// A remote request for message `cmd` (the host asks a drive).
    Request {
        node: u8,
        cmd: u8,
    },
    Estop {
        node: u8,
    },
    SetAxisState {
        node: u8,
        state: u32,
    },
    SetControllerMode {
        node: u8,
        control: u32,
        input: u32,
    },
    SetInputTorque {
        node: u8,
        motor_nm: f32,
    },
    ClearErrors {
        node: u8,
    },
    /// 0.6 RxSdo (host → drive): `opcode` 0 reads, 1 writes `value`.
    SdoRequest {
        node: u8,
        opcode: u8,
        endpoint_id: u16,
        value: u32,
    },
    /// 0.6 TxSdo (drive → host): an endpoint's value.
    Sdo {
        node: u8,
        endpoint_id: u16,
        value: u32,
    },
    Other {
        id: u16,
    },
}

/// Decodes a frame as firmware `fw` defines it.
pub fn decode(fw: Firmware, f: &Frame) -> Msg {
    let node = f.node();
    if f.rtr {
        return Msg::Request { node, cmd: f.cmd() };
    }
    let need = |n: u8| f.len >= n;
    let v6 = fw == Firmware::V0_6;
    match f.cmd() {
        cmd::HEARTBEAT if need(5) => Msg::Heartbeat {
            node,
            axis_error: f.u32_at(0),
            state: f.data[4],
            procedure_result: (v6 && need(6)).then_some(f.data[5]),
        },
        cmd::GET_ENCODER_ESTIMATES if need(8) => Msg::Encoder { node, pos_rev: f.f32_at(0), vel_revps: f.f32_at(4) },
        // read on both lines: no 0.5.6 axis sends 0x00 (there it is CANopen NMT, host to node),
        // so an answer there is a 0.6 drive on a 0.5.6 config, which start-up must see
        cmd::GET_VERSION if need(8) => {
            let d = f.data;
            Msg::Version {
                node,
                version: Version {
                    protocol: d[0],
                    hw: [d[1], d[2], d[3]],
                    fw: [d[4], d[5], d[6]],
                    fw_unreleased: d[7],
                },
            }
        }
        cmd::GET_ERROR if v6 && need(8) => Msg::Error { node, active_errors: f.u32_at(0), disarm_reason: f.u32_at(4) },
        cmd::GET_TORQUES if v6 && need(8) => Msg::Torques { node, target_nm: f.f32_at(0), estimate_nm: f.f32_at(4) },
        cmd::GET_TEMPERATURE if v6 && need(8) => Msg::Temperature { node, fet_c: f.f32_at(0), motor_c: f.f32_at(4) },
        cmd::GET_BUS_VOLTAGE_CURRENT if need(8) => {
            Msg::BusVoltageCurrent { node, voltage_v: f.f32_at(0), current_a: f.f32_at(4) }
        }
        cmd::ESTOP => Msg::Estop { node },
        cmd::SET_AXIS_STATE if need(4) => Msg::SetAxisState { node, state: f.u32_at(0) },
        cmd::SET_CONTROLLER_MODE if need(8) => {
            Msg::SetControllerMode { node, control: f.u32_at(0), input: f.u32_at(4) }
        }
        cmd::SET_INPUT_TORQUE if need(4) => Msg::SetInputTorque { node, motor_nm: f.f32_at(0) },
        cmd::CLEAR_ERRORS => Msg::ClearErrors { node },
        cmd::RX_SDO if v6 && need(8) => Msg::SdoRequest {
            node,
            opcode: f.data[0],
            endpoint_id: u16::from_le_bytes([f.data[1], f.data[2]]),
            value: f.u32_at(4),
        },
        cmd::TX_SDO if v6 && need(8) => {
            Msg::Sdo { node, endpoint_id: u16::from_le_bytes([f.data[1], f.data[2]]), value: f.u32_at(4) }
        }
        _ => Msg::Other { id: f.id },
    }
}
