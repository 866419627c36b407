//! The controller endpoint on a virtual clock: states and commands delivered at given times, a
//! recording law, no iceoryx2 and no sleeps.

use super::*;
use crate::payload::{command_kind, Command};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

const H: u64 = 1_000_000;
const T0: u64 = 1_000_000_000;

/// What the endpoint sees, keyed to virtual time.
#[derive(Default)]
struct World {
    now: u64,
    states: VecDeque<(u64, State)>,
    commands: VecDeque<(u64, Command)>,
    torques: Vec<Torque>,
    statuses: Vec<Status>,
    fail_sends: u32,
    /// A wait that starts in [from, until) returns no earlier than until (the process not
    /// scheduled meanwhile).
    asleep: (u64, u64),
}

#[derive(Clone, Default)]
struct Shared(Rc<RefCell<World>>);

impl Clock for Shared {
    fn now_ns(&mut self) -> u64 {
        self.0.borrow().now
    }
    fn sleep_until_ns(&mut self, t_ns: u64) {
        let mut w = self.0.borrow_mut();
        w.now = w.now.max(t_ns);
    }
}

impl ControllerTransport for Shared {
    /// Time moves to the next delivery, or by the timeout.
    fn wait_state(&mut self, timeout_ns: u64) {
        let mut w = self.0.borrow_mut();
        let next = w.states.front().map(|s| s.0).into_iter().chain(w.commands.front().map(|c| c.0)).min();
        let until = w.now + timeout_ns;
        let woke = next.map_or(until, |n| n.clamp(w.now, until));
        let (from, until) = w.asleep;
        w.now = if (from..until).contains(&w.now) { woke.max(until) } else { woke };
    }
    fn recv_state(&mut self) -> Option<State> {
        let mut w = self.0.borrow_mut();
        // buffer 1: the newest that has arrived
        let mut newest = None;
        while w.states.front().is_some_and(|s| s.0 <= w.now) {
            newest = w.states.pop_front().map(|s| s.1);
        }
        newest
    }
    fn recv_command(&mut self) -> Option<Command> {
        let mut w = self.0.borrow_mut();
        if w.commands.front().is_some_and(|c| c.0 <= w.now) {
            return w.commands.pop_front().map(|c| c.1);
        }
        None
    }
    fn send_torque(&mut self, t: &Torque) -> bool {
        let mut w = self.0.borrow_mut();
        if w.fail_sends > 0 {
            w.fail_sends -= 1;
            return false;
        }
        w.torques.push(*t);
        true
    }
    fn send_status(&mut self, s: &Status) -> bool {
        self.0.borrow_mut().statuses.push(*s);
        true
    }
}

/// τ = (k, −k); refuses to answer the ticks in `drop`.
#[derive(Default)]
struct Law {
    seen: Rc<RefCell<Vec<u64>>>,
    drop: Vec<u64>,
}

impl ControlLaw for Law {
    fn id(&self) -> u32 {
        7
    }
    fn step(&mut self, s: &State) -> Option<LawOutput> {
        self.seen.borrow_mut().push(s.seq);
        (!self.drop.contains(&s.seq)).then_some(LawOutput {
            wheel_nm: [s.seq as f64, -(s.seq as f64)],
            sigma: [0.5, 0.25],
            flags: 0,
        })
    }
}

fn cfg() -> ControllerConfig {
    ControllerConfig {
        h_ns: H,
        max_torque_nm: 100.0,
        spin_ns: 0,
        busy_poll: false,
        give_up_ns: timing::CONTROLLER_GIVE_UP_NS,
    }
}

fn state(k: u64, n: u64) -> State {
    let t = T0 + k * H;
    State {
        seq: k,
        t_nominal_ns: t,
        t_wake_ns: t + 10,
        t_publish_ns: t + 20,
        t_s: k as f64 * 1e-3,
        flags: if k == n { state_flags::FINAL } else { 0 },
        ..Default::default()
    }
}

fn cmd(kind: u32, ticks: u64) -> Command {
    Command { kind, t0_ns: T0, ticks, ..Default::default() }
}

struct Rig {
    w: Shared,
    seen: Rc<RefCell<Vec<u64>>>,
    ep: ControllerEndpoint<Law, Shared, Shared>,
}

fn rig(drop: Vec<u64>) -> Rig {
    let w = Shared::default();
    let law = Law { drop, ..Default::default() };
    let seen = law.seen.clone();
    let ep = ControllerEndpoint::new(
        cfg(),
        law,
        w.clone(),
        w.clone(),
        Status { role: crate::payload::role::CONTROLLER, ..Default::default() },
    );
    Rig { w, seen, ep }
}

impl Rig {
    fn start(&self, n: u64) {
        self.w.0.borrow_mut().commands.push_back((T0 - 20 * H, cmd(command_kind::START, n)));
    }
    /// States 0..=n at their ticks (n FINAL).
    fn states(&self, ks: impl IntoIterator<Item = u64>, n: u64) {
        let mut w = self.w.0.borrow_mut();
        for k in ks {
            w.states.push_back((T0 + k * H + 50, state(k, n)));
        }
    }
    fn run(&mut self) -> ControllerSummary {
        self.ep.run(&AtomicBool::new(false))
    }
    fn torques(&self) -> Vec<Torque> {
        self.w.0.borrow().torques.clone()
    }
}

#[test]
fn each_state_is_answered_once_with_its_seq_and_final_ends_the_run() {
    let mut r = rig(vec![]);
    r.start(10);
    r.states(0..=10, 10);
    let s = r.run();
    assert_eq!(s.ending, Ending::Final);
    let t = r.torques();
    assert_eq!(t.iter().map(|t| t.seq).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>());
    assert!(t.iter().all(|t| t.tau_l_nm == t.seq as f64 && t.controller_id == 7 && t.sigma == [0.5, 0.25]));
    assert!(t.iter().all(|t| t.t_send_ns >= t.t_receive_ns), "timestamps on the controller's clock, in order");
    assert_eq!(s.answered, 10);
    assert!(s.violations.is_empty());
    let st = r.w.0.borrow().statuses.clone();
    assert_eq!(st.first().unwrap().phase, phase::READY);
    assert_eq!(st.last().unwrap().phase, phase::DONE);
}

#[test]
fn a_nan_or_absurd_state_is_refused_never_fed_to_the_law_and_reported() {
    let mut r = rig(vec![]);
    r.start(10);
    r.states(0..=10, 10);
    {
        let mut w = r.w.0.borrow_mut();
        w.states[3].1.x_m = f64::NAN;
        w.states[5].1.u_mps = 1e6;
    }
    let s = r.run();
    assert_eq!(s.ending, Ending::Final);
    assert!(!r.seen.borrow().contains(&3) && !r.seen.borrow().contains(&5), "the law never saw them");
    assert!(r.torques().iter().all(|t| t.seq != 3 && t.seq != 5), "no torque for a refused state");
    assert_eq!(s.violations.count(Violation::StateNonFinite), 1);
    assert_eq!(s.violations.count(Violation::StateAbsurd), 1);
    assert_eq!(s.violations.count(Violation::StateSeqGap), 0, "one cause, counted once");
    assert_eq!(r.ep.status().detail, detail::PEER_VIOLATION);
    assert_eq!(s.answered, 8);
}

#[test]
fn a_repeated_or_backward_state_is_not_answered_twice() {
    let mut r = rig(vec![]);
    r.start(10);
    r.states([0, 1, 2, 2, 1, 3], 10);
    r.w.0.borrow_mut().states.push_back((T0 + 20 * H, state(10, 10)));
    // each delivery at its own time, so the buffer of 1 keeps them all
    for (i, s) in r.w.0.borrow_mut().states.iter_mut().enumerate() {
        s.0 = T0 + i as u64 * H;
    }
    let s = r.run();
    assert_eq!(r.torques().iter().map(|t| t.seq).collect::<Vec<_>>(), [0, 1, 2, 3]);
    assert_eq!(s.violations.count(Violation::StateSeqDuplicate), 1);
    assert_eq!(s.violations.count(Violation::StateSeqBackwards), 1);
}

#[test]
fn skipped_states_are_not_a_violation_at_the_controller() {
    // a controller that fell behind keeps only the newest: it answers the present
    let mut r = rig(vec![]);
    r.start(10);
    r.states([0, 1, 4, 5, 10], 10);
    let s = r.run();
    assert_eq!(r.torques().iter().map(|t| t.seq).collect::<Vec<_>>(), [0, 1, 4, 5]);
    assert!(s.violations.is_empty());
}

#[test]
fn a_final_at_the_wrong_tick_is_refused_and_the_run_goes_on() {
    let mut r = rig(vec![]);
    r.start(10);
    r.states(0..5, 10);
    r.w.0.borrow_mut().states.push_back((T0 + 5 * H + 50, State { flags: state_flags::FINAL, ..state(5, 10) }));
    r.states(6..=10, 10);
    let s = r.run();
    assert_eq!(s.ending, Ending::Final);
    assert_eq!(s.violations.count(Violation::FinalWrongTick), 1);
    assert_eq!(r.torques().len(), 9, "every tick but the bad FINAL's");
}

#[test]
fn stop_ends_the_run_safe_stop_does_not() {
    let mut r = rig(vec![]);
    r.start(100);
    r.states(0..50, 100);
    {
        let mut w = r.w.0.borrow_mut();
        w.commands.push_back((T0 + 10 * H, cmd(command_kind::SAFE_STOP, 0)));
        w.commands.push_back((T0 + 30 * H + 10, cmd(command_kind::STOP, 0)));
    }
    let s = r.run();
    assert_eq!(s.ending, Ending::Stopped);
    assert_eq!(r.torques().last().unwrap().seq, 29, "answered through the safe-stop, up to STOP");
}

/// A controller not scheduled for three ticks wakes to find STOP and newer states waiting: it
/// reads the command before answering the newest state (it answers nothing after STOP).
#[test]
fn a_controller_that_fell_behind_reads_stop_before_it_answers() {
    let mut r = rig(vec![]);
    r.start(100);
    r.states(0..50, 100);
    {
        let mut w = r.w.0.borrow_mut();
        w.commands.push_back((T0 + 30 * H + 10, cmd(command_kind::STOP, 0)));
        // asleep from tick 29's answer to tick 33's delivery
        w.asleep = (T0 + 29 * H + 50, T0 + 33 * H + 60);
    }
    let s = r.run();
    assert_eq!(s.ending, Ending::Stopped);
    assert_eq!(r.torques().last().unwrap().seq, 29, "nothing answered after STOP: {:?}", r.torques().last());
}

/// Across a link START may come late (or be lost): the states before it are answered, still
/// checked (a NaN is refused), and the run goes on when START comes.
#[test]
fn states_before_start_are_answered_and_still_checked() {
    let mut r = rig(vec![]);
    r.states(0..3, 10);
    r.w.0.borrow_mut().states[1].1.y_m = f64::NAN;
    r.w.0.borrow_mut().commands.push_back((T0 + 5 * H, cmd(command_kind::START, 10)));
    r.states(5..=10, 10);
    let s = r.run();
    assert_eq!(s.before_start, 3);
    assert_eq!(r.torques().iter().map(|t| t.seq).collect::<Vec<_>>(), [0, 2, 5, 6, 7, 8, 9]);
    assert_eq!(s.violations.count(Violation::StateNonFinite), 1);
    assert_eq!(s.ending, Ending::Final);
}

#[test]
fn a_bad_or_second_start_and_an_unknown_command_are_violations() {
    let mut r = rig(vec![]);
    r.start(10);
    {
        let mut w = r.w.0.borrow_mut();
        w.commands.push_back((T0 - 10 * H, cmd(command_kind::START, 10)));
        w.commands.push_back((T0 - 5 * H, cmd(99, 0)));
    }
    r.states(0..=10, 10);
    let s = r.run();
    assert_eq!(s.violations.count(Violation::CommandBadStart), 1);
    assert_eq!(s.violations.count(Violation::CommandUnknownKind), 1);
    assert_eq!(s.ending, Ending::Final);
}

#[test]
fn a_plant_gone_silent_after_start_ends_the_run_within_the_bound() {
    let mut r = rig(vec![]);
    r.start(1000);
    r.states(0..10, 1000);
    let s = r.run();
    assert_eq!(s.ending, Ending::PlantSilent);
    let now = r.w.0.borrow().now;
    let last = T0 + 9 * H + 50;
    assert!(now > last + timing::CONTROLLER_GIVE_UP_NS);
    assert!(now <= last + timing::CONTROLLER_GIVE_UP_NS + timing::CONTROLLER_WAIT_NS);
}

#[test]
fn without_start_it_waits_beating_ready_and_ends_on_the_stop_flag() {
    let mut r = rig(vec![]);
    r.w.0.borrow_mut().commands.push_back((T0 + 30 * timing::CONTROLLER_GIVE_UP_NS, cmd(command_kind::STOP, 0)));
    let s = r.run();
    assert_eq!(s.ending, Ending::Stopped, "no give-up before START: READY may last");
    let beats = r.w.0.borrow().statuses.iter().filter(|s| s.phase == phase::READY).count();
    assert!(beats > 100, "READY beaten while waiting: {beats}");
    let stop = AtomicBool::new(true);
    let mut r = rig(vec![]);
    assert_eq!(r.ep.run(&stop).ending, Ending::Interrupted);
}

#[test]
fn a_law_that_declines_sends_nothing_and_a_failed_send_is_counted() {
    let mut r = rig(vec![4, 5]);
    r.start(10);
    r.states(0..=10, 10);
    r.w.0.borrow_mut().fail_sends = 1;
    let s = r.run();
    let seqs: Vec<u64> = r.torques().iter().map(|t| t.seq).collect();
    assert_eq!(seqs, [1, 2, 3, 6, 7, 8, 9], "0 failed to send; 4, 5 declined by the law");
    assert_eq!(s.send_failures, 1);
    assert_eq!(s.answered, 10);
}

#[test]
fn heartbeats_run_while_answering() {
    let mut r = rig(vec![]);
    r.start(500);
    r.states(0..=500, 500);
    r.run();
    let running = r.w.0.borrow().statuses.iter().filter(|s| s.phase == phase::RUNNING).count() as u64;
    // 0.5 s of answering at one beat per HEARTBEAT_PERIOD (100 ms): 5, give or take the phase
    assert!((4..=6).contains(&running), "{running} RUNNING beats");
}
