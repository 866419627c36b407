//! Property tests of collection and reporting under arbitrary peer messages: whatever the peers
//! send, nothing panics, every message is either used or counted as a violation, and only
//! checked states reach the report.

use super::*;
use crate::output::report::{self, RunInfo};
use proptest::prelude::*;

const N: u64 = 40;
const H: u64 = 1_000_000;
const T0: u64 = 5_000_000_000;

fn shape() -> RunShape {
    RunShape { ticks: N, h_ns: H, t0_ns: Some(T0), max_torque_nm: 1000.0 }
}

/// Any 64-bit pattern as an f64, plus the interesting ones more often.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(1e300), -10.0..10.0f64, any::<u64>().prop_map(f64::from_bits),]
}

/// A seq that is often near the run and sometimes anything at all.
fn any_seq() -> impl Strategy<Value = u64> {
    prop_oneof![0..=N + 2, Just(1_000_000_000_000u64), any::<u64>()]
}

fn any_state() -> impl Strategy<Value = State> {
    (any_seq(), any::<u64>(), any::<u32>(), proptest::array::uniform8(any_f64()), any::<bool>()).prop_map(
        |(seq, ts, flags, f, plausible)| {
            let mut s = State {
                seq,
                t_nominal_ns: ts,
                t_wake_ns: ts,
                t_publish_ns: ts,
                t_s: f[0],
                x_m: f[1],
                y_m: f[2],
                theta_rad: f[3],
                flags,
                prev_applied_wheel_nm: [f[4], f[5]],
                misses_total: ts % 7,
                ..Default::default()
            };
            if plausible {
                // a well-formed state for its seq, so the stream also exercises the used path
                let k = seq.min(N);
                let t_nom = T0 + k * H;
                s = State {
                    seq: k,
                    t_nominal_ns: t_nom,
                    t_wake_ns: t_nom,
                    t_publish_ns: t_nom + 1,
                    t_s: k as f64 * 1e-3,
                    x_m: f[1].clamp(-5.0, 5.0).max(-5.0),
                    flags: if k == N { state_flags::FINAL } else { flags & state_flags::PREV_MISSED },
                    ..Default::default()
                };
                if !s.x_m.is_finite() {
                    s.x_m = 0.0;
                }
            }
            s
        },
    )
}

fn any_torque() -> impl Strategy<Value = Torque> {
    (any_seq(), any_f64(), any_f64(), any::<u64>(), any::<u64>(), any::<u32>()).prop_map(|(seq, l, r, a, b, flags)| {
        Torque {
            seq,
            tau_l_nm: l,
            tau_r_nm: r,
            t_receive_ns: a % (2 * T0),
            t_send_ns: b % (2 * T0),
            flags,
            ..Default::default()
        }
    })
}

fn any_status() -> impl Strategy<Value = Status> {
    (0u32..5, 0u32..8, any::<u32>(), 0u32..3, 0u64..20, any::<u64>(), any::<u32>()).prop_map(
        |(role, phase, pid, contract_version, beat, t_ns, rt_flags)| Status {
            role,
            phase,
            pid: pid % 3,
            contract_version,
            beat,
            t_ns: t_ns % (2 * T0),
            rt_flags: rt_flags % 64,
            ..Default::default()
        },
    )
}

#[derive(Debug, Clone)]
enum Msg {
    State(State),
    Torque(Torque),
    Status(bool, Status),
}

fn any_msg() -> impl Strategy<Value = Msg> {
    prop_oneof![
        4 => any_state().prop_map(Msg::State),
        3 => any_torque().prop_map(Msg::Torque),
        1 => (any::<bool>(), any_status()).prop_map(|(p, s)| Msg::Status(p, s)),
    ]
}

fn scenario() -> common::scenario::Scenario {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/u-shape.toml");
    let mut s = common::scenario::Scenario::load(&p).expect("u-shape");
    s.sim.duration_s = N as f64 * 1e-3;
    s
}

fn collected(scn: &common::scenario::Scenario) -> Collected {
    let an = crate::run::analyse::Analysis::new(scn, false, H, 0);
    Collected::new(shape(), Seen::default(), Seen::default(), an)
}

fn info(scn: &common::scenario::Scenario) -> RunInfo {
    RunInfo {
        run_id: "prop".into(),
        scenario_file: "u-shape".into(),
        controller: common::control::ControllerKind::FppNftsmc,
        controller_attached: false,
        lockstep: false,
        deadline_ns: H / 2,
        h_ns: H,
        initial: scn.initial.pose,
        miss_policy: scn.rig.miss_policy,
        pids: report::Pids { supervisor: 1, plant: None, controller: None },
        t0_ns: T0,
        loss: None,
        interrupted: false,
        escalated: None,
        drive_fault_at_s: None,
        faults: Vec::new(),
        stale_runs_cleaned: Vec::new(),
        residue: Vec::new(),
        exit_plant: None,
        exit_controller: None,
        status_plant: None,
        status_controller: None,
        rt_supervisor: None,
        command_send_retries: 0,
        recording: None,
        plant_fault_detail: None,
        remote_controller: None,
        run_end: None,
        link: None,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_peer_messages_never_panic_and_are_used_or_counted(
        msgs in proptest::collection::vec(any_msg(), 0..120),
        now_offset in 0u64..10_000_000_000,
    ) {
        let scn = scenario();
        let mut col = collected(&scn);
        let now = T0 + now_offset;
        let (mut st, mut tq, mut stat_used, mut stat_seen) = (0u64, 0u64, 0u64, 0u64);
        for m in &msgs {
            match m {
                Msg::State(s) => { st += 1; col.ingest_state(*s, now); }
                Msg::Torque(t) => { tq += 1; col.ingest_torque(*t, now); }
                Msg::Status(p, s) => {
                    let before = col.status_tally.received;
                    stat_used += u64::from(col.ingest_status(*p, *s, now));
                    stat_seen += col.status_tally.received - before;
                }
            }
        }
        // every message is used or counted as violating (repeated statuses excepted: ignored)
        prop_assert_eq!(col.state_tally.received, st);
        prop_assert_eq!(col.state_tally.used + col.state_tally.violating, st);
        prop_assert_eq!(col.torque_tally.used + col.torque_tally.violating, tq);
        prop_assert_eq!(col.status_tally.received, stat_seen);
        prop_assert_eq!(col.status_tally.used, stat_used);
        let violating = col.state_tally.violating + col.torque_tally.violating + col.status_tally.violating;
        prop_assert_eq!(col.violations.messages, violating);
        col.finish();
        // only checked states reach the analysis: every sample is finite and within [0, N)
        prop_assert!(col.analysis.has_rows());
        for smp in &col.analysis.series.samples {
            prop_assert!(smp.z[0].is_finite() && smp.t_s.is_finite());
        }
        for (i, t) in col.analysis.series.ticks.iter().enumerate() {
            prop_assert_eq!(t.k, i);
        }
        prop_assert!(col.cycles() <= N);
        prop_assert_eq!(col.analysis.ticks, col.cycles());
        // the report builds, sized by the scenario only
        let rep = report::build(&scn, &info(&scn), &col);
        prop_assert!(rep.timing.cycles <= N);
        prop_assert_eq!(rep.contract_violations.is_empty(), violating == 0);
        if violating > 0 {
            prop_assert_eq!(rep.exit_code, crate::exit::CONTRACT_VIOLATION);
        }
        let _ = crate::output::present::text(&serde_json::to_value(&rep).unwrap());
    }
}

#[test]
fn a_final_at_seq_1e12_is_refused_and_named() {
    let mut col = collected(&scenario());
    let good = |k: u64| State {
        seq: k,
        t_nominal_ns: T0 + k * H,
        t_wake_ns: T0 + k * H,
        t_publish_ns: T0 + k * H,
        t_s: k as f64 * 1e-3,
        ..Default::default()
    };
    for k in 0..5 {
        assert!(col.ingest_state(good(k), T0 + 10 * H));
    }
    let bad = State { seq: 1_000_000_000_000, flags: state_flags::FINAL, ..good(5) };
    assert!(!col.ingest_state(bad, T0 + 10 * H));
    assert!(col.final_state.is_none());
    assert_eq!(col.cycles(), 4);
    let v = crate::output::violations::reports(&col.violations);
    let names: Vec<_> = v.iter().map(|r| r.class).collect();
    assert!(names.contains(&"state_seq_out_of_range") && names.contains(&"final_wrong_tick"), "{names:?}");
    assert_eq!(v[0].first_tick, Some(1_000_000_000_000));
}

/// The plant's watchdog safe-stops at tick 10 (a stall); its drive fails while braking at tick
/// 20. The outcome is the drive fault, named by the code the plant's status carries, and the
/// watchdog's safe-stop before it is reported too. A drive fault that is itself the first
/// safe-stop reports no watchdog.
#[test]
fn a_drive_fault_after_the_plant_watchdog_reports_both() {
    use contract::endpoint::{bus_fault_code, fault_kind};
    let scn = scenario();
    for (stop_at, fault_at) in [(10u64, 20u64), (20, 20)] {
        let mut col = collected(&scn);
        for k in 0..=N {
            let mut flags = if k == N { state_flags::FINAL } else { 0 };
            flags |= if k >= stop_at { state_flags::SAFE_STOP } else { 0 };
            flags |= if k >= fault_at { state_flags::DRIVE_FAULT } else { 0 };
            let s = State {
                seq: k,
                t_nominal_ns: T0 + k * H,
                t_wake_ns: T0 + k * H,
                t_publish_ns: T0 + k * H,
                t_s: k as f64 * 1e-3,
                flags,
                ..Default::default()
            };
            assert!(col.ingest_state(s, T0 + k * H + 1));
        }
        col.finish();
        let mut inf = info(&scn);
        inf.drive_fault_at_s = Some(fault_at as f64 * 1e-3);
        inf.plant_fault_detail =
            Some(contract::detail::DRIVE_FAULT_BASE | u32::from(bus_fault_code(fault_kind::BUS_ERROR, 1)));
        let rep = report::build(&scn, &inf, &col);
        assert_eq!(rep.outcome, "drive_fault");
        assert_eq!(rep.exit_code, crate::exit::DRIVE_FAULT);
        let what = &rep.drive_fault.as_ref().unwrap().what;
        assert!(what.starts_with("bus 1: bus error"), "{what}");
        // the report's times are ticks': tick k is the one whose step ended in state k+1
        let want = (stop_at < fault_at).then_some((stop_at - 1) as f64 * 1e-3);
        assert_eq!(rep.plant_watchdog_safe_stop_at_s, want, "safe-stop at {stop_at}, fault at {fault_at}");
    }
}
