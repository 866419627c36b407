//! The drive's safe-stop frames when the send queue is full: the faults that bring the bridge
//! here include a queue that filled, so Estop (and IDLE at rest) must be queued again until
//! every axis's frame is in. The judgement of each axis's encoder estimates, and on 0.6 the
//! Get_Error asked of a faulted axis and the drive samples.

use super::*;
use crate::cansimple::{self, Frame};
use contract::endpoint::Drive;

fn drive() -> (OdriveDrive, rtrb::Consumer<Frame>) {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/odrive/bridge.toml");
    let cfg = BridgeConfig::load(&p).expect("example config");
    let (bus, rx) = Bus::detached("left");
    let axes = (0..2).map(|n| Axis::new(0, n, Side::Left, 1, Arc::new(AxisShared::default()))).collect();
    let geo = Geometry { wheel_radius_m: 0.1, half_track_m: 0.2, t_ahead_m: 0.1, gear_ratio: 10.0 };
    (OdriveDrive::new(&cfg, vec![bus], axes, geo, [0.0; 3], 10.0), rx)
}

fn drain(rx: &mut rtrb::Consumer<Frame>) -> Vec<Frame> {
    std::iter::from_fn(|| rx.pop().ok()).collect()
}

#[test]
fn estop_is_queued_again_until_every_axis_has_it() {
    let (mut d, mut rx) = drive();
    // no heartbeat yet: the axes are not in closed-loop control, a drive fault
    assert!(d.read(0, 0.0).is_err());
    drain(&mut rx); // the Get_Error asked of axis 0 (0.6)
    let filler = cansimple::set_input_torque(9, 0.0);
    while d.buses[0].try_send(filler) {}
    d.safe_stop(0, 0.0);
    assert!(drain(&mut rx).iter().all(|f| *f == filler), "no Estop fits into a full queue");
    d.safe_stop(1, 0.001);
    let estops = [cansimple::estop(0), cansimple::estop(1)];
    assert_eq!(drain(&mut rx), estops, "Estop for both axes once there is room");
    d.safe_stop(2, 0.002);
    assert!(drain(&mut rx).is_empty(), "and only once");
}

#[test]
fn idle_at_rest_is_queued_again_until_every_axis_has_it() {
    let (mut d, mut rx) = drive();
    let filler = cansimple::set_input_torque(9, 0.0);
    while d.buses[0].try_send(filler) {}
    // no fault latched (read not called) and the wheels at rest: zero torque, then IDLE
    d.safe_stop(0, 0.0);
    assert!(drain(&mut rx).iter().all(|f| *f == filler));
    d.safe_stop(1, 0.001);
    let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
    let zero = |n| cansimple::set_input_torque(n, 0.0);
    assert_eq!(drain(&mut rx), [zero(0), zero(1), idle(0), idle(1)]);
    d.safe_stop(2, 0.002);
    assert!(drain(&mut rx).is_empty());
}

/// Every axis fresh, in closed-loop control without error, its encoder at `enc[i]`.
fn healthy(d: &OdriveDrive, enc: &[(f32, f32)]) {
    let now = now_ns();
    for (a, &(pos, vel)) in d.axes.iter().zip(enc) {
        a.shared.encoder.store((u64::from(pos.to_bits()) << 32) | u64::from(vel.to_bits()), Relaxed);
        a.shared.encoder_ns.store(now, Relaxed);
        a.shared.heartbeat.store(u64::from(axis_state::CLOSED_LOOP_CONTROL), Relaxed);
        a.shared.heartbeat_ns.store(now, Relaxed);
    }
}

#[test]
fn an_encoder_that_reads_nan_inf_or_absurd_is_a_fault_of_its_axis() {
    use contract::endpoint::describe_fault;
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    assert!(d.read(0, 0.0).is_ok(), "a healthy drive reads");
    // the geometry: 0.1 m wheels, gear 10: 1e3 m/s at the ground is 15 915 motor turns/s
    let over = (1e3 / (std::f64::consts::TAU * 0.1) * 10.0 * 1.01) as f32;
    let cases = [
        ((1.0, f32::NAN), "axis 1: encoder estimate (velocity) NaN"),
        ((f32::NEG_INFINITY, 0.0), "axis 1: encoder estimate (position) infinite"),
        ((0.0, -over), "axis 1: encoder estimate (velocity) out of any physical range"),
    ];
    for ((pos, vel), words) in cases {
        let (mut d, _rx) = drive();
        healthy(&d, &[(0.0, 0.0), (pos, vel)]);
        let f = d.read(0, 0.0).expect_err(words);
        assert_eq!(describe_fault(f.code), words);
        assert_eq!(d.fault(), Some(f), "latched");
    }
    // just inside the range is a fast wheel, not a fault
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, over / 1.02)]);
    assert!(d.read(0, 0.0).is_ok());
}

/// On 0.6 a fault of axis 1 asks axis 1, and only it, for Get_Error, once; on 0.5.6 (where 0x03
/// is Get_Motor_Error) nothing is asked. The answer names the disarm reason in the bridge's log.
#[test]
fn a_fault_asks_its_axis_for_get_error_once_on_0_6_only() {
    let (mut d, mut rx) = drive();
    assert_eq!(d.fw, Firmware::V0_6, "the example config is a 0.6 rig");
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.axes[1].shared.heartbeat.store((0x200u64 << 8) | u64::from(axis_state::IDLE), Relaxed);
    assert!(d.read(0, 0.0).is_err());
    assert!(d.read(1, 0.001).is_err());
    assert_eq!(drain(&mut rx), [cansimple::request(1, cmd::GET_ERROR)]);
    d.axes[1].shared.error.store(0x200, 0x200, now_ns());
    let w = d.fault_words().unwrap();
    assert!(w.contains("axis 1") && w.contains("DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE"), "{w}");
    d.fw = Firmware::V0_5_6;
    d.axes[1].error_asked = false;
    assert!(d.read(2, 0.002).is_err());
    assert!(drain(&mut rx).is_empty(), "nothing asked on 0.5.6");
    assert!(d.fault_words().unwrap().contains("CONTROLLER_FAILED"), "0x200 is CONTROLLER_FAILED on 0.5.6");
}

/// A sample carries what the drive sent, and leaves out (as absent) what is not finite or not
/// physical: a NaN estimate never reaches the supervisor.
#[test]
fn a_sample_carries_what_the_drive_measured_and_leaves_out_what_is_not_physical() {
    use contract::telemetry::{fields, DriveSampleChecker};
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.write(0, 0.0, [0.4, 0.0]);
    let now = now_ns();
    let sh = &d.axes[0].shared;
    sh.torques.store(0.02f32.to_bits(), 0.019f32.to_bits(), now);
    sh.bus.store(24.0f32.to_bits(), 1.5f32.to_bits(), now);
    sh.temperature.store(f32::NAN.to_bits(), 30.0f32.to_bits(), now);
    let s = d.sample(0, 7);
    assert_eq!((s.seq, s.axis), (7, 0));
    assert_eq!(s.torque_commanded_nm, 0.02f32, "0.4 N·m over two axes through gear 10");
    assert_eq!((s.torque_target_nm, s.torque_estimate_nm, s.bus_voltage_v), (0.02, 0.019, 24.0));
    assert_eq!(s.fields, fields::COMMANDED | fields::TORQUES | fields::BUS, "the NaN temperature left out");
    assert!(DriveSampleChecker.check(&s, now_ns()).is_empty());
    let sh = &d.axes[1].shared;
    sh.torques.store(f32::INFINITY.to_bits(), 0, now);
    sh.bus.store((-3.0f32).to_bits(), 0, now);
    assert_eq!(d.sample(1, 7).fields, fields::COMMANDED);
}
