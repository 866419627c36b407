//! The codec of each firmware against ODrive's DBC of that firmware (`dbc/`), parsed here as an
//! independent reference: message ids per axis, DLCs, each signal's start bit, length and float
//! type, and the names of the value tables.

use super::*;
use crate::names::{axis_error, error_names, lowest_error_name, procedure_result};
use proptest::prelude::*;
use std::collections::HashMap;

/// signal → (start bit, length, is float)
type Signals = HashMap<String, (u32, u32, bool)>;

struct Dbc {
    /// message id → (DLC, its signals)
    msgs: HashMap<u32, (u8, Signals)>,
    /// (message id, signal) → value → name
    values: HashMap<(u32, String), HashMap<u64, String>>,
}

fn dbc(fw: Firmware) -> Dbc {
    let file = match fw {
        Firmware::V0_5_6 => "odrive-cansimple-0.5.6.dbc",
        Firmware::V0_6 => "odrive-cansimple-0.6.10.dbc",
    };
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc").join(file);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut d = Dbc { msgs: HashMap::new(), values: HashMap::new() };
    let mut cur = None;
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["BO_", id, _name, dlc, ..] => {
                let id: u32 = id.parse().unwrap();
                cur = Some(id);
                d.msgs.entry(id).or_insert((dlc.parse().unwrap(), HashMap::new()));
            }
            ["SG_", name, ":", layout, ..] | ["SG_", name, _, ":", layout, ..] => {
                let (start, rest) = layout.split_once('|').unwrap();
                let (len, _) = rest.split_once('@').unwrap();
                let sigs = &mut d.msgs.get_mut(&cur.unwrap()).unwrap().1;
                sigs.insert(name.to_string(), (start.parse().unwrap(), len.parse().unwrap(), false));
            }
            ["SIG_VALTYPE_", id, name, ":", t] => {
                let id: u32 = id.parse().unwrap();
                if let Some(s) = d.msgs.get_mut(&id).and_then(|m| m.1.get_mut(*name)) {
                    s.2 = t.trim_end_matches(';') == "1";
                }
            }
            ["VAL_", id, name, rest @ ..] => {
                let mut table = HashMap::new();
                let joined = rest.join(" ");
                let mut it = joined.split('"');
                while let (Some(num), Some(label)) = (it.next(), it.next()) {
                    if let Ok(n) = num.trim().parse::<u64>() {
                        table.insert(n, label.to_string());
                    }
                }
                d.values.insert((id.parse().unwrap(), name.to_string()), table);
            }
            _ => {}
        }
    }
    d
}

impl Dbc {
    fn sig(&self, node: u8, c: u8, name: &str) -> (u32, u32, bool) {
        let m = &self.msgs.get(&u32::from(id(node, c))).unwrap_or_else(|| panic!("cmd {c:#x} not in the DBC")).1;
        *m.get(name).unwrap_or_else(|| panic!("cmd {c:#x}: no signal {name}"))
    }
    fn dlc(&self, id: u16) -> u8 {
        self.msgs.get(&u32::from(id)).unwrap_or_else(|| panic!("id {id} not in the DBC")).0
    }
}

fn field(f: &Frame, (start, len, _): (u32, u32, bool)) -> u64 {
    let raw = u64::from_le_bytes(f.data);
    (raw >> start) & if len == 64 { u64::MAX } else { (1u64 << len) - 1 }
}
fn float(f: &Frame, s: (u32, u32, bool)) -> f32 {
    assert!(s.2 && s.1 == 32, "{s:?} is not a 32-bit float");
    f32::from_bits(field(f, s) as u32)
}

const BOTH: [Firmware; 2] = [Firmware::V0_5_6, Firmware::V0_6];

/// The ids each firmware's DBC must hold for every axis (Estop is missing from the 0.5.6 file,
/// a known fault of it, see dbc/README.md).
fn known(fw: Firmware) -> Vec<u8> {
    let mut c = vec![
        cmd::HEARTBEAT,
        cmd::SET_AXIS_STATE,
        cmd::GET_ENCODER_ESTIMATES,
        cmd::SET_CONTROLLER_MODE,
        cmd::SET_INPUT_TORQUE,
        cmd::CLEAR_ERRORS,
        cmd::GET_BUS_VOLTAGE_CURRENT,
    ];
    if fw == Firmware::V0_6 {
        c.extend([cmd::ESTOP, cmd::GET_VERSION, cmd::GET_ERROR, cmd::GET_TORQUES, cmd::GET_TEMPERATURE]);
    }
    c
}

#[test]
fn ids_match_the_dbc_for_every_axis() {
    for fw in BOTH {
        let d = dbc(fw);
        for node in 0..8u8 {
            for c in known(fw) {
                assert!(d.msgs.contains_key(&u32::from(id(node, c))), "{fw:?} node {node} cmd {c:#x}");
            }
        }
    }
    // 0.6 gives 0x03 and 0x1C new meanings: the 0.5.6 DBC names them otherwise
    let old = dbc(Firmware::V0_5_6);
    assert!(old.msgs[&3].1.contains_key("Motor_Error"));
    assert!(!old.msgs[&28].1.contains_key("Torque_Estimate"));
}

#[test]
fn host_frames_have_the_dbc_length() {
    for fw in BOTH {
        let d = dbc(fw);
        for f in [set_input_torque(1, 0.5), set_axis_state(1, 8), set_controller_mode(1, 1, 1), clear_errors(fw, 1)] {
            assert_eq!(f.len, d.dlc(f.id), "{fw:?} frame {:#x}", f.id);
        }
    }
    assert_eq!(clear_errors(Firmware::V0_6, 1).data[0], 0, "identify 0");
}

#[test]
fn the_shared_signals_sit_where_both_dbcs_say() {
    for fw in BOTH {
        let d = dbc(fw);
        let n = 3u8;
        let f = set_input_torque(n, 0.375);
        assert_eq!(float(&f, d.sig(n, cmd::SET_INPUT_TORQUE, "Input_Torque")), 0.375);
        let f = encoder_estimates(n, -12.5, 3.25);
        assert_eq!(float(&f, d.sig(n, cmd::GET_ENCODER_ESTIMATES, "Pos_Estimate")), -12.5);
        assert_eq!(float(&f, d.sig(n, cmd::GET_ENCODER_ESTIMATES, "Vel_Estimate")), 3.25);
        let f = heartbeat(fw, n, 0x800, 8, 3);
        assert_eq!(field(&f, d.sig(n, cmd::HEARTBEAT, "Axis_Error")), 0x800);
        assert_eq!(field(&f, d.sig(n, cmd::HEARTBEAT, "Axis_State")), 8);
        let f = set_controller_mode(n, CONTROL_MODE_TORQUE, INPUT_MODE_PASSTHROUGH);
        assert_eq!(field(&f, d.sig(n, cmd::SET_CONTROLLER_MODE, "Control_Mode")), 1);
        assert_eq!(field(&f, d.sig(n, cmd::SET_CONTROLLER_MODE, "Input_Mode")), 1);
        let f = set_axis_state(n, 8);
        assert_eq!(field(&f, d.sig(n, cmd::SET_AXIS_STATE, "Axis_Requested_State")), 8);
        let f = bus_voltage_current(n, 24.5, -1.25);
        assert_eq!(float(&f, d.sig(n, cmd::GET_BUS_VOLTAGE_CURRENT, "Bus_Voltage")), 24.5);
        assert_eq!(float(&f, d.sig(n, cmd::GET_BUS_VOLTAGE_CURRENT, "Bus_Current")), -1.25);
    }
}

#[test]
fn the_0_6_signals_sit_where_its_dbc_says() {
    let d = dbc(Firmware::V0_6);
    let n = 5u8;
    let f = heartbeat(Firmware::V0_6, n, 0x200, 1, 3);
    assert_eq!(field(&f, d.sig(n, cmd::HEARTBEAT, "Procedure_Result")), 3);
    let f = error(n, 0x200, 0x4000);
    assert_eq!(field(&f, d.sig(n, cmd::GET_ERROR, "Active_Errors")), 0x200);
    assert_eq!(field(&f, d.sig(n, cmd::GET_ERROR, "Disarm_Reason")), 0x4000);
    let f = torques(n, 0.25, 0.125);
    assert_eq!(float(&f, d.sig(n, cmd::GET_TORQUES, "Torque_Target")), 0.25);
    assert_eq!(float(&f, d.sig(n, cmd::GET_TORQUES, "Torque_Estimate")), 0.125);
    let f = temperature(n, 41.5, 55.0);
    assert_eq!(float(&f, d.sig(n, cmd::GET_TEMPERATURE, "FET_Temperature")), 41.5);
    assert_eq!(float(&f, d.sig(n, cmd::GET_TEMPERATURE, "Motor_Temperature")), 55.0);
    let v = Version { protocol: 2, hw: [4, 4, 58], fw: [0, 6, 10], fw_unreleased: 0 };
    let f = version(n, &v);
    for (sig, want) in [
        ("Protocol_Version", 2),
        ("Hw_Version_Major", 4),
        ("Hw_Version_Minor", 4),
        ("Hw_Version_Variant", 58),
        ("Fw_Version_Major", 0),
        ("Fw_Version_Minor", 6),
        ("Fw_Version_Revision", 10),
        ("Fw_Version_Unreleased", 0),
    ] {
        assert_eq!(field(&f, d.sig(n, cmd::GET_VERSION, sig)), want, "{sig}");
    }
    assert_eq!(d.dlc(id(n, cmd::ESTOP)), 0);
}

/// RxSdo and TxSdo (the endpoint reads of the drives' watchdog at start-up) against the 0.6.10
/// DBC: opcode, endpoint id and value where it says, 8 bytes; decoded back.
#[test]
fn the_sdo_frames_sit_where_the_0_6_dbc_says() {
    let d = dbc(Firmware::V0_6);
    let n = 6u8;
    let f = rx_sdo_read(n, 0x1234);
    assert_eq!(f.len, d.dlc(f.id));
    assert_eq!(field(&f, d.sig(n, cmd::RX_SDO, "Opcode")), 0, "read");
    assert_eq!(field(&f, d.sig(n, cmd::RX_SDO, "Endpoint_ID")), 0x1234);
    assert_eq!(field(&f, d.sig(n, cmd::RX_SDO, "Value")), 0);
    let f = tx_sdo(n, 201, 0.05f32.to_bits());
    assert_eq!(f.len, d.dlc(f.id));
    assert_eq!(field(&f, d.sig(n, cmd::TX_SDO, "Reserved0")), 0);
    assert_eq!(field(&f, d.sig(n, cmd::TX_SDO, "Endpoint_ID")), 201);
    assert_eq!(field(&f, d.sig(n, cmd::TX_SDO, "Value")), u64::from(0.05f32.to_bits()));
    assert_eq!(decode(Firmware::V0_6, &f), Msg::Sdo { node: n, endpoint_id: 201, value: 0.05f32.to_bits() });
    let req = decode(Firmware::V0_6, &rx_sdo_read(n, 7));
    assert_eq!(req, Msg::SdoRequest { node: n, opcode: 0, endpoint_id: 7, value: 0 });
    // on 0.5.6 the same ids are other messages: never read as an SDO answer
    assert!(!matches!(decode(Firmware::V0_5_6, &f), Msg::Sdo { .. }));
}

/// The name tables against the DBCs' value tables: every named bit, both ways.
#[test]
fn error_and_state_names_are_the_dbcs() {
    for (fw, names) in [(Firmware::V0_5_6, &axis_error::NAMES_0_5_6[..]), (Firmware::V0_6, &axis_error::NAMES_0_6[..])]
    {
        let d = dbc(fw);
        let t = &d.values[&(1, "Axis_Error".to_string())];
        let named: Vec<_> = t.iter().filter(|(v, _)| **v != 0).collect();
        assert_eq!(named.len(), names.len(), "{fw:?}");
        for (bit, name) in named {
            assert_eq!(lowest_error_name(fw, *bit as u32), name.as_str(), "{fw:?} bit {bit:#x}");
        }
        for (v, name) in &d.values[&(1, "Axis_State".to_string())] {
            assert_eq!(axis_state::name(*v as u8), name, "{fw:?} state {v}");
        }
    }
    let d = dbc(Firmware::V0_6);
    for (sig, id) in [("Disarm_Reason", 3), ("Active_Errors", 3)] {
        for (bit, name) in d.values[&(id, sig.to_string())].iter().filter(|(v, _)| **v != 0) {
            assert_eq!(error_names(Firmware::V0_6, *bit as u32), *name, "{sig} {bit:#x}");
        }
    }
    for (v, name) in &d.values[&(1, "Procedure_Result".to_string())] {
        assert_eq!(procedure_result(*v as u8), name);
    }
    // the bits the bridge acts on, renumbered between the firmwares
    assert_eq!(lowest_error_name(Firmware::V0_5_6, 0x800), "WATCHDOG_TIMER_EXPIRED");
    assert_eq!(lowest_error_name(Firmware::V0_6, 0x100_0000), "WATCHDOG_TIMER_EXPIRED");
    assert_eq!(error_names(Firmware::V0_6, 0x4200), "DC_BUS_UNDER_VOLTAGE|INVERTER_OVER_TEMP");
    assert_eq!(error_names(Firmware::V0_6, 0x80), "0x80");
}

#[test]
fn decode_inverts_encode_and_never_reads_past_len() {
    use Firmware::*;
    for fw in BOTH {
        assert_eq!(decode(fw, &set_input_torque(5, -0.5)), Msg::SetInputTorque { node: 5, motor_nm: -0.5 });
        assert_eq!(
            decode(fw, &encoder_estimates(63, 1.0, 2.0)),
            Msg::Encoder { node: 63, pos_rev: 1.0, vel_revps: 2.0 }
        );
        assert_eq!(decode(fw, &estop(2)), Msg::Estop { node: 2 });
        assert_eq!(decode(fw, &request(4, cmd::GET_ERROR)), Msg::Request { node: 4, cmd: cmd::GET_ERROR });
        // a heartbeat id with a 2-byte payload is not a heartbeat
        assert_eq!(decode(fw, &Frame::new(id(1, cmd::HEARTBEAT), &[1, 2])), Msg::Other { id: id(1, cmd::HEARTBEAT) });
    }
    let hb = |fw| decode(fw, &heartbeat(fw, 7, 3, 1, 3));
    assert_eq!(hb(V0_5_6), Msg::Heartbeat { node: 7, axis_error: 3, state: 1, procedure_result: None });
    assert_eq!(hb(V0_6), Msg::Heartbeat { node: 7, axis_error: 3, state: 1, procedure_result: Some(3) });
    // 0.6 messages mean something else on 0.5.6: never decoded as the 0.6 message there
    for f in [error(1, 1, 2), torques(1, 0.1, 0.2), temperature(1, 30.0, 40.0)] {
        assert_eq!(decode(V0_5_6, &f), Msg::Other { id: f.id });
        assert_ne!(decode(V0_6, &f), Msg::Other { id: f.id });
    }
    let v = Version { protocol: 2, hw: [4, 4, 58], fw: [0, 6, 10], fw_unreleased: 1 };
    assert_eq!(decode(V0_6, &version(9, &v)), Msg::Version { node: 9, version: v });
    assert_eq!(decode(V0_5_6, &version(9, &v)), Msg::Version { node: 9, version: v }, "seen on 0.5.6 too");
    assert_eq!(v.fw_label(), "0.6.10-dev");
    assert!(V0_6.matches(0, 6, 10) && !V0_6.matches(0, 5, 6) && V0_5_6.matches(0, 5, 6) && !V0_6.matches(0, 7, 0));
}

#[test]
fn frame_bits_bound_the_issue_figures() {
    // an 8-byte standard frame: 111 bits unstuffed, 135 with worst-case stuffing
    assert!((111..=135).contains(&frame_bits(8)));
    assert!((47..=55).contains(&frame_bits(0)));
}

proptest! {
    /// Any frame a bus can carry decodes without a panic, on either firmware, and a decoded
    /// message never claims a node the id does not carry.
    #[test]
    fn any_frame_decodes(id_ in 0u16..0x800, len in 0u8..=8, data in any::<[u8; 8]>(), rtr: bool, v6: bool) {
        let fw = if v6 { Firmware::V0_6 } else { Firmware::V0_5_6 };
        let mut f = Frame::new(id_, &data[..usize::from(len)]);
        f.rtr = rtr;
        let m = decode(fw, &f);
        if let Msg::Heartbeat { node, .. } | Msg::Encoder { node, .. } | Msg::Error { node, .. } = m {
            prop_assert_eq!(node, (id_ >> 5) as u8);
        }
        if rtr {
            prop_assert!(matches!(m, Msg::Request { .. }), "{:?}", m);
        }
    }
}
