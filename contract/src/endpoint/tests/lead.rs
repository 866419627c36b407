//! The drive's watchdog between READY and t_0, the bounded wait for START, and what a drive
//! says it applied, judged before it reaches a state.

use super::*;

/// The largest gap between keep_alive calls in [from, to] (the calls bracketing it included).
fn largest_gap(times: &[u64], from: u64, to: u64) -> u64 {
    let inside: Vec<u64> = times.iter().copied().filter(|&t| t >= from && t <= to).collect();
    let mut edges = vec![from];
    edges.extend(inside);
    edges.push(to);
    edges.windows(2).map(|p| p[1] - p[0]).max().unwrap_or(0)
}

/// A START 900 ms ahead (the contract allows up to 1 s): the drive is fed every READY beat
/// from the START to t_0, never left for the lead (an ODrive's watchdog is usually 50 ms).
#[test]
fn the_start_lead_feeds_the_drive_watchdog_up_to_t0() {
    let mut r = rig(cfg());
    let t_start = T0 - 900_000_000;
    r.world.borrow_mut().now = t_start;
    answer(&r, 0..3);
    r.world
        .borrow_mut()
        .commands
        .push_back((0, Command { seq: 1, kind: command_kind::START, t0_ns: T0, ticks: 3, ..Default::default() }));
    let stop = AtomicBool::new(false);
    let s = r.ep.wait_start(&stop).expect("START accepted");
    r.ep.run(s, &stop);
    let fed = r.drive.borrow().keep_alives.clone();
    assert!(fed.len() >= 450, "{} feeds in a 900 ms lead", fed.len());
    assert!(largest_gap(&fed, t_start, T0) <= timing::READY_BEAT_NS, "a gap in the lead: {fed:?}");
    assert_eq!(states(&r)[0].t_nominal_ns, T0, "and state 0 still at t_0");
}

/// No START by the bound: `TimedOut`, the drive fed all along; a STOP: `Stopped`.
#[test]
fn a_bounded_wait_for_start_times_out_with_the_drive_fed() {
    let mut r = rig(cfg());
    let t = r.world.borrow().now;
    let stop = AtomicBool::new(false);
    assert_eq!(r.ep.wait_start_until(&stop, t + 50_000_000), Err(NoStart::TimedOut));
    let fed = r.drive.borrow().keep_alives.clone();
    assert!(largest_gap(&fed, t, t + 50_000_000) <= timing::READY_BEAT_NS, "{fed:?}");
    r.world.borrow_mut().commands.push_back((0, Command { seq: 1, kind: command_kind::STOP, ..Default::default() }));
    assert_eq!(r.ep.wait_start_until(&stop, u64::MAX), Err(NoStart::Stopped));
}

/// A drive that says it applied NaN (or more than any torque the run allows): a drive fault of
/// the whole drive, safe-stop, and the state carries zero: no state ever holds the value.
#[test]
fn a_non_finite_or_absurd_applied_torque_is_a_drive_fault_and_never_in_a_state() {
    for bad in [f64::NAN, f64::INFINITY, 1e6] {
        let mut r = rig(cfg());
        r.drive.borrow_mut().bad_applied_from = Some((4, bad));
        answer(&r, 0..10);
        let s = start(&mut r, 10);
        let Some((4, SafeStopCause::DriveFault(f))) = s.safe_stop else { panic!("{bad}: {:?}", s.safe_stop) };
        assert!(describe_fault(f.code).starts_with("drive feedback: applied torque"), "{}", describe_fault(f.code));
        let st = states(&r);
        assert!(st.iter().all(|x| x.prev_applied_wheel_nm.iter().all(|t| t.is_finite() && t.abs() <= 100.0)));
        assert_eq!(st[5].prev_applied_wheel_nm, [0.0; 2], "{bad}");
        assert!(st[5].flags & state_flags::DRIVE_FAULT != 0);
    }
}

/// A START read more than one period after its t_0 (the host stalled through the lead): refused
/// as a violation, and every READY beat after it says why (`START_LATE`), so the supervisor
/// names a refused START instead of a silent plant; a START in time after it runs, the detail
/// cleared.
#[test]
fn a_start_read_after_its_t0_is_refused_and_the_ready_beats_say_so() {
    let mut r = rig(cfg());
    let now = r.world.borrow().now;
    let late = Command { seq: 1, kind: command_kind::START, t0_ns: now - 2 * H, ticks: 3, ..Default::default() };
    r.world.borrow_mut().commands.push_back((0, late));
    let stop = AtomicBool::new(false);
    assert_eq!(r.ep.wait_start_until(&stop, now + 10_000_000), Err(NoStart::TimedOut));
    assert_eq!(r.ep.violations.count(Violation::CommandBadStart), 1);
    let beats = r.world.borrow().statuses.clone();
    let after: Vec<u32> = beats.iter().skip(1).map(|s| s.detail).collect();
    assert!(!after.is_empty() && after.iter().all(|&d| d == detail::START_LATE), "{after:?}");
    assert!(beats.iter().all(|s| s.phase == phase::READY));
    // one period late is still in time
    let t = r.world.borrow().now;
    answer(&r, 0..3);
    let ok = Command { seq: 2, kind: command_kind::START, t0_ns: t - H, ticks: 3, ..Default::default() };
    r.world.borrow_mut().commands.push_back((0, ok));
    let s = r.ep.wait_start(&stop).expect("a START one period late is accepted");
    r.ep.run(s, &stop);
    assert_eq!(r.world.borrow().statuses.last().unwrap().detail, detail::NONE);
}
