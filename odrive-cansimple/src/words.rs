//! A decoded message in the words ODrive's documentation uses (`Set_Input_Torque node 0:
//! 0.250 N·m`), for a person reading a trace: the message's name, its node and its fields with
//! their units, the error bits and states by the firmware's names. Never Rust's Debug text.

use crate::names::{axis_state, error_names, procedure_result};
use crate::{cmd, Firmware, Msg};

/// The name of command id `c` on firmware `fw` (ids whose meaning differs between the lines
/// are named as `fw` defines them).
pub fn cmd_name(fw: Firmware, c: u8) -> &'static str {
    let v6 = fw == Firmware::V0_6;
    match c {
        cmd::GET_VERSION if v6 => "Get_Version",
        cmd::GET_VERSION => "CANopen NMT",
        cmd::HEARTBEAT => "Heartbeat",
        cmd::ESTOP => "Estop",
        cmd::GET_ERROR if v6 => "Get_Error",
        cmd::GET_ERROR => "Get_Motor_Error",
        cmd::RX_SDO if v6 => "RxSdo",
        cmd::RX_SDO => "Get_Encoder_Error",
        cmd::TX_SDO if v6 => "TxSdo",
        cmd::TX_SDO => "Get_Sensorless_Error",
        cmd::SET_AXIS_STATE => "Set_Axis_State",
        cmd::GET_ENCODER_ESTIMATES => "Get_Encoder_Estimates",
        cmd::SET_CONTROLLER_MODE => "Set_Controller_Mode",
        cmd::SET_INPUT_TORQUE => "Set_Input_Torque",
        cmd::GET_IQ => "Get_Iq",
        cmd::GET_TEMPERATURE if v6 => "Get_Temperature",
        cmd::GET_TEMPERATURE => "Get_Sensorless_Estimates",
        cmd::GET_BUS_VOLTAGE_CURRENT => "Get_Bus_Voltage_Current",
        cmd::CLEAR_ERRORS => "Clear_Errors",
        cmd::GET_TORQUES if v6 => "Get_Torques",
        cmd::GET_TORQUES => "Get_ADC_Voltage",
        cmd::GET_POWERS if v6 => "Get_Powers",
        cmd::GET_POWERS => "Get_Controller_Error",
        _ => "an unknown command",
    }
}

fn errors(fw: Firmware, bits: u32) -> String {
    error_names(fw, bits)
}

impl Msg {
    /// The message in words, as firmware `fw` defines it.
    pub fn words(&self, fw: Firmware) -> String {
        match *self {
            Msg::Heartbeat { node, axis_error, state, procedure_result: pr } => {
                let pr = pr.map_or(String::new(), |p| format!(", procedure result {}", procedure_result(p)));
                format!(
                    "Heartbeat node {node}: state {}, errors {}{pr}",
                    axis_state::name(state),
                    errors(fw, axis_error)
                )
            }
            Msg::Encoder { node, pos_rev, vel_revps } => {
                format!("Get_Encoder_Estimates node {node}: {pos_rev:.4} rev, {vel_revps:.4} rev/s")
            }
            Msg::Version { node, version } => format!("Get_Version node {node}: firmware {}", version.fw_label()),
            Msg::Error { node, active_errors, disarm_reason } => format!(
                "Get_Error node {node}: active {}, disarm reason {}",
                errors(fw, active_errors),
                errors(fw, disarm_reason)
            ),
            Msg::Torques { node, target_nm, estimate_nm } => {
                format!("Get_Torques node {node}: target {target_nm:.4} N·m, estimate {estimate_nm:.4} N·m")
            }
            Msg::BusVoltageCurrent { node, voltage_v, current_a } => {
                format!("Get_Bus_Voltage_Current node {node}: {voltage_v:.2} V, {current_a:.3} A")
            }
            Msg::Temperature { node, fet_c, motor_c } => {
                format!("Get_Temperature node {node}: FET {fet_c:.1} °C, motor {motor_c:.1} °C")
            }
            Msg::Request { node, cmd } => format!("request of {} (0x{cmd:02X}) from node {node}", cmd_name(fw, cmd)),
            Msg::Estop { node } => format!("Estop node {node}"),
            Msg::SetAxisState { node, state } => {
                let name = u8::try_from(state).map_or("UNKNOWN", axis_state::name);
                format!("Set_Axis_State node {node}: {name} ({state})")
            }
            Msg::SetControllerMode { node, control, input } => {
                format!("Set_Controller_Mode node {node}: control mode {control}, input mode {input}")
            }
            Msg::SetInputTorque { node, motor_nm } => format!("Set_Input_Torque node {node}: {motor_nm:.4} N·m"),
            Msg::ClearErrors { node } => format!("Clear_Errors node {node}"),
            Msg::SdoRequest { node, opcode, endpoint_id, value } => match opcode {
                0 => format!("RxSdo node {node}: read endpoint {endpoint_id}"),
                _ => format!("RxSdo node {node}: write endpoint {endpoint_id} = 0x{value:08X} (opcode {opcode})"),
            },
            Msg::Sdo { node, endpoint_id, value } => {
                format!("TxSdo node {node}: endpoint {endpoint_id} = 0x{value:08X}")
            }
            Msg::Other { id } => format!("frame 0x{id:03X} (no message of firmware {})", fw.label()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, estop, request, set_axis_state, set_input_torque};

    /// The frames the host sends at start-up and in a run, read back in words: the names of
    /// ODrive's documentation, no Debug text.
    #[test]
    fn host_frames_read_in_words() {
        let fw = Firmware::V0_6;
        let w = |f| decode(fw, &f).words(fw);
        assert_eq!(w(set_input_torque(0, 0.25)), "Set_Input_Torque node 0: 0.2500 N·m");
        assert_eq!(w(set_axis_state(2, 8)), "Set_Axis_State node 2: CLOSED_LOOP_CONTROL (8)");
        assert_eq!(w(estop(1)), "Estop node 1");
        assert_eq!(w(request(3, cmd::GET_VERSION)), "request of Get_Version (0x00) from node 3");
        let old = Firmware::V0_5_6;
        assert_eq!(
            decode(old, &request(3, cmd::GET_ERROR)).words(old),
            "request of Get_Motor_Error (0x03) from node 3"
        );
    }
}
