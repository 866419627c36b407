//! The drive's stop frames: Estop and the stop's zero torque + IDLE on the priority lane, ahead
//! of every torque still queued (which is discarded), and queued again until every axis has
//! them when that lane is full; the armed state idled on Drop; the judgement of each axis's
//! encoder estimates (one snapshot a tick, used by braking too), the adapter's refusals, and
//! on 0.6 the Get_Error asked of a faulted axis and the drive samples.

use super::*;
use crate::bus::TestLanes;
use crate::cansimple::{self, Frame};
use crate::stamped::join;
use contract::endpoint::fault_code;
use contract::endpoint::Drive;

fn drive() -> (OdriveDrive, TestLanes) {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/odrive/bridge.toml");
    let cfg = BridgeConfig::load(&p).expect("example config");
    let (bus, rx) = Bus::detached("left");
    let axes = (0..2).map(|n| Axis::new(0, n, Side::Left, 1, Arc::new(AxisShared::default()))).collect();
    let geo = Geometry { wheel_radius_m: 0.1, half_track_m: 0.2, t_ahead_m: 0.1, gear_ratio: 10.0 };
    let run = RunLimits { h_s: 1e-3, max_torque_nm: 1000.0 };
    let mut d = OdriveDrive::new(&cfg, vec![bus], axes, geo, [0.0; 3], (10.0, 0.8), run);
    // heartbeats every 10 ms: a test's drive that nothing answers gives up its stop in 38 ms
    d.heartbeat_period_ns = 10_000_000;
    (d, rx)
}

fn drain(rx: &mut TestLanes) -> Vec<Frame> {
    rx.drain()
}

const FILLER: Frame = Frame { id: 0x7FF, len: 0, data: [0; 8], rtr: false };

#[test]
fn estop_is_queued_again_until_every_axis_has_it() {
    let (mut d, mut rx) = drive();
    // no heartbeat yet: the axes are not in closed-loop control, a drive fault
    assert!(d.read(0, 0.0).is_err());
    assert!(drain(&mut rx).is_empty(), "Get_Error waits for the Estops");
    while d.buses[0].try_urgent(FILLER) {}
    d.safe_stop(0, 0.0);
    assert!(drain(&mut rx).iter().all(|f| *f == FILLER), "no Estop fits into a full priority lane");
    d.safe_stop(1, 0.001);
    let estops = [cansimple::estop(0), cansimple::estop(1), cansimple::request(0, cmd::GET_ERROR)];
    assert_eq!(drain(&mut rx), estops, "Estop for both axes once there is room, then axis 0's Get_Error (0.6)");
    d.safe_stop(2, 0.002);
    assert!(drain(&mut rx).is_empty(), "and only once");
}

/// The full send queue: ~1 000 torque frames of before the fault still queued. Estop
/// goes out first, and not one of them after it.
#[test]
fn estop_jumps_a_full_torque_queue_and_the_stale_torques_are_discarded() {
    let (mut d, mut rx) = drive();
    let stale = cansimple::set_input_torque(0, 0.9);
    let mut queued = 0;
    while d.buses[0].try_send(stale) {
        queued += 1;
    }
    assert!(queued >= 1000, "{queued}");
    assert!(d.read(0, 0.0).is_err(), "no heartbeat: a fault");
    d.safe_stop(0, 0.0);
    let sent = drain(&mut rx);
    assert_eq!(sent[..2], [cansimple::estop(0), cansimple::estop(1)], "Estop first");
    assert!(!sent.contains(&stale), "a stale torque after the Estop: {:?}", &sent[..4]);
    assert_eq!(rx.counters.discarded_stale.load(Relaxed), queued, "every stale torque discarded and counted");
}

#[test]
fn idle_at_rest_is_queued_again_until_every_axis_has_it() {
    let (mut d, mut rx) = drive();
    rest(&mut d);
    while d.buses[0].try_urgent(FILLER) {}
    // no fault latched and the wheels at rest: zero torque, then IDLE
    d.safe_stop(100, 0.1);
    assert!(drain(&mut rx).iter().all(|f| *f == FILLER));
    d.safe_stop(101, 0.101);
    let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
    let zero = |n| cansimple::set_input_torque(n, 0.0);
    assert_eq!(drain(&mut rx), [zero(0), zero(1), idle(0), idle(1)]);
    d.safe_stop(102, 0.102);
    assert!(drain(&mut rx).is_empty());
    idle_heartbeats_soon(&d);
}

/// The wheels standing still for [`REST_TICKS`] judged reads.
fn rest(d: &mut OdriveDrive) {
    for k in 0..=REST_TICKS as u64 {
        healthy(d, &[(0.0, 0.0), (0.0, 0.0)]);
        assert!(d.read(k, k as f64 * 1e-3).is_ok());
    }
    assert!(d.at_rest());
}

/// Braking (a commanded safe-stop) discards what the controller asked before it: the first
/// frames after the stop are the brake's, against each wheel's motion.
#[test]
fn braking_discards_the_torques_queued_before_the_stop() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    assert!(d.read(0, 0.0).is_ok());
    let before = cansimple::set_input_torque(0, 0.7);
    for _ in 0..10 {
        d.buses[0].try_send(before);
    }
    d.safe_stop(1, 0.001);
    let sent = drain(&mut rx);
    assert_eq!(sent.len(), 2, "{sent:?}");
    // both axes on the left, forward: the brake of the body's u and r, the left side's share
    // split over its two axes, motor side
    let left_nm = d.brake_now()[0];
    assert!(left_nm < 0.0, "against the motion: {left_nm}");
    for (n, f) in sent.iter().enumerate() {
        let want = cansimple::set_input_torque(n as u8, d.motor_nm(left_nm / 2.0 / 10.0));
        assert_eq!(*f, want, "axis {n}: the brake against a forward wheel");
    }
}

/// An encoder that turns NaN after the last judged read never reaches a frame: braking uses
/// the tick's judged snapshot, and the next read faults (Estop, no torque at all).
#[test]
fn a_nan_encoder_never_reaches_a_brake_frame() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    assert!(d.read(0, 0.0).is_ok());
    healthy(&d, &[(0.0, f32::NAN), (0.0, 5.0)]);
    d.safe_stop(1, 0.001); // the snapshot of tick 0: both wheels forward
    assert!(d.read(1, 0.001).is_err(), "the NaN is judged at the next read");
    d.safe_stop(2, 0.002);
    for f in drain(&mut rx) {
        if f.id & 0x1F == u16::from(cmd::SET_INPUT_TORQUE) {
            let t = f32::from_le_bytes([f.data[0], f.data[1], f.data[2], f.data[3]]);
            assert!(t.is_finite(), "{f:?}");
        }
    }
}

/// The armed state's owner idles every axis when it is dropped: an error path after arming.
#[test]
fn dropping_the_drive_sends_zero_torque_and_idle_to_every_axis() {
    let (mut d, mut rx) = drive();
    d.buses[0].try_send(cansimple::set_input_torque(0, 0.5));
    idle_heartbeats_soon(&d);
    drop(d);
    let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
    let zero = |n| cansimple::set_input_torque(n, 0.0);
    assert_eq!(drain(&mut rx), [zero(0), idle(0), zero(1), idle(1)], "and the stale torque discarded");
}

/// A thread that has every axis say IDLE in a heartbeat every millisecond for 2 s (the drives
/// after the stop).
fn idle_heartbeats_soon(d: &OdriveDrive) {
    let shared: Vec<_> = d.axes.iter().map(|a| a.shared.clone()).collect();
    std::thread::spawn(move || {
        for _ in 0..2000 {
            std::thread::sleep(std::time::Duration::from_millis(1));
            for s in &shared {
                s.set_heartbeat(0, axis_state::IDLE, 0, now_ns());
            }
        }
    });
}

/// Shutdown waits for the bus to confirm: every axis's heartbeat after the request says IDLE.
#[test]
fn a_stop_is_confirmed_by_a_heartbeat_that_says_idle() {
    let (mut d, _rx) = drive();
    d.heartbeat_period_ns = 100_000_000;
    // a heartbeat from before the request says nothing of it
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.axes[0].shared.set_heartbeat(0, axis_state::IDLE, 0, now_ns());
    idle_heartbeats_soon(&d);
    d.shutdown();
    let r = d.stop_report().unwrap();
    assert!(r.confirmed && r.unconfirmed.is_empty(), "{r:?}");
    assert!(r.words().starts_with("every axis confirmed IDLE on the bus"), "{}", r.words());
}

/// An axis that never says IDLE (its IDLE lost, an adapter that closed with it queued): asked
/// again, then sent Estop, and then named; the axis that answered is not asked again.
#[test]
fn an_axis_that_never_says_idle_is_asked_again_sent_estop_and_named() {
    let (mut d, mut rx) = drive();
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (s0, s1, st) = (d.axes[0].shared.clone(), d.axes[1].shared.clone(), stop.clone());
    // axis 1 answers; axis 0 stays in closed loop
    let beat = std::thread::spawn(move || {
        while !st.load(Relaxed) {
            s0.set_heartbeat(0, axis_state::CLOSED_LOOP_CONTROL, 0, now_ns());
            s1.set_heartbeat(0, axis_state::IDLE, 0, now_ns());
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    });
    d.shutdown();
    stop.store(true, Relaxed);
    beat.join().unwrap();
    let r = d.stop_report().unwrap().clone();
    assert!(!r.confirmed && r.idle_resent && r.estop_sent, "{r:?}");
    assert_eq!(r.unconfirmed, vec![(0, 0, axis_state::CLOSED_LOOP_CONTROL)]);
    let w = r.words();
    assert!(w.contains("NOT CONFIRMED") && w.contains("axis 0 (node 0) last said CLOSED_LOOP_CONTROL"), "{w}");
    let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
    let zero = |n| cansimple::set_input_torque(n, 0.0);
    let sent = drain(&mut rx);
    assert_eq!(sent[..4], [zero(0), idle(0), zero(1), idle(1)], "{sent:?}");
    assert_eq!(sent[4..].iter().filter(|f| **f == idle(0)).count(), 1, "asked again once: {sent:?}");
    assert_eq!(sent[4..].iter().filter(|f| **f == cansimple::estop(0)).count(), 1, "then Estop: {sent:?}");
}

/// A braking torque within the run's `max_torque_nm` per side (a robot whose mass asks more:
/// the endpoint would refuse the applied torque as a drive fault at every stop).
#[test]
fn the_brake_stays_within_the_runs_max_torque() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/odrive/bridge.toml");
    let cfg = BridgeConfig::load(&p).unwrap();
    let (bus, _rx) = Bus::detached("left");
    let axes = (0..2).map(|n| Axis::new(0, n, Side::Left, 1, Arc::new(AxisShared::default()))).collect();
    let geo = Geometry { wheel_radius_m: 0.1, half_track_m: 0.2, t_ahead_m: 0.1, gear_ratio: 10.0 };
    let run = RunLimits { h_s: 1e-3, max_torque_nm: 1.0 };
    let mut d = OdriveDrive::new(&cfg, vec![bus], axes, geo, [0.0; 3], (60.0, 0.8), run);
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    assert!(d.read(0, 0.0).is_ok());
    let applied = d.safe_stop(1, 0.001);
    assert!(applied.wheel_nm[0] < 0.0, "it brakes: {applied:?}");
    assert!(applied.wheel_nm.iter().all(|t| t.abs() <= 0.95 + 1e-6), "{applied:?}");
    idle_heartbeats_soon(&d);
}

/// An encoder that jitters by one count at standstill (±1/8192 rev a tick: ≈ 0.006 m/s of
/// estimated speed at r = 0.08 m, gear 10, above `at_rest_mps`) is at rest once its mean over
/// the window says so; a wheel that still rolls is not.
#[test]
fn standstill_jitter_of_one_count_is_at_rest_and_a_rolling_wheel_is_not() {
    let (mut d, _rx) = drive();
    let count = 1.0 / 8192.0;
    for k in 0..60u64 {
        let (pos, vel) = if k % 2 == 0 { (0.0, count * 1000.0) } else { (count, -count * 1000.0) };
        healthy(&d, &[(pos, vel), (pos, vel)]);
        assert!(d.read(k, k as f64 * 1e-3).is_ok());
        if k as usize == REST_TICKS / 2 {
            assert!(!d.at_rest(), "not before the window is full");
        }
    }
    assert!(d.at_rest(), "±1 count averages out");
    idle_heartbeats_soon(&d);
    // 0.05 m/s: 0.08 rev/s at the motor with 0.1 m wheels and gear 10, rolling steadily
    let (mut d, _rx) = drive();
    let v = 0.05 / (std::f64::consts::TAU * 0.1) * 10.0;
    for k in 0..60u64 {
        let pos = (v * k as f64 * 1e-3) as f32;
        healthy(&d, &[(pos, v as f32), (pos, v as f32)]);
        assert!(d.read(k, k as f64 * 1e-3).is_ok());
    }
    assert!(!d.at_rest());
    idle_heartbeats_soon(&d);
}

/// A safe-stop that cannot reach rest (a wheel spinning in the air) brakes for
/// STOP_BRAKE_MAX_NS from its first tick, then sets zero torque and IDLE.
#[test]
fn a_safe_stop_that_cannot_reach_rest_ends_at_its_bound() {
    let (mut d, mut rx) = drive();
    let bound = contract::timing::STOP_BRAKE_MAX_NS / 1_000_000;
    let idle = cansimple::set_axis_state(0, u32::from(axis_state::IDLE));
    for k in 0..=bound + 1 {
        let pos = (5.0 * k as f64 * 1e-3) as f32;
        healthy(&d, &[(pos, 5.0), (pos, 5.0)]);
        assert!(d.read(k, 0.0).is_ok());
        d.safe_stop(10 + k, 0.0);
        let sent = drain(&mut rx);
        assert_eq!(sent.contains(&idle), k == bound, "tick {k}: {sent:?}");
    }
    assert!(d.brake_bound_hit);
    idle_heartbeats_soon(&d);
}

/// One refusal now and then is a lost frame; two a tick (an adapter refusing every frame)
/// is a bus fault within a few ticks, naming the bus.
#[test]
fn sustained_adapter_refusals_are_a_bus_fault_and_sparse_ones_are_not() {
    let (mut d, _rx) = drive();
    for k in 0..2000u64 {
        healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
        if k % 20 == 0 {
            d.buses[0].counters.adapter_errors.fetch_add(1, Relaxed);
        }
        assert!(d.read(k, 0.0).is_ok(), "tick {k}: one refusal every 20 ticks");
    }
    let mut faulted_at = None;
    for k in 0..100u64 {
        healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
        d.buses[0].counters.adapter_errors.fetch_add(2, Relaxed);
        if let Err(f) = d.read(k, 0.0) {
            assert_eq!((f.code >> 6) & 0xF, fault_kind::ADAPTER_REFUSED);
            faulted_at = Some(k);
            break;
        }
    }
    // 2 a tick fill the bucket by 19 a tick: over 200 on the 11th tick
    assert_eq!(faulted_at, Some(10));
    assert_eq!(d.fault_words().unwrap(), "bus `left`: the CAN adapter refuses frames (BEL), sustained");
}

/// Every axis fresh, in closed-loop control without error, its encoder at `enc[i]`.
fn healthy(d: &OdriveDrive, enc: &[(f32, f32)]) {
    let now = now_ns();
    for (a, &(pos, vel)) in d.axes.iter().zip(enc) {
        a.shared.set_encoder(pos, vel, now);
        a.shared.set_heartbeat(0, axis_state::CLOSED_LOOP_CONTROL, 0, now);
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
    d.axes[1].shared.set_heartbeat(0x200, axis_state::IDLE, 0, now_ns());
    assert!(d.read(0, 0.0).is_err());
    d.safe_stop(0, 0.0);
    assert!(d.read(1, 0.001).is_err());
    d.safe_stop(1, 0.001);
    let sent = drain(&mut rx);
    let asks: Vec<_> = sent.iter().filter(|f| f.cmd() == cmd::GET_ERROR).collect();
    assert_eq!(asks, [&cansimple::request(1, cmd::GET_ERROR)], "once, of axis 1: {sent:?}");
    d.axes[1].shared.error.store(join(0x200, 0x200), now_ns());
    let w = d.fault_words().unwrap();
    assert!(w.contains("axis 1") && w.contains("DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE"), "{w}");
    d.fw = Firmware::V0_5_6;
    (d.axes[1].error_asked, d.axes[1].error_wanted) = (false, false);
    assert!(d.read(2, 0.002).is_err());
    d.safe_stop(2, 0.002);
    assert!(drain(&mut rx).iter().all(|f| f.cmd() != cmd::GET_ERROR), "nothing asked on 0.5.6");
    assert!(d.fault_words().unwrap().contains("CONTROLLER_FAILED"), "0x200 is CONTROLLER_FAILED on 0.5.6");
}

/// The Get_Error request survives the safe-stop that follows the fault (its discard of the
/// stale torques): the disarm reason is asked for on the priority lane.
#[test]
fn the_get_error_request_is_not_discarded_with_the_stale_torques() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.axes[1].shared.set_heartbeat(0x200, axis_state::IDLE, 0, now_ns());
    assert!(d.read(0, 0.0).is_err());
    d.safe_stop(0, 0.0);
    let sent = drain(&mut rx);
    let at = |f: &Frame| sent.iter().position(|x| x == f);
    let ask = at(&cansimple::request(1, cmd::GET_ERROR)).unwrap_or_else(|| panic!("no Get_Error: {sent:?}"));
    assert!(sent[..ask].iter().filter(|f| f.cmd() == cmd::ESTOP).count() == d.axes.len(), "Estops first: {sent:?}");
}

/// A sample carries what the drive sent, and leaves out (as absent) what is not finite or not
/// physical: a NaN estimate never reaches the supervisor.
#[test]
fn a_sample_carries_what_the_drive_measured_and_leaves_out_what_is_not_physical() {
    use contract::check::DriveSampleChecker;
    use contract::telemetry::fields;
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.write(0, 0.0, [0.4, 0.0]);
    let now = now_ns();
    let sh = &d.axes[0].shared;
    let fl = |a: f32, b: f32| join(a.to_bits(), b.to_bits());
    sh.torques.store(fl(0.02, 0.019), now);
    sh.bus.store(fl(24.0, 1.5), now);
    sh.temperature.store(fl(f32::NAN, 30.0), now);
    let s = d.sample(0, 7);
    assert_eq!((s.seq, s.axis), (7, 0));
    assert_eq!(s.torque_commanded_nm, 0.02f32, "0.4 N·m over two axes through gear 10");
    assert_eq!((s.torque_target_nm, s.torque_estimate_nm, s.bus_voltage_v), (0.02, 0.019, 24.0));
    assert_eq!(s.fields, fields::COMMANDED | fields::TORQUES | fields::BUS, "the NaN temperature left out");
    assert!(DriveSampleChecker.check(&s, now_ns()).is_empty());
    let sh = &d.axes[1].shared;
    sh.torques.store(fl(f32::INFINITY, 0.0), now);
    sh.bus.store(fl(-3.0, 0.0), now);
    assert_eq!(d.sample(1, 7).fields, fields::COMMANDED);
}

/// Stale estimates, on a clock of the test's own (ms): each kind against the example config's
/// 20 ms feedback timeout, and what is not stale left alone.
mod stale_feedback {
    use super::*;
    use contract::endpoint::{describe_fault, stale};

    const MS: u64 = 1_000_000;

    fn arrive(d: &OdriveDrive, axis: usize, pos: f32, vel: f32, at_ms: u64) {
        d.axes[axis].shared.set_encoder(pos, vel, at_ms * MS);
        for a in &d.axes {
            a.shared.set_heartbeat(0, axis_state::CLOSED_LOOP_CONTROL, 0, at_ms * MS);
        }
    }

    /// Every axis's estimate arrives at `at_ms`; axis 0's values are `axis0`, the other's move.
    fn tick(d: &mut OdriveDrive, axis0: (f32, f32), at_ms: u64) -> Option<DriveFault> {
        arrive(d, 0, axis0.0, axis0.1, at_ms);
        arrive(d, 1, at_ms as f32 * 1e-3, 1.0, at_ms);
        d.snapshot();
        d.check(at_ms * MS)
    }

    /// A standstill estimate that jitters between two counts can show the same one at the last
    /// look before READY and again at tick 0: how long it stood still counts from tick 0, not
    /// from before the wait (found with drive-sim's `jitter`: a frozen fault at t = 0.001 s,
    /// "for 98 ms", the length of READY).
    #[test]
    fn a_count_seen_before_ready_and_again_at_tick_0_is_not_frozen() {
        let (mut d, _rx) = drive();
        // one count (1/8192 rev) per ms: the jitter's speed estimate, above at_rest_mps
        let (count, v) = (1.0 / 8192.0, 1000.0 / 8192.0);
        tick(&mut d, (0.0, v), 1000);
        // READY: the estimates keep coming, jittering, with a beat every 50 ms
        for ms in 1001..=1100u64 {
            let (pos, vel) = if ms % 2 == 1 { (count, -v) } else { (0.0, v) };
            arrive(&d, 0, pos, vel, ms);
            arrive(&d, 1, ms as f32 * 1e-3, 1.0, ms);
            if ms % 50 == 0 {
                d.tick_time(ms * MS);
                d.keep_alive();
            }
        }
        assert_eq!(tick(&mut d, (0.0, v), 1101), None, "the same count after READY is no frozen estimate");
        // still judged from tick 0 on: the same bits for longer than the bound are
        for ms in 1102..1125 {
            if let Some(f) = tick(&mut d, (0.0, v), ms) {
                assert_eq!(f.code, fault_code(0, fault_kind::FEEDBACK_STALE, stale::FROZEN), "{ms}");
                return;
            }
        }
        panic!("frozen from tick 0 for 24 ms was not found");
    }

    #[test]
    fn values_that_stand_still_while_they_say_the_wheel_moves_are_stale() {
        let (mut d, _rx) = drive();
        for ms in [1000, 1010, 1020] {
            assert_eq!(tick(&mut d, (2.0, 5.0), ms), None, "{ms} ms: not yet beyond 20 ms");
        }
        let f = tick(&mut d, (2.0, 5.0), 1021).expect("21 ms frozen at 5 rev/s");
        assert_eq!(f.code, fault_code(0, fault_kind::FEEDBACK_STALE, stale::FROZEN));
        assert_eq!(describe_fault(f.code), "axis 0: encoder estimates stale (frozen while the wheel moves)");
        assert!((d.stale_ms - 21.0).abs() < 1e-9, "{}", d.stale_ms);
    }

    #[test]
    fn a_wheel_at_rest_or_values_that_change_are_not_stale() {
        let (mut d, _rx) = drive();
        // at rest: the same position and a zero speed for a second
        for ms in (1000..2000).step_by(5) {
            assert_eq!(tick(&mut d, (2.0, 0.0), ms), None, "{ms} ms at rest");
        }
        // moving: the position changes at every estimate
        for ms in (2000..3000).step_by(5) {
            assert_eq!(tick(&mut d, (ms as f32 * 5e-3, 5.0), ms), None, "{ms} ms moving");
        }
    }

    #[test]
    fn a_gap_beyond_the_bound_then_a_burst_is_stale_though_the_tick_saw_no_silence() {
        let (mut d, _rx) = drive();
        assert_eq!(tick(&mut d, (1.0, 5.0), 1000), None);
        // the next estimates come 30 ms later, and the tick runs only then
        arrive(&d, 0, 1.1, 5.0, 1030);
        let f = tick(&mut d, (1.2, 5.0), 1030).expect("a 30 ms gap");
        assert_eq!(f.code, fault_code(0, fault_kind::FEEDBACK_STALE, stale::GAP));
        assert!((d.stale_ms - 30.0).abs() < 1e-9, "{}", d.stale_ms);
        // a gap within the bound is not
        let (mut d, _rx) = drive();
        for ms in [1000, 1019, 1038] {
            assert_eq!(tick(&mut d, (ms as f32, 5.0), ms), None, "{ms}");
        }
    }

    #[test]
    fn a_backlog_on_the_host_side_older_than_the_bound_is_a_fault_of_the_bus_not_of_an_axis() {
        let (mut d, _rx) = drive();
        // the example's left bus: 2 axes × (1000 encoder + 10 heartbeat + 100 + 10 + 10) frames/s
        let fps = 2.0 * 1130.0;
        assert!((d.rx_frames_per_s[0] - fps).abs() < 1e-9, "{:?}", d.rx_frames_per_s);
        let bytes = |ms: f64| (ms * 1e-3 * fps * SLCAN_LINE_BYTES) as u64;
        d.buses[0].counters.pending_max_bytes.store(bytes(15.0), Relaxed);
        assert_eq!(tick(&mut d, (1.0, 5.0), 1000), None, "15 ms waiting");
        d.buses[0].counters.pending_max_bytes.store(bytes(35.0), Relaxed);
        let f = tick(&mut d, (1.1, 5.0), 1001).expect("35 ms waiting");
        assert_eq!(f.code, contract::endpoint::bus_fault_code(fault_kind::BUS_BACKLOG, 0));
        assert!((d.stale_ms - 35.0).abs() < 0.1, "{}", d.stale_ms);
        d.fault = Some(f);
        let words = d.fault_words().unwrap();
        assert!(words.starts_with("bus `left`: a backlog") && words.ends_with("waited 35 ms"), "{words}");
        assert_eq!(d.buses[0].counters.pending_max_bytes.load(Relaxed), 0, "taken once per tick");
    }
}

/// A fault the endpoint found (an applied torque out of range, odometry it judged absurd) is the
/// drive's own from then on: Estop on every axis, no braking on untrusted data, and latched (the
/// bridge exits with its drive-fault code).
#[test]
fn a_fault_the_endpoint_found_is_an_estop_not_a_brake() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    assert!(d.read(0, 0.0).is_ok());
    let f = DriveFault { code: fault_code(63, fault_kind::FEEDBACK_INVALID, 2), what: "applied torque out of range" };
    d.fault_found(f);
    d.safe_stop(1, 0.001);
    let sent = drain(&mut rx);
    assert_eq!(sent[..2], [cansimple::estop(0), cansimple::estop(1)], "{sent:?}");
    assert!(sent.iter().all(|f| f.id & 0x1F != u16::from(cmd::SET_INPUT_TORQUE)), "no brake torque: {sent:?}");
    assert_eq!(d.fault(), Some(f));
    idle_heartbeats_soon(&d);
}

/// A torque frame that does not fit the torque lane is neither sent nor applied: the drive
/// holds what it was last told, and that is what the tick reports as applied.
#[test]
fn a_torque_that_does_not_fit_the_lane_is_not_counted_as_applied() {
    let (mut d, mut rx) = drive();
    let first = d.write(0, 0.0, [0.2, 0.0]);
    assert!(first.wheel_nm[0] > 0.0);
    while d.buses[0].try_send(FILLER) {}
    let overflow0 = d.buses[0].counters.send_overflow.load(Relaxed);
    let second = d.write(1, 0.001, [-0.4, 0.0]);
    assert_eq!(second.wheel_nm, first.wheel_nm, "the lane was full: the torque of before holds");
    let sent = drain(&mut rx);
    assert!(!sent.iter().any(|f| *f == cansimple::set_input_torque(0, -0.02)), "never sent");
    assert_eq!(d.buses[0].counters.send_overflow.load(Relaxed), overflow0 + 2, "both axes' frames counted");
}

/// The same for the brake: a brake frame that does not fit is not applied; the tick reports
/// the torque the drive was last told.
#[test]
fn a_brake_torque_that_does_not_fit_the_lane_is_not_counted_as_applied() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    d.zero_odometry();
    assert!(d.read(0, 0.0).is_ok());
    let first = d.write(0, 0.0, [0.2, 0.0]);
    drain(&mut rx);
    while d.buses[0].try_send(FILLER) {}
    let braked = d.safe_stop(1, 0.001);
    assert_eq!(braked.wheel_nm, first.wheel_nm, "the lane was full: the torque of before holds");
    assert!(drain(&mut rx).iter().all(|f| f.id & 0x1F != u16::from(cmd::SET_INPUT_TORQUE) || f.id == 0x7FF));
}

/// Refusals and errors the adapter counted while READY (a long wait for START) are no fault at
/// the run's first tick: the run judges the buses from its own start on.
#[test]
fn the_refusals_of_a_long_ready_are_not_judged_at_tick_0() {
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.buses[0].counters.adapter_errors.fetch_add(500, Relaxed);
    d.buses[0].counters.write_errors.fetch_add(3, Relaxed);
    d.zero_odometry();
    assert!(d.read(0, 0.0).is_ok(), "{:?}", d.fault());
    // the run's own refusals still are: a sustained stream of them faults
    d.buses[0].counters.adapter_errors.fetch_add(500, Relaxed);
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    let f = d.read(1, 0.001).unwrap_err();
    assert!(f.what.contains("refuses frames"), "{f:?}");
}

/// A bus's fault (here its write errors) asks no drive for Get_Error and names no axis: the
/// fault is the bus's.
#[test]
fn a_bus_fault_asks_no_axis_for_get_error() {
    let (mut d, mut rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.zero_odometry();
    d.buses[0].counters.write_errors.fetch_add(1, Relaxed);
    let f = d.read(0, 0.0).unwrap_err();
    assert_eq!(f.code, contract::endpoint::bus_fault_code(fault_kind::BUS_ERROR, 0), "{f:?}");
    assert_eq!(
        contract::endpoint::describe_fault(f.code),
        "bus 0: bus error (a read or write failed, or the send queue stayed full)"
    );
    d.safe_stop(0, 0.0);
    d.safe_stop(1, 0.001);
    let sent = drain(&mut rx);
    assert!(sent.contains(&cansimple::estop(0)) && sent.contains(&cansimple::estop(1)), "{sent:?}");
    assert!(!sent.iter().any(|f| f.cmd() == cmd::GET_ERROR), "{sent:?}");
}

/// The stop's states in order: Running, Braking from the stop's first tick, IdleQueued at rest;
/// a robot pushed into motion after IDLE (an external force) gets no brake torque: nothing is
/// sent after IDLE but what a fault asks (Estop).
#[test]
fn the_stop_goes_braking_then_idle_and_sends_no_torque_after_idle() {
    let (mut d, mut rx) = drive();
    assert_eq!(d.stop, Stop::Running);
    healthy(&d, &[(0.0, 5.0), (0.0, 5.0)]);
    assert!(d.read(10, 0.01).is_ok());
    d.safe_stop(10, 0.01);
    assert_eq!(d.stop, Stop::Braking { since_tick: 10 });
    assert!(!drain(&mut rx).is_empty(), "brake torques");
    rest(&mut d);
    d.safe_stop(40, 0.04);
    assert_eq!(d.stop, Stop::IdleQueued);
    assert!(d.stop.leaving());
    let idle = |n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE));
    assert_eq!(drain(&mut rx)[2..], [idle(0), idle(1)]);
    // pushed back into motion: still nothing
    healthy(&d, &[(1.0, 5.0), (1.0, 5.0)]);
    let _ = d.read(41, 0.041);
    d.safe_stop(41, 0.041);
    assert!(drain(&mut rx).is_empty(), "a frame after IDLE");
}

/// The drive judges ages on the endpoint's time ([`Drive::tick_time`]), not a clock of its
/// own: the same fresh frames are healthy at their own time and silent 10 s later on the
/// endpoint's clock; the log words and the telemetry carry that time too.
#[test]
fn the_drive_judges_silence_on_the_time_the_endpoint_gives() {
    let (mut d, _rx) = drive();
    healthy(&d, &[(0.0, 0.0), (0.0, 0.0)]);
    d.zero_odometry();
    let t = now_ns();
    d.tick_time(t);
    assert!(d.read(0, 0.0).is_ok(), "fresh at the endpoint's time");
    assert_eq!(d.sample(0, 0).t_ns, t, "the sample is stamped with the tick's time");
    d.tick_time(t + 10_000_000_000);
    let f = d.read(1, 0.001).expect_err("10 s later on the endpoint's clock");
    assert_eq!((f.code >> 6) & 0xF, fault_kind::FEEDBACK_SILENT, "{f:?}");
    let words = d.fault_words().unwrap();
    assert!(words.contains("its last heartbeat, 10000 ms ago"), "{words}");
}
