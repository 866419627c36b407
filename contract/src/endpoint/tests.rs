//! The endpoint driven tick by tick on a virtual clock: a scripted controller (torques with
//! arrival times), a recording drive, no iceoryx2 and no sleeps.

use super::*;
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

const H: u64 = 1_000_000;
const D: u64 = 500_000;
const T0: u64 = 1_000_000_000;

#[derive(Default)]
struct World {
    now: u64,
    torques: VecDeque<(u64, Torque)>,
    commands: VecDeque<(u64, Command)>,
    states: Vec<State>,
    statuses: Vec<Status>,
    fail_sends: u32,
    /// Virtual time each clock read takes (a spinning loop must see time pass).
    ns_per_read: u64,
    torque_waits: u32,
    /// A flooding controller: this torque is waiting again at every read, for ever.
    flood: Option<Torque>,
    /// Reads of the flood (a read loop that never ends stops at FLOOD_GUARD, failing the test
    /// instead of hanging it).
    flood_reads: u64,
}

const FLOOD_GUARD: u64 = 1_000_000;
type Shared = Rc<RefCell<World>>;

struct VClock(Shared);
impl Clock for VClock {
    fn now_ns(&mut self) -> u64 {
        let mut w = self.0.borrow_mut();
        w.now += w.ns_per_read;
        w.now
    }
    fn sleep_until_ns(&mut self, t: u64) {
        let mut w = self.0.borrow_mut();
        w.now = w.now.max(t);
    }
}

struct VTransport(Shared);
impl PlantTransport for VTransport {
    fn send_state(&mut self, s: &State) -> bool {
        let mut w = self.0.borrow_mut();
        if w.fail_sends > 0 {
            w.fail_sends -= 1;
            return false;
        }
        w.states.push(*s);
        true
    }
    fn recv_torque(&mut self) -> Option<Torque> {
        let mut w = self.0.borrow_mut();
        if let Some(t) = w.flood.filter(|_| w.flood_reads < FLOOD_GUARD) {
            w.flood_reads += 1;
            return Some(t);
        }
        match w.torques.front() {
            Some(&(at, t)) if at <= w.now => {
                w.torques.pop_front();
                Some(t)
            }
            _ => None,
        }
    }
    fn recv_command(&mut self) -> Option<Command> {
        let mut w = self.0.borrow_mut();
        match w.commands.front() {
            Some(&(at, c)) if at <= w.now => {
                w.commands.pop_front();
                Some(c)
            }
            _ => None,
        }
    }
    fn send_status(&mut self, s: &Status) -> bool {
        self.0.borrow_mut().statuses.push(*s);
        true
    }
    fn arm_deadline(&mut self, _t_ns: u64) {}
    fn wait_torque_until(&mut self, t_ns: u64) {
        let mut w = self.0.borrow_mut();
        if w.flood.is_some() {
            // a flood wakes the plant at once, again and again; time still passes
            w.now = (w.now + 100_000).min(t_ns).max(w.now);
            return;
        }
        let next = w.torques.front().map_or(u64::MAX, |&(at, _)| at);
        w.now = next.min(t_ns).max(w.now);
    }
    fn wait_torque(&mut self, timeout_ns: u64) {
        let mut w = self.0.borrow_mut();
        w.torque_waits += 1;
        let next = w.torques.front().map_or(u64::MAX, |&(at, _)| at);
        w.now = next.max(w.now).min(w.now + timeout_ns);
    }
}

/// Records what it was asked to apply; rest when the last write was zero and braked.
#[derive(Default)]
struct RecDrive {
    writes: Vec<(u64, [f64; 2])>,
    brakes: Vec<u64>,
    fail_read_at: Option<u64>,
    /// From this tick on, `read` returns this feedback (a NaN, say) instead of a good one.
    bad_feedback_from: Option<(u64, Feedback)>,
    shutdowns: u32,
    /// Live injections applied (tick, kind); `refuse_inject` makes the drive a real one.
    injects: Vec<(u64, u32)>,
    /// How many writes the drive had seen when each injection came.
    writes_before_inject: Vec<usize>,
    refuse_inject: bool,
    /// The virtual time of every keep_alive call.
    keep_alives: Vec<u64>,
    /// From this tick on, `write` says it applied this torque (a NaN, say).
    bad_applied_from: Option<(u64, f64)>,
    /// A robot that never comes to rest (a wheel off the ground, a brake that does not hold).
    never_at_rest: bool,
    /// Brake ticks before it is at rest (0: the default, 3).
    rest_after: usize,
    /// The times `tick_time` gave; a time given and not yet taken by a read or keep_alive;
    /// the reads and keep_alives that came without one.
    told: Vec<u64>,
    told_pending: bool,
    untold: u32,
}
struct SharedDrive(Rc<RefCell<RecDrive>>, Shared);
impl SharedDrive {
    /// A read or keep_alive must come with the endpoint's time, given just before it.
    fn note_told(&mut self) {
        let mut d = self.0.borrow_mut();
        if !std::mem::take(&mut d.told_pending) {
            d.untold += 1;
        }
    }
}
impl Drive for SharedDrive {
    fn name(&self) -> &str {
        "recording"
    }
    fn tick_time(&mut self, now_ns: u64) {
        let mut d = self.0.borrow_mut();
        d.told.push(now_ns);
        d.told_pending = true;
    }
    fn read(&mut self, k: u64, _t: f64) -> Result<Feedback, DriveFault> {
        self.note_told();
        if self.0.borrow().fail_read_at.is_some_and(|f| k >= f) {
            return Err(DriveFault { code: 0x42, what: "encoder lost" });
        }
        if let Some((_, f)) = self.0.borrow().bad_feedback_from.filter(|(from, _)| k >= *from) {
            return Ok(f);
        }
        Ok(Feedback { x_m: k as f64, ..Default::default() })
    }
    fn write(&mut self, k: u64, _t: f64, w: [f64; 2]) -> Applied {
        self.0.borrow_mut().writes.push((k, w));
        if let Some((_, t)) = self.0.borrow().bad_applied_from.filter(|(from, _)| k >= *from) {
            return Applied { wheel_nm: [t, 0.0], saturated: false };
        }
        Applied { wheel_nm: w, saturated: false }
    }
    fn safe_stop(&mut self, k: u64, _t: f64) -> Applied {
        self.0.borrow_mut().brakes.push(k);
        Applied::default()
    }
    fn at_rest(&self) -> bool {
        let d = self.0.borrow();
        !d.never_at_rest && d.brakes.len() >= if d.rest_after == 0 { 3 } else { d.rest_after }
    }
    fn inject(&mut self, k: u64, t_s: f64, inj: &InjectCommand) -> bool {
        let mut d = self.0.borrow_mut();
        assert_eq!(t_s, k as f64 * 1e-3, "injected at the tick's own time");
        if d.refuse_inject {
            return false;
        }
        d.injects.push((k, inj.kind));
        let n = d.writes.len();
        d.writes_before_inject.push(n);
        true
    }
    fn shutdown(&mut self) {
        self.0.borrow_mut().shutdowns += 1;
    }
    fn keep_alive(&mut self) {
        self.note_told();
        let now = self.1.borrow().now;
        self.0.borrow_mut().keep_alives.push(now);
    }
}

struct Rig {
    world: Shared,
    drive: Rc<RefCell<RecDrive>>,
    ep: PlantEndpoint<SharedDrive, VClock, VTransport>,
}

fn cfg() -> PlantConfig {
    PlantConfig {
        h_ns: H,
        h_s: 1e-3,
        deadline_ns: D,
        max_torque_nm: 100.0,
        miss_policy: MissPolicy::Hold,
        watchdog_ticks: 5,
        lockstep: false,
        lockstep_timeout_ns: 3 * H,
        spin_ns: 0,
    }
}

fn rig(c: PlantConfig) -> Rig {
    let world: Shared = Rc::new(RefCell::new(World { now: T0 - 50_000_000, ..Default::default() }));
    let drive = Rc::new(RefCell::new(RecDrive::default()));
    let ep = PlantEndpoint::new(
        c,
        SharedDrive(drive.clone(), world.clone()),
        VClock(world.clone()),
        VTransport(world.clone()),
        Status { role: crate::payload::role::PLANT, ..Default::default() },
    );
    Rig { world, drive, ep }
}

fn tq(k: u64, v: f64) -> Torque {
    Torque {
        seq: k,
        tau_l_nm: v,
        tau_r_nm: -v,
        t_receive_ns: T0 + k * H + 10,
        t_send_ns: T0 + k * H + 20,
        ..Default::default()
    }
}

/// A controller answering every tick `k` in `ticks` 100 µs after t_k with τ = (k, −k).
fn answer(r: &Rig, ticks: impl Iterator<Item = u64>) {
    let mut w = r.world.borrow_mut();
    for k in ticks {
        w.torques.push_back((T0 + k * H + 100_000, tq(k, k as f64)));
    }
}

fn start(r: &mut Rig, n: u64) -> Summary {
    r.world
        .borrow_mut()
        .commands
        .push_front((0, Command { seq: 1, kind: command_kind::START, t0_ns: T0, ticks: n, ..Default::default() }));
    let stop = AtomicBool::new(false);
    let s = r.ep.wait_start(&stop).expect("START accepted");
    r.ep.run(s, &stop)
}

fn states(r: &Rig) -> Vec<State> {
    r.world.borrow().states.clone()
}

#[test]
fn on_time_torques_are_applied_over_their_tick_and_echoed() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    let s = start(&mut r, 10);
    let st = states(&r);
    assert_eq!(st.len(), 11);
    for (k, x) in st.iter().enumerate() {
        assert_eq!(x.seq, k as u64);
        assert_eq!(x.t_nominal_ns, T0 + k as u64 * H, "state k at t_k");
        assert!(x.t_wake_ns >= x.t_nominal_ns);
        if k > 0 {
            assert_eq!(x.prev_applied_wheel_nm, [(k - 1) as f64, -((k - 1) as f64)], "echo of τ_(k−1)");
            assert_eq!(x.flags & state_flags::PREV_MISSED, 0);
        }
    }
    assert_eq!(st[10].flags & state_flags::FINAL, state_flags::FINAL);
    assert_eq!(s.misses, 0);
    assert_eq!(r.drive.borrow().writes.len(), 10);
    assert!(s.violations.is_empty());
    assert_eq!(r.drive.borrow().shutdowns, 1);
}

#[test]
fn a_late_torque_is_never_applied_and_the_miss_policy_holds() {
    let mut r = rig(cfg());
    answer(&r, 0..3);
    // τ_3 arrives after t_3 + D: late; τ_4 on time
    r.world.borrow_mut().torques.push_back((T0 + 3 * H + D + 1, tq(3, 99.0)));
    answer(&r, 4..6);
    let s = start(&mut r, 6);
    let st = states(&r);
    assert_eq!(st[4].flags & state_flags::PREV_MISSED, state_flags::PREV_MISSED);
    assert_eq!(st[4].prev_applied_wheel_nm, [2.0, -2.0], "hold the last valid torque");
    assert_eq!(st[5].prev_applied_wheel_nm, [4.0, -4.0], "τ_3 is never applied to tick 4");
    assert!(r.drive.borrow().writes.iter().all(|(_, w)| w[0] != 99.0));
    assert_eq!((s.misses, s.late), (1, 1));
    assert_eq!(st[5].late_total, 1);
}

#[test]
fn zero_policy_applies_zero_on_a_miss() {
    let mut r = rig(PlantConfig { miss_policy: MissPolicy::Zero, ..cfg() });
    answer(&r, 0..2);
    answer(&r, 3..4);
    start(&mut r, 4);
    assert_eq!(states(&r)[3].prev_applied_wheel_nm, [0.0, 0.0]);
}

#[test]
fn invalid_torques_are_rejected_as_misses() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e9] {
        let mut r = rig(cfg());
        answer(&r, 0..1);
        r.world.borrow_mut().torques.push_back((T0 + H + 1000, tq(1, bad)));
        answer(&r, 2..3);
        let s = start(&mut r, 3);
        let st = states(&r);
        assert_eq!(st[2].flags & (state_flags::PREV_MISSED | state_flags::PREV_REJECTED), 3, "{bad}");
        assert_eq!(st[2].prev_applied_wheel_nm, [0.0, -0.0]);
        assert_eq!((s.rejected, s.misses), (1, 1));
        assert!(s.violations.is_empty(), "a rejected value is not a contract violation");
    }
}

/// Real-time: τ_k is taken (and the step integrated) as soon as it arrives, not at t_k + D; a
/// τ_k arriving after t_k + D is a miss, and is discarded as late at the next tick.
#[test]
fn a_torque_is_taken_on_arrival_and_the_deadline_still_bounds_it() {
    let mut r = rig(cfg());
    {
        let mut w = r.world.borrow_mut();
        w.torques.push_back((T0 + 30_000, tq(0, 1.0)));
        w.torques.push_back((T0 + H + D + 1, tq(1, 2.0)));
        w.torques.push_back((T0 + 2 * H + 10_000, tq(2, 3.0)));
    }
    let s = start(&mut r, 3);
    let st = states(&r);
    assert_eq!(s.misses, 1);
    assert_eq!(s.late, 1, "τ_1 came after t_1 + D");
    assert_eq!(st[1].prev_applied_wheel_nm, [1.0, -1.0]);
    assert_eq!(st[2].flags & state_flags::PREV_MISSED, state_flags::PREV_MISSED);
    assert_eq!(st[2].prev_applied_wheel_nm, [1.0, -1.0], "hold: τ_0 again");
    assert_eq!(st[3].prev_applied_wheel_nm, [3.0, -3.0]);
    assert!(r.drive.borrow().writes.iter().any(|&(k, w)| k == 0 && w == [1.0, -1.0]));
}

#[test]
fn duplicated_and_future_torques_are_violations_and_safe_stop() {
    for (extra, class) in [(tq(1, 5.0), Violation::TorqueSeqDuplicate), (tq(7, 5.0), Violation::TorqueSeqAhead)] {
        let mut r = rig(cfg());
        answer(&r, 0..2);
        r.world.borrow_mut().torques.push_back((T0 + H + 200_000, extra));
        answer(&r, 2..6);
        let s = start(&mut r, 6);
        assert_eq!(s.violations.count(class), 1, "{}", class.name());
        let st = states(&r);
        // τ_1 was taken on arrival (t_1 + 100 µs); the extra torque after it is screened at
        // the next tick's drain, which safe-stops there
        assert_eq!(st[2].flags & state_flags::SAFE_STOP, 0);
        assert!(st[3].flags & state_flags::SAFE_STOP != 0);
        assert!(st[3].flags & state_flags::PEER_VIOLATION != 0);
        assert!(matches!(s.safe_stop, Some((2, SafeStopCause::PeerViolation(_)))));
        assert_eq!(r.ep.status().detail, detail::PEER_VIOLATION);
    }
}

#[test]
fn out_of_order_torque_is_a_violation() {
    let mut r = rig(cfg());
    answer(&r, 0..3);
    // τ_1 again after τ_2: backwards
    r.world.borrow_mut().torques.push_back((T0 + 3 * H + 100_000, tq(1, 5.0)));
    answer(&r, 3..5);
    let s = start(&mut r, 5);
    assert_eq!(s.violations.count(Violation::TorqueSeqBackwards), 1);
}

#[test]
fn missing_torques_trip_the_watchdog() {
    let mut r = rig(cfg());
    answer(&r, 0..2);
    let s = start(&mut r, 20);
    // ticks 2..6 missing: 5 misses (watchdog_ticks) then safe-stop from tick 6 on
    assert_eq!(s.misses, 5);
    assert!(matches!(s.safe_stop, Some((6, SafeStopCause::Watchdog))));
    let st = states(&r);
    assert!(st[7].flags & state_flags::SAFE_STOP != 0);
    assert!(st.last().unwrap().flags & state_flags::AT_REST != 0);
    assert_eq!(r.drive.borrow().brakes.first(), Some(&7));
}

#[test]
fn safe_stop_command_brakes_and_stop_ends_the_run_early() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    {
        let mut w = r.world.borrow_mut();
        w.commands.push_back((T0 + 3 * H + 1, Command { seq: 2, kind: command_kind::SAFE_STOP, ..Default::default() }));
        w.commands.push_back((T0 + 7 * H + 1, Command { seq: 3, kind: command_kind::STOP, ..Default::default() }));
    }
    let s = start(&mut r, 10);
    let st = states(&r);
    assert_eq!(st.len(), 9, "STOP seen at t_8 ends the run with state 8");
    let last = st.last().unwrap();
    assert_eq!(last.seq, 8);
    assert_eq!(last.flags & (state_flags::FINAL | state_flags::STOPPED), state_flags::FINAL | state_flags::STOPPED);
    assert!(st[4].flags & state_flags::SAFE_STOP != 0);
    assert_eq!(s.misses, 0, "torques ignored during safe-stop are not misses");
    assert!(s.stopped_early);
    assert_eq!(r.drive.borrow().brakes, vec![4, 5, 6, 7]);
    assert_eq!(s.late, 0);
}

#[test]
fn lockstep_waits_for_each_torque_and_counts_a_timeout_as_a_miss() {
    let mut r = rig(PlantConfig { lockstep: true, ..cfg() });
    {
        let mut w = r.world.borrow_mut();
        // τ_0, τ_1 at once; τ_2 never; τ_3 just after the wait for τ_2 gave up (3 ms)
        // (each arrives after its state: a torque ahead of its state would be a violation)
        let at = |k, v| Torque { t_receive_ns: 0, t_send_ns: 0, ..tq(k, v) };
        let t_start = w.now;
        w.torques.push_back((t_start, at(0, 0.0)));
        w.torques.push_back((t_start + 1, at(1, 1.0)));
        w.torques.push_back((t_start + 3 * H + 2, at(3, 3.0)));
    }
    let s = start(&mut r, 4);
    let st = states(&r);
    assert!(st.iter().all(|x| x.t_nominal_ns == 0));
    assert_eq!(s.misses, 1, "τ_2 timed out");
    assert!(s.violations.is_empty());
    assert_eq!(st[3].flags & state_flags::PREV_MISSED, state_flags::PREV_MISSED);
    assert_eq!(st[4].flags & state_flags::PREV_MISSED, 0, "τ_3 waited for and applied");
    assert_eq!(st[4].prev_applied_wheel_nm, [3.0, -3.0]);
}

#[test]
fn lockstep_spin_takes_a_torque_inside_its_budget_and_falls_back_to_the_event_wait() {
    const SPIN: u64 = 50_000;
    let mut r = rig(PlantConfig { lockstep: true, spin_ns: SPIN, ..cfg() });
    let t_start = {
        let mut w = r.world.borrow_mut();
        w.ns_per_read = 100;
        w.now
    };
    // τ_0 20 µs after the run begins (inside the spin), τ_1 far beyond it (the fallback wait)
    let at = |k, v| Torque { t_receive_ns: 0, t_send_ns: 0, ..tq(k, v) };
    {
        let mut w = r.world.borrow_mut();
        w.torques.push_back((t_start + 20_000, at(0, 1.0)));
        w.torques.push_back((t_start + 2 * H, at(1, 2.0)));
    }
    let s = start(&mut r, 2);
    let st = states(&r);
    assert_eq!(s.misses, 0);
    assert_eq!(st[1].prev_applied_wheel_nm, [1.0, -1.0]);
    assert_eq!(st[2].prev_applied_wheel_nm, [2.0, -2.0]);
    assert_eq!(r.world.borrow().torque_waits, 1, "τ_0 taken by the spin, τ_1 (after it) by one event wait");
    // the spin never outlasts the lockstep timeout: a torque that never comes is a miss
    let mut r = rig(PlantConfig { lockstep: true, spin_ns: 10 * H, ..cfg() });
    r.world.borrow_mut().ns_per_read = 1_000;
    let s = start(&mut r, 1);
    assert_eq!(s.misses, 1);
}

#[test]
fn a_drive_whose_read_fails_safe_stops_with_its_code() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    r.drive.borrow_mut().fail_read_at = Some(4);
    let s = start(&mut r, 10);
    let st = states(&r);
    assert!(st[4].flags & state_flags::DRIVE_FAULT != 0 && st[4].flags & state_flags::SAFE_STOP != 0);
    assert_eq!(st[4].x_m, 3.0, "the last good feedback is published");
    assert!(matches!(s.safe_stop, Some((4, SafeStopCause::DriveFault(DriveFault { code: 0x42, .. })))));
    assert_eq!(r.ep.status().detail, detail::DRIVE_FAULT_BASE | 0x42);
    assert!(st.last().unwrap().flags & state_flags::DRIVE_FAULT != 0);
}

/// The watchdog safe-stops first; the drive fails while braking. The safe-stop keeps its first
/// tick and cause, and the status names the drive's fault (it outranks the watchdog), so the
/// supervisor can report both.
#[test]
fn a_drive_fault_after_a_watchdog_safe_stop_is_still_named() {
    let mut r = rig(cfg());
    answer(&r, 0..2);
    r.drive.borrow_mut().fail_read_at = Some(9);
    let s = start(&mut r, 20);
    assert!(matches!(s.safe_stop, Some((6, SafeStopCause::Watchdog))));
    let st = states(&r);
    assert!(st[8].flags & state_flags::DRIVE_FAULT == 0 && st[9].flags & state_flags::DRIVE_FAULT != 0);
    assert_eq!(r.ep.status().detail, detail::DRIVE_FAULT_BASE | 0x42);
}

#[test]
fn ready_is_beaten_until_start_and_a_bad_start_is_refused() {
    let mut r = rig(cfg());
    {
        let mut w = r.world.borrow_mut();
        let at = T0 - 30_000_000;
        // t_0 two seconds ahead: refused; then N = 0: refused; then a good one
        w.commands.push_back((
            at,
            Command { seq: 1, kind: command_kind::START, t0_ns: T0 + 2_000_000_000, ticks: 5, ..Default::default() },
        ));
        w.commands
            .push_back((at, Command { seq: 2, kind: command_kind::START, t0_ns: T0, ticks: 0, ..Default::default() }));
        // N so large that t_0 + N·h does not fit a u64: refused (the tick times would overflow)
        w.commands.push_back((
            at,
            Command { seq: 3, kind: command_kind::START, t0_ns: T0, ticks: u64::MAX / 2, ..Default::default() },
        ));
        w.commands.push_back((at, Command { seq: 4, kind: 77, ..Default::default() }));
        w.commands.push_back((
            at + 5_000_000,
            Command { seq: 5, kind: command_kind::START, t0_ns: T0, ticks: 5, ..Default::default() },
        ));
    }
    let stop = AtomicBool::new(false);
    let s = r.ep.wait_start(&stop).expect("the good START");
    assert_eq!(s, Start { t0_ns: T0, ticks: 5 });
    let w = r.world.borrow();
    let ready: Vec<_> = w.statuses.iter().filter(|x| x.phase == phase::READY).collect();
    assert!(ready.len() >= 3, "READY beaten while waiting");
    assert!(ready.windows(2).all(|p| p[1].t_ns - p[0].t_ns <= timing::READY_PERIOD_MAX_NS));
    drop(w);
    let v = r.ep.violations;
    assert_eq!(v.count(Violation::CommandBadStart), 3);
    assert_eq!(v.count(Violation::CommandUnknownKind), 1);
}

#[test]
fn stop_before_start_ends_without_running() {
    let mut r = rig(cfg());
    r.world.borrow_mut().commands.push_back((0, Command { seq: 1, kind: command_kind::STOP, ..Default::default() }));
    assert!(r.ep.wait_start(&AtomicBool::new(false)).is_none());
    assert!(r.world.borrow().states.is_empty());
}

#[test]
fn a_failed_state_send_is_retried_and_counted() {
    let mut r = rig(cfg());
    answer(&r, 0..3);
    r.world.borrow_mut().fail_sends = 1;
    let s = start(&mut r, 3);
    assert_eq!(s.send_failures, 1);
    assert_eq!(states(&r).len(), 4, "the retry delivered state 0");
}

#[test]
fn a_fault_code_says_which_axis_and_what() {
    let c = fault_code(3, fault_kind::AXIS_ERROR, 0x200u32.trailing_zeros());
    assert_eq!(c >> 10, 3);
    let d = describe_fault(c);
    assert!(d.starts_with("axis 3:") && d.contains("0x200"), "{d}");
    assert!(describe_fault(fault_code(2, fault_kind::FEEDBACK_SILENT, 0)).contains("axis 2: feedback silent"));
    assert_eq!(
        describe_fault(fault_code(1, fault_kind::FEEDBACK_STALE, stale::FROZEN)),
        "axis 1: encoder estimates stale (frozen while the wheel moves)"
    );
    assert!(describe_fault(fault_code(1, fault_kind::AXIS_STATE, 1)).contains("state 1"));
    // a bus's fault names the bus, never an axis on it
    let b = bus_fault_code(fault_kind::BUS_BACKLOG, 1);
    assert!(is_bus_fault(b) && !is_bus_fault(fault_code(1, fault_kind::BUS_BACKLOG, 1)));
    assert!(describe_fault(b).starts_with("bus 1: a backlog on the host side"), "{}", describe_fault(b));
    assert_eq!(
        describe_fault(bus_fault_code(fault_kind::ADAPTER_REFUSED, 0)),
        "bus 0: its CAN adapter refuses frames (BEL), sustained"
    );
    // out-of-range parts are masked, never spill into the neighbour field
    assert_eq!(fault_code(64 + 5, 1, 999) >> 10, 5);
    assert_eq!(fault_code(0, 1, 999) & 0x3F, 63);
}

/// A live injection takes effect at the tick it names (its state flagged INJECTED, the drive
/// told before the step that ends at that tick); a late one at the next tick it can reach; one while another is pending, one
/// with bad arguments (also a violation) and one a real drive cannot apply are refused.
#[test]
fn inject_takes_effect_at_its_tick_and_refusals_are_flagged() {
    let inj = |k: u64| InjectCommand {
        k,
        kind: crate::payload::inject_kind::FORCE,
        for_s: Some(0.5),
        ramp_s: 0.05,
        values: [20.0, 0.0, 0.0],
    };
    let mut r = rig(cfg());
    answer(&r, 0..20);
    {
        let mut w = r.world.borrow_mut();
        w.commands.push_back((T0 + H + 1, inj(5).to_command(2)));
        // a second while the first waits: refused at tick 3
        w.commands.push_back((T0 + 2 * H + 1, inj(6).to_command(3)));
        // late: asks for tick 2, seen at tick 9
        w.commands.push_back((T0 + 8 * H + 1, inj(2).to_command(4)));
        // bad arguments: kind 9
        let mut bad = inj(12).to_command(5);
        bad.args[0] = 9.0;
        w.commands.push_back((T0 + 10 * H + 1, bad));
    }
    let s = start(&mut r, 20);
    let st = states(&r);
    let flagged = |f: u32| st.iter().filter(|x| x.flags & f != 0).map(|x| x.seq).collect::<Vec<_>>();
    // the late one, seen at tick 9, goes in for tick 10
    assert_eq!(flagged(state_flags::INJECTED), vec![5, 10]);
    assert_eq!(flagged(state_flags::INJECT_REFUSED), vec![3, 11]);
    assert_eq!(r.drive.borrow().injects, vec![(5, crate::payload::inject_kind::FORCE), (10, 1)]);
    // the drive heard of each before the step that ends at its tick: after writes 0…j−2, before
    // write j−1
    assert_eq!(r.drive.borrow().writes_before_inject, vec![4, 9]);
    assert_eq!(s.violations.iter().map(|(v, _)| v.name()).collect::<Vec<_>>(), vec!["command_bad_inject"]);

    // a drive that cannot push the robot refuses: flagged, nothing applied
    let mut r = rig(cfg());
    r.drive.borrow_mut().refuse_inject = true;
    answer(&r, 0..6);
    r.world.borrow_mut().commands.push_back((T0 + H + 1, inj(3).to_command(2)));
    start(&mut r, 6);
    let st = states(&r);
    assert_eq!(st[3].flags & (state_flags::INJECTED | state_flags::INJECT_REFUSED), state_flags::INJECT_REFUSED);
}

#[test]
fn inject_command_round_trips_and_checks_every_argument() {
    use crate::payload::{inject_kind, BadInject};
    let i = InjectCommand { k: 7, kind: inject_kind::SLIP, for_s: None, ramp_s: 0.0, values: [0.1, -0.2, 0.0] };
    assert_eq!(InjectCommand::from_command(&i.to_command(1)), Ok(i));
    let with = |n: usize, v: f64| {
        let mut c = i.to_command(1);
        c.args[n] = v;
        InjectCommand::from_command(&c)
    };
    assert_eq!(with(0, 0.0), Err(BadInject::Kind(0)));
    assert_eq!(with(0, 1.5), Err(BadInject::Kind(1)));
    assert_eq!(with(0, f64::NAN), Err(BadInject::Kind(u32::MAX)));
    assert_eq!(with(1, -1.0), Err(BadInject::Duration));
    assert_eq!(with(1, f64::INFINITY), Err(BadInject::Duration));
    assert_eq!(with(2, f64::NAN), Err(BadInject::Ramp));
    assert_eq!(with(4, 1e7), Err(BadInject::Values));
    assert_eq!(with(5, f64::NAN), Err(BadInject::Values));
}

/// What a drive reads is judged before it reaches a state: a NaN, an infinity or an absurd
/// value is a drive fault of the whole drive (the simulated one included), the last good
/// feedback is published, and no published state carries the bad value.
#[test]
fn a_drive_that_reads_nan_or_absurd_values_is_a_drive_fault_and_never_published() {
    let cases = [
        (Feedback { x_m: f64::NAN, ..Default::default() }, "x_m NaN"),
        (Feedback { r_radps: f64::NEG_INFINITY, ..Default::default() }, "r_radps infinite"),
        (Feedback { u_mps: 2e3, ..Default::default() }, "u_mps out of any physical range"),
        (Feedback { disturbance: [0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0], ..Default::default() }, "disturbance NaN"),
    ];
    for (bad, words) in cases {
        let mut r = rig(cfg());
        answer(&r, 0..10);
        r.drive.borrow_mut().bad_feedback_from = Some((5, bad));
        let s = start(&mut r, 10);
        let st = states(&r);
        let Some((5, SafeStopCause::DriveFault(f))) = s.safe_stop else { panic!("{words}: {:?}", s.safe_stop) };
        assert_eq!(usize::from(f.code >> 10), WHOLE_DRIVE);
        assert_eq!(describe_fault(f.code), format!("drive feedback: {words}"));
        assert_eq!(r.ep.status().detail, detail::DRIVE_FAULT_BASE | u32::from(f.code));
        assert!(st[5].flags & state_flags::DRIVE_FAULT != 0 && st[5].flags & state_flags::SAFE_STOP != 0);
        assert_eq!(st[5].x_m, 4.0, "{words}: the last good feedback is published");
        let mut checker = crate::check::StateChecker::new(crate::check::RunShape {
            ticks: 10,
            h_ns: H,
            t0_ns: None,
            max_torque_nm: 1e9,
        });
        for x in &st {
            let b = checker.check(&State { t_nominal_ns: 0, t_wake_ns: 0, t_publish_ns: 0, ..*x }, u64::MAX / 2);
            assert!(!b.has(crate::check::Violation::StateNonFinite) && !b.has(crate::check::Violation::StateAbsurd));
        }
    }
}

#[test]
fn a_feedback_fault_names_the_quantity_and_how() {
    let c = fault_code(1, fault_kind::FEEDBACK_INVALID, invalid::detail(invalid::ENCODER_VELOCITY, invalid::NAN));
    assert_eq!(describe_fault(c), "axis 1: encoder estimate (velocity) NaN");
    let c =
        fault_code(2, fault_kind::FEEDBACK_INVALID, invalid::detail(invalid::ENCODER_POSITION, invalid::OUT_OF_RANGE));
    assert_eq!(describe_fault(c), "axis 2: encoder estimate (position) out of any physical range");
    assert!(judge_feedback(&Feedback::default()).is_none());
}

mod lead;
mod stop;

/// A controller that publishes as fast as the plant reads (here: a torque waiting at every
/// read, for ever) cannot keep the plant from its ticks: each drain takes at most DRAIN_MAX,
/// the plant keeps its schedule, publishes every state and the final one (issue 33).
#[test]
fn a_flooding_controller_never_stops_the_plants_clock() {
    let mut r = rig(cfg());
    r.world.borrow_mut().flood = Some(tq(0, 1.0));
    start(&mut r, 20);
    let st = states(&r);
    assert_eq!(st.len(), 21, "every state and the final one");
    assert_eq!(st[20].flags & state_flags::FINAL, state_flags::FINAL);
    let reads = r.world.borrow().flood_reads;
    assert!(reads < FLOOD_GUARD, "a drain read the flood until the guard: {reads}");
    // at most DRAIN_MAX a drain, a few drains a tick (one per wake-up before the deadline)
    assert!(reads <= 21 * 8 * DRAIN_MAX as u64, "{reads} reads for 21 ticks");
}

/// The endpoint gives the drive its clock's time before every read and keep_alive
/// ([`Drive::tick_time`]): a tick's read gets the tick's wake time, the one its state carries.
#[test]
fn the_drive_is_told_the_endpoint_s_time_before_every_read_and_keep_alive() {
    let mut r = rig(cfg());
    answer(&r, 0..10);
    start(&mut r, 10);
    let d = r.drive.borrow();
    assert_eq!(d.untold, 0, "a read or keep_alive without the endpoint's time");
    assert!(!d.keep_alives.is_empty());
    let wakes: Vec<u64> = states(&r).iter().map(|s| s.t_wake_ns).collect();
    // the ticks' reads in a row (the READY beats before them, the braking to rest after)
    assert!(
        d.told.windows(wakes.len()).any(|w| w == &wakes[..]),
        "each tick's read at its wake time: {:?} in {:?}",
        wakes,
        d.told
    );
}
