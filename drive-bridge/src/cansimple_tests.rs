//! The codec against ODrive's own DBC (firmware 0.5.6), parsed here as an independent reference:
//! message ids per axis, and each signal's start bit, length and float type.

use super::*;
use std::collections::HashMap;

/// (message id) → signal name → (start bit, length, is float).
fn dbc() -> HashMap<u32, HashMap<String, (u32, u32, bool)>> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/odrive-cansimple-0.5.6.dbc");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut out: HashMap<u32, HashMap<String, (u32, u32, bool)>> = HashMap::new();
    let mut cur = None;
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["BO_", id, ..] => {
                let id: u32 = id.parse().unwrap();
                cur = Some(id);
                out.entry(id).or_default();
            }
            ["SG_", name, ":", layout, ..] => {
                let (start, rest) = layout.split_once('|').unwrap();
                let (len, _) = rest.split_once('@').unwrap();
                out.get_mut(&cur.unwrap())
                    .unwrap()
                    .insert(name.to_string(), (start.parse().unwrap(), len.parse().unwrap(), false));
            }
            ["SIG_VALTYPE_", id, name, ":", t] => {
                let id: u32 = id.parse().unwrap();
                if let Some(s) = out.get_mut(&id).and_then(|m| m.get_mut(*name)) {
                    s.2 = t.trim_end_matches(';') == "1";
                }
            }
            _ => {}
        }
    }
    out
}

fn field(f: &Frame, start: u32, len: u32) -> u64 {
    let raw = u64::from_le_bytes(f.data);
    (raw >> start) & if len == 64 { u64::MAX } else { (1u64 << len) - 1 }
}

#[test]
fn ids_match_the_dbc_for_every_axis() {
    let d = dbc();
    for node in 0..8u8 {
        for c in [
            cmd::HEARTBEAT,
            cmd::SET_AXIS_STATE,
            cmd::GET_ENCODER_ESTIMATES,
            cmd::SET_CONTROLLER_MODE,
            cmd::SET_INPUT_TORQUE,
            cmd::CLEAR_ERRORS,
        ] {
            assert!(
                d.contains_key(&u32::from(id(node, c))),
                "node {node} cmd {c:#x}: id {} not in the DBC",
                id(node, c)
            );
        }
    }
}

#[test]
fn signals_sit_where_the_dbc_says() {
    let d = dbc();
    let node = 3u8;
    let sig = |c: u8, name: &str| d[&u32::from(id(node, c))][name];
    let f = set_input_torque(node, 0.375);
    let (s, l, fl) = sig(cmd::SET_INPUT_TORQUE, "Input_Torque");
    assert!(fl && l == 32);
    assert_eq!(f32::from_bits(field(&f, s, l) as u32), 0.375);
    let f = encoder_estimates(node, -12.5, 3.25);
    let (s, l, _) = sig(cmd::GET_ENCODER_ESTIMATES, "Pos_Estimate");
    assert_eq!(f32::from_bits(field(&f, s, l) as u32), -12.5);
    let (s, l, fl) = sig(cmd::GET_ENCODER_ESTIMATES, "Vel_Estimate");
    assert!(fl);
    assert_eq!(f32::from_bits(field(&f, s, l) as u32), 3.25);
    let f = heartbeat(node, 0x800, 8);
    let (s, l, _) = sig(cmd::HEARTBEAT, "Axis_Error");
    assert_eq!(field(&f, s, l), 0x800);
    let (s, l, _) = sig(cmd::HEARTBEAT, "Axis_State");
    assert_eq!(field(&f, s, l), 8);
    let f = set_controller_mode(node, CONTROL_MODE_TORQUE, INPUT_MODE_PASSTHROUGH);
    let (s, l, _) = sig(cmd::SET_CONTROLLER_MODE, "Control_Mode");
    assert_eq!(field(&f, s, l), 1);
    let (s, l, _) = sig(cmd::SET_CONTROLLER_MODE, "Input_Mode");
    assert_eq!(field(&f, s, l), 1);
    let f = set_axis_state(node, 8);
    let (s, l, _) = sig(cmd::SET_AXIS_STATE, "Axis_Requested_State");
    assert_eq!(field(&f, s, l), 8);
}

/// Every frame the bridge sends carries the DLC the DBC declares for it.
#[test]
fn host_frames_have_the_dbc_length() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("dbc/odrive-cansimple-0.5.6.dbc"),
    )
    .unwrap();
    let dlc = |id: u16| -> u8 {
        text.lines()
            .find_map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                (w.len() >= 4 && w[0] == "BO_" && w[1] == id.to_string()).then(|| w[3].parse().unwrap())
            })
            .unwrap_or_else(|| panic!("id {id} not in the DBC"))
    };
    for f in [set_input_torque(1, 0.5), set_axis_state(1, 8), set_controller_mode(1, 1, 1), clear_errors(1)] {
        assert_eq!(f.len, dlc(f.id), "frame {:#x}", f.id);
    }
}

#[test]
fn decode_inverts_encode_and_never_reads_past_len() {
    assert_eq!(decode(&set_input_torque(5, -0.5)), Msg::SetInputTorque { node: 5, motor_nm: -0.5 });
    assert_eq!(decode(&heartbeat(7, 3, 1)), Msg::Heartbeat { node: 7, axis_error: 3, state: 1 });
    assert_eq!(decode(&encoder_estimates(63, 1.0, 2.0)), Msg::Encoder { node: 63, pos_rev: 1.0, vel_revps: 2.0 });
    assert_eq!(decode(&estop(2)), Msg::Estop { node: 2 });
    // a heartbeat id with a 2-byte payload is not a heartbeat
    assert_eq!(decode(&Frame::new(id(1, cmd::HEARTBEAT), &[1, 2])), Msg::Other { id: id(1, cmd::HEARTBEAT) });
}

#[test]
fn frame_bits_bound_the_issue_figures() {
    // an 8-byte standard frame: 111 bits unstuffed, 135 with worst-case stuffing
    assert_eq!(47 + 64, 111);
    assert!((111..=135).contains(&frame_bits(8)));
}
