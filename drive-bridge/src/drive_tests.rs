//! The drive's safe-stop frames when the send queue is full: the faults that bring the bridge
//! here include a queue that filled, so Estop (and IDLE at rest) must be queued again until
//! every axis's frame is in. And the judgement of each axis's encoder estimates.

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
