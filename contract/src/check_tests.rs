//! Unit tests of the message rules: each class is provoked by a message built for it, and a
//! well-formed stream breaks none.

use super::*;

const H: u64 = 1_000_000;

fn shape() -> RunShape {
    RunShape { ticks: 10, h_ns: H, t0_ns: Some(1_000_000_000), max_torque_nm: 100.0 }
}

fn good(k: u64) -> State {
    let t_nom = 1_000_000_000 + k * H;
    State {
        seq: k,
        t_nominal_ns: t_nom,
        t_wake_ns: t_nom + 10,
        t_publish_ns: t_nom + 20,
        t_s: k as f64 * 1e-3,
        flags: if k == 10 { state_flags::FINAL } else { 0 },
        ..Default::default()
    }
}

const NOW: u64 = 2_000_000_000;

#[test]
fn a_well_formed_run_breaks_nothing() {
    let mut c = StateChecker::new(shape());
    for k in 0..=10 {
        assert!(c.check(&good(k), NOW).is_empty(), "tick {k}");
    }
    let mut t = TorqueChecker::new(10);
    for k in 0..10 {
        let tq = Torque { seq: k, t_receive_ns: 5, t_send_ns: 6, ..Default::default() };
        assert!(t.check(&tq, Some(k), NOW).is_empty());
    }
}

fn broken_by(prev: &[State], s: State) -> Broken {
    let mut c = StateChecker::new(shape());
    for p in prev {
        assert!(c.check(p, NOW).is_empty());
    }
    c.check(&s, NOW)
}

#[test]
fn each_state_rule_is_caught() {
    use Violation::*;
    let cases: Vec<(Violation, Vec<State>, State)> = vec![
        (StateSeqOutOfRange, vec![], State { seq: 1_000_000_000_000, ..good(0) }),
        (StateSeqBackwards, vec![good(0), good(1), good(2)], good(1)),
        (StateSeqDuplicate, vec![good(0)], good(0)),
        (StateSeqGap, vec![good(0)], good(2)),
        (StateAfterFinal, (0..=10).map(good).collect(), good(10)),
        (FinalWrongTick, vec![], State { flags: state_flags::FINAL, ..good(0) }),
        (FinalWrongTick, (0..10).map(good).collect(), State { flags: 0, ..good(10) }),
        (StateNonFinite, vec![], State { x_m: f64::NAN, ..good(0) }),
        (StateNonFinite, vec![], State { disturbance: [0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0], ..good(0) }),
        (StateAbsurd, vec![], State { x_m: 1e7, ..good(0) }),
        (StateAbsurd, vec![], State { prev_applied_wheel_nm: [0.0, 101.0], ..good(0) }),
        (StateTimeMismatch, vec![], State { t_s: 0.5, ..good(0) }),
        (StateTimeMismatch, vec![], State { t_nominal_ns: 5, ..good(0) }),
        (StateTimestampBackwards, vec![], State { t_wake_ns: good(0).t_publish_ns + 1, ..good(0) }),
        (StateTimestampBackwards, vec![good(0)], State { t_publish_ns: 1, t_wake_ns: 0, ..good(1) }),
        (StateTimestampFuture, vec![], State { t_publish_ns: NOW + 1_000_000, ..good(0) }),
        (StateUnknownFlags, vec![], State { flags: 1 << 20, ..good(0) }),
        (StateReservedNonzero, vec![], State { _pad: 7, ..good(0) }),
        (StateCountersBackwards, vec![State { misses_total: 3, ..good(0) }], State { misses_total: 2, ..good(1) }),
    ];
    for (v, prev, s) in cases {
        let b = broken_by(&prev, s);
        assert!(b.has(v), "{} not caught: {b:?} for {s:?}", v.name());
    }
}

#[test]
fn a_stopped_run_may_end_early() {
    let mut prev: Vec<State> = (0..4).map(good).collect();
    let last = State { flags: state_flags::FINAL | state_flags::STOPPED, ..good(4) };
    assert!(broken_by(&prev, last).is_empty());
    prev.push(last);
}

#[test]
fn each_torque_rule_is_caught() {
    use Violation::*;
    let ok = |k| Torque { seq: k, t_receive_ns: 5, t_send_ns: 6, ..Default::default() };
    let mut c = TorqueChecker::new(10);
    assert!(c.check(&ok(0), Some(0), NOW).is_empty());
    assert!(c.check(&ok(0), Some(0), NOW).has(TorqueSeqDuplicate));
    assert!(c.check(&ok(10), None, NOW).has(TorqueSeqOutOfRange));
    assert!(c.check(&ok(3), Some(1), NOW).has(TorqueSeqAhead));
    assert!(c.check(&Torque { t_send_ns: 4, ..ok(1) }, None, NOW).has(TorqueTimestampBackwards));
    assert!(c.check(&Torque { t_send_ns: NOW * 2, ..ok(1) }, None, NOW).has(TorqueTimestampFuture));
    assert!(c.check(&Torque { flags: 1 << 9, ..ok(1) }, None, NOW).has(TorqueUnknownFlags));
    assert!(c.check(&ok(2), None, NOW).is_empty());
    assert!(c.check(&ok(1), None, NOW).has(TorqueSeqBackwards));
    // a NaN value is a rejected torque, not a violation
    assert!(c.check(&Torque { tau_l_nm: f64::NAN, ..ok(3) }, None, NOW).is_empty());
}

#[test]
fn each_status_rule_is_caught() {
    use Violation::*;
    let ok = |beat| Status {
        role: role::PLANT,
        phase: phase::RUNNING,
        pid: 9,
        contract_version: 1,
        beat,
        t_ns: 1,
        ..Default::default()
    };
    let mut c = StatusChecker::new(role::PLANT, 1);
    assert_eq!(c.check(&ok(1), NOW), Some(Broken::default()));
    assert_eq!(c.check(&ok(1), NOW), None, "a repeat is ignored");
    assert!(c.check(&Status { role: role::CONTROLLER, ..ok(2) }, NOW).unwrap().has(StatusWrongRole));
    assert!(c.check(&Status { contract_version: 2, ..ok(2) }, NOW).unwrap().has(StatusWrongVersion));
    assert!(c.check(&Status { phase: 99, ..ok(2) }, NOW).unwrap().has(StatusUnknownPhase));
    assert!(c.check(&Status { pid: 10, ..ok(2) }, NOW).unwrap().has(StatusPidChanged));
    assert!(c.check(&Status { t_ns: NOW * 2, ..ok(2) }, NOW).unwrap().has(StatusTimestampFuture));
    assert!(c.check(&Status { rt_flags: 1 << 30, ..ok(2) }, NOW).unwrap().has(StatusUnknownRtFlags));
    assert!(c.check(&Status { detail: 1, ..ok(0) }, NOW).unwrap().has(StatusBeatBackwards));
}

#[test]
fn the_log_keeps_the_first_example_and_counts_every_message() {
    let mut log = ViolationLog::default();
    let mut b = Broken::default();
    b.add(Violation::StateSeqGap);
    b.add(Violation::StateAbsurd);
    assert!(log.record(b, Some(4), 100, Example::State(good(4))));
    assert!(log.record(b, Some(9), 200, Example::State(good(9))));
    assert!(!log.record(Broken::default(), Some(1), 300, Example::None));
    assert_eq!(log.messages, 2);
    assert_eq!(log.count(Violation::StateSeqGap), 2);
    assert_eq!(log.entry(Violation::StateAbsurd).first_tick, Some(4));
    assert_eq!(log.entry(Violation::StateAbsurd).example, Example::State(good(4)));
    assert_eq!(log.iter().count(), 2);
}

#[test]
fn class_names_are_unique() {
    let mut names: Vec<_> = Violation::ALL.iter().map(|v| v.name()).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), Violation::ALL.len());
}

#[test]
fn a_refused_state_is_one_violation_not_also_a_gap_at_the_next() {
    // the case: a NaN pose is refused; the valid state after it must not count as a
    // skipped tick (it follows the refused seq), and the stream goes on without violations
    let mut c = StateChecker::new(shape());
    for k in 0..3 {
        assert!(c.check(&good(k), NOW).is_empty());
    }
    let nan = State { x_m: f64::NAN, ..good(3) };
    assert_eq!(c.check(&nan, NOW), Broken::only(Violation::StateNonFinite));
    for k in 4..=10 {
        assert!(c.check(&good(k), NOW).is_empty(), "tick {k} after a refused state");
    }
}

#[test]
fn a_refused_state_does_not_hide_a_real_gap_or_a_repeat() {
    let mut c = StateChecker::new(shape());
    assert!(c.check(&good(0), NOW).is_empty());
    assert!(!c.check(&State { y_m: f64::INFINITY, ..good(1) }, NOW).is_empty());
    // seq 1 again: a repeat of the refused state's seq is still a duplicate
    assert!(c.check(&good(1), NOW).has(Violation::StateSeqDuplicate));
    // and a real skip after it is still a gap
    assert!(c.check(&good(4), NOW).has(Violation::StateSeqGap));
}

#[test]
fn the_absurd_limits_are_the_ones_the_state_check_applies() {
    // just inside every limit: accepted; just outside one: absurd
    let inside = State {
        x_m: limits::POSITION_M,
        y_m: -limits::POSITION_M,
        u_mps: limits::SPEED_MPS,
        r_radps: -limits::YAW_RATE_RADPS,
        theta_rad: limits::HEADING_RAD,
        ..good(0)
    };
    assert!(StateChecker::new(shape()).check(&inside, NOW).is_empty());
    for outside in [
        State { x_m: limits::POSITION_M * 1.001, ..good(0) },
        State { ydot_mps: -limits::SPEED_MPS * 1.001, ..good(0) },
        State { r_radps: limits::YAW_RATE_RADPS * 1.001, ..good(0) },
    ] {
        assert_eq!(StateChecker::new(shape()).check(&outside, NOW), Broken::only(Violation::StateAbsurd));
    }
}
