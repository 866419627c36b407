//! Every stop brakes: a STOP (or the stop flag) mid-run is followed by braking states flagged
//! STOPPING, the controller's torques no longer applied, and FINAL|STOPPED once at rest or at
//! the bound; a run whose last tick comes with the robot moving brakes after FINAL.

use super::*;

fn stop_at(r: &Rig, tick: u64) {
    let c = Command { seq: 2, kind: command_kind::STOP, ..Default::default() };
    r.world.borrow_mut().commands.push_back((T0 + tick * H + 1, c));
}

/// The test drive is at rest after its third brake: STOP seen at t_5 brakes at ticks 5, 6, 7,
/// and state 8 (the first at rest) is FINAL|STOPPED.
#[test]
fn a_stop_brakes_to_rest_before_final() {
    let mut r = rig(cfg());
    answer(&r, 0..20);
    stop_at(&r, 4);
    let s = start(&mut r, 20);
    let st = states(&r);
    assert_eq!(st.len(), 9, "states 0..=8");
    for x in &st[..5] {
        assert_eq!(x.flags & (state_flags::STOPPING | state_flags::FINAL), 0, "seq {}", x.seq);
    }
    for x in &st[5..8] {
        assert_eq!(x.flags & (state_flags::STOPPING | state_flags::FINAL), state_flags::STOPPING, "seq {}", x.seq);
    }
    let last = st[8];
    assert_eq!(
        last.flags & (state_flags::FINAL | state_flags::STOPPED | state_flags::STOPPING | state_flags::AT_REST),
        state_flags::FINAL | state_flags::STOPPED | state_flags::AT_REST
    );
    assert_eq!(last.flags & state_flags::SAFE_STOP, 0, "a stop is not a safe-stop");
    let d = r.drive.borrow();
    assert_eq!(d.brakes, vec![5, 6, 7]);
    assert_eq!(
        d.writes.iter().map(|w| w.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3, 4],
        "no torque applied after the stop"
    );
    assert_eq!(d.shutdowns, 1, "zero torque and IDLE after the braking");
    assert_eq!(s.stop, Some(StopBrake { from_tick: 5, final_tick: 8, after_final_ticks: 0, at_rest: true }));
    assert!(s.stopped_early && s.safe_stop.is_none());
    assert_eq!((s.misses, s.late, s.rejected), (0, 0, 0), "torques ignored while stopping are not misses");
    assert!(s.violations.is_empty(), "the controller's answers to STOPPING states are in order");
}

/// The stop flag (SIGINT/SIGTERM of the plant itself, or its parent's death) brakes the same way.
#[test]
fn the_stop_flag_brakes_the_same_way() {
    let mut r = rig(cfg());
    answer(&r, 0..20);
    r.world
        .borrow_mut()
        .commands
        .push_front((0, Command { seq: 1, kind: command_kind::START, t0_ns: T0, ticks: 20, ..Default::default() }));
    let stop = AtomicBool::new(true);
    let s = r.ep.wait_start_until(&AtomicBool::new(false), u64::MAX).expect("START");
    let sum = r.ep.run(s, &stop);
    let st = states(&r);
    assert_eq!(st.len(), 4, "stopped at tick 0, braked at 0, 1, 2, FINAL at 3");
    assert!(st[..3].iter().all(|x| x.flags & state_flags::STOPPING != 0));
    assert!(st[3].flags & state_flags::FINAL != 0 && st[3].flags & state_flags::STOPPED != 0);
    assert_eq!(r.drive.borrow().brakes, vec![0, 1, 2]);
    assert!(r.drive.borrow().writes.is_empty());
    assert_eq!(sum.stop.map(|b| (b.from_tick, b.final_tick)), Some((0, 3)));
}

/// A robot that never comes to rest: the braking is bounded by STOP_BRAKE_MAX_NS, then FINAL
/// (and zero torque and IDLE through shutdown), and the summary says it was cut short.
#[test]
fn a_stop_that_cannot_reach_rest_is_bounded() {
    let mut r = rig(cfg());
    r.drive.borrow_mut().never_at_rest = true;
    let bound = timing::STOP_BRAKE_MAX_NS / H;
    let n = bound + 100;
    answer(&r, 0..n);
    stop_at(&r, 9);
    let s = start(&mut r, n);
    let st = states(&r);
    let last = st.last().unwrap();
    assert_eq!(last.seq, 10 + bound);
    assert!(last.flags & state_flags::STOPPED != 0 && last.flags & state_flags::AT_REST == 0);
    assert_eq!(r.drive.borrow().brakes.len() as u64, bound);
    assert_eq!(s.stop, Some(StopBrake { from_tick: 10, final_tick: 10 + bound, after_final_ticks: 0, at_rest: false }));
    assert_eq!(r.drive.borrow().shutdowns, 1);
}

/// The run's last tick with the robot moving: FINAL at N as the contract has it (the record is
/// the same as without the brake), then the brake after it on the same schedule, no states.
#[test]
fn a_run_that_ends_moving_brakes_after_final() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    let s = start(&mut r, 10);
    let st = states(&r);
    assert_eq!(st.len(), 11);
    assert!(st[10].flags & state_flags::FINAL != 0 && st[10].flags & state_flags::STOPPED == 0);
    assert!(st.iter().all(|x| x.flags & state_flags::STOPPING == 0));
    assert_eq!(r.drive.borrow().brakes, vec![11, 12, 13], "braked after FINAL until at rest");
    assert_eq!(r.world.borrow().now, T0 + 13 * H, "on the tick schedule, not at once");
    assert!(s.stop.is_none() && !s.stopped_early);
    assert_eq!(r.drive.borrow().shutdowns, 1);
}

/// A STOP close to N: the braking runs into N, FINAL at N (not STOPPED: the record is whole),
/// and the rest of the braking after it, from the same bound.
#[test]
fn a_stop_just_before_the_end_brakes_on_after_final() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    stop_at(&r, 8);
    let s = start(&mut r, 10);
    let st = states(&r);
    assert_eq!(st.len(), 11);
    assert_eq!(st[9].flags & state_flags::STOPPING, state_flags::STOPPING);
    assert_eq!(st[10].flags & (state_flags::FINAL | state_flags::STOPPED), state_flags::FINAL);
    assert_eq!(r.drive.borrow().brakes, vec![9, 11, 12], "tick 9 before FINAL, 11 and 12 after it");
    assert_eq!(s.stop, Some(StopBrake { from_tick: 9, final_tick: 10, after_final_ticks: 2, at_rest: true }));
}

/// A drive fault has no braking to trust: no waiting after FINAL.
#[test]
fn a_faulted_drive_is_not_braked_after_final() {
    let mut r = rig(cfg());
    r.drive.borrow_mut().never_at_rest = true;
    r.drive.borrow_mut().fail_read_at = Some(8);
    answer(&r, 0..10);
    start(&mut r, 10);
    assert_eq!(r.drive.borrow().brakes, vec![8, 9], "the safe-stop's ticks only");
}

/// SAFE_STOP at tick 3 and STOP (Ctrl-C, the supervisor's death) at tick 6 while the robot
/// still moves: the braking goes on to rest (the drive rests after 10 brake ticks), flagged
/// STOPPING, then FINAL|STOPPED; a stop never cuts a safe-stop's braking short (it used to end
/// at once, and the robot rolled).
#[test]
fn a_stop_during_an_unfinished_safe_stop_keeps_braking_to_rest() {
    let mut r = rig(cfg());
    r.drive.borrow_mut().rest_after = 10;
    answer(&r, 0..30);
    {
        let mut w = r.world.borrow_mut();
        w.commands.push_back((T0 + 3 * H + 1, Command { seq: 2, kind: command_kind::SAFE_STOP, ..Default::default() }));
        w.commands.push_back((T0 + 6 * H + 1, Command { seq: 3, kind: command_kind::STOP, ..Default::default() }));
    }
    let s = start(&mut r, 30);
    let st = states(&r);
    let brakes = r.drive.borrow().brakes.clone();
    assert_eq!(brakes.len(), 10, "braked to rest: {brakes:?}");
    let last = st.last().unwrap();
    assert!(last.flags & state_flags::FINAL != 0 && last.flags & state_flags::STOPPED != 0);
    assert!(last.seq > 7, "FINAL only once at rest, not at the STOP: {}", last.seq);
    let between = &st[8..st.len() - 1];
    assert!(
        !between.is_empty() && between.iter().all(|x| x.flags & state_flags::STOPPING != 0),
        "STOPPING while it brakes"
    );
    assert!(s.stop.is_some_and(|b| b.after_final_ticks == 0), "{:?}", s.stop);
}

/// The same on a drive that never says at rest: the braking is bounded from the safe-stop's
/// first tick (STOP_BRAKE_MAX_NS), not from the STOP's, and then ends.
#[test]
fn a_stop_during_a_safe_stop_that_never_rests_is_bounded_from_the_safe_stops_first_tick() {
    let mut r = rig(cfg());
    r.drive.borrow_mut().never_at_rest = true;
    answer(&r, 0..30);
    {
        let mut w = r.world.borrow_mut();
        w.commands.push_back((T0 + 3 * H + 1, Command { seq: 2, kind: command_kind::SAFE_STOP, ..Default::default() }));
        w.commands.push_back((T0 + 9 * H + 1, Command { seq: 3, kind: command_kind::STOP, ..Default::default() }));
    }
    start(&mut r, 30);
    let bound = timing::STOP_BRAKE_MAX_NS / H;
    let safe_stop_tick = r.drive.borrow().brakes[0];
    let last_brake = *r.drive.borrow().brakes.last().unwrap();
    assert_eq!(last_brake, safe_stop_tick + bound, "the bound counts from the safe-stop");
}

/// A STOP during a safe-stop of a faulted drive (Estop sent: there is no braking to wait for)
/// ends the run at once.
#[test]
fn a_stop_during_a_drive_fault_safe_stop_ends_at_once() {
    let mut r = rig(cfg());
    r.drive.borrow_mut().never_at_rest = true;
    r.drive.borrow_mut().fail_read_at = Some(4);
    answer(&r, 0..30);
    r.world
        .borrow_mut()
        .commands
        .push_back((T0 + 9 * H + 1, Command { seq: 2, kind: command_kind::STOP, ..Default::default() }));
    let s = start(&mut r, 30);
    assert_eq!(states(&r).len(), 11, "FINAL|STOPPED at the tick STOP is seen");
    assert_eq!(s.stop.map(|b| b.after_final_ticks), Some(0));
}
