//! The drive's safe-stop frames when the send queue is full: the faults that bring the bridge
//! here include a queue that filled, so Estop (and IDLE at rest) must be queued again until
//! every axis's frame is in.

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
