//! The controller role of `conform`: plays the plant and the supervisor against a controller
//! that is already running, and judges every controller-side rule of docs/contract.md ("What a
//! controller must do") from the torques and statuses that come back.
//!
//! The played plant is the scenario's robot (common's plant model, its disturbances, the hold
//! miss policy), one state per tick on an absolute clock. The `run` phase breaks the plant's
//! side on purpose three times, a quarter into the run: state k_nan has x = NaN, state
//! k_nan + 50 a speed of 10⁴ m/s (finite, absurd), and tick k_nan + 100 is left out (no state).
//! The `stop` phase sends SAFE_STOP a quarter in, STOP 200 ticks later, and goes on publishing
//! ordinary states for 100 ticks after STOP (a controller that ignores STOP answers them).
//!
//! Every torque is judged when it arrives, against what was published by then: a seq above the
//! newest state sent is "ahead" (a wrong seq); the left-out tick, the NaN and the absurd state,
//! and the FINAL state must never be answered; a seq answered before is a duplicate.

use super::{rule, timing_rule, Args, Commander, Rule};
use common::plant::{tick_time, Plant};
use common::scenario::Scenario;
use contract::ipc::{self, Heartbeat, Services};
use contract::names::{self, service as s};
use contract::rt::{now_ns, sleep_until_ns};
use contract::{command_kind, detail, phase, role, state_flags, timing, torque_flags, State, Torque};
use iceoryx2::service::port_factory::PortFactory;

/// How long a state broken on purpose stays the newest before the next one [ns].
const HOLD_NS: u64 = 50_000_000;

/// The ticks the played run breaks on purpose, or commands at.
#[derive(Clone, Copy)]
struct Plan {
    n: u64,
    h_ns: u64,
    d_ns: u64,
    /// run phase: x = NaN / |u| absurd / no state at all
    k_nan: Option<u64>,
    k_absurd: Option<u64>,
    k_skip: Option<u64>,
    /// stop phase: SAFE_STOP, STOP, and the FINAL|STOPPED state
    k_safe: Option<u64>,
    k_stop: Option<u64>,
    /// The tick of the last state (FINAL).
    last: u64,
}

impl Plan {
    fn new(scn: &Scenario, stop_phase: bool) -> anyhow::Result<Plan> {
        let n = scn.ticks();
        anyhow::ensure!(n >= 800, "--duration gives {n} ticks: conform --role controller needs at least 800");
        let q = n / 4;
        let h_ns = (scn.sim.step_s * 1e9).round() as u64;
        let (d_ns, on) = (scn.deadline_ns(), |b: bool, k| b.then_some(k));
        Ok(Plan {
            n,
            h_ns,
            d_ns,
            k_nan: on(!stop_phase, q),
            k_absurd: on(!stop_phase, q + 50),
            k_skip: on(!stop_phase, q + 100),
            k_safe: on(stop_phase, q),
            k_stop: on(stop_phase, q + 200),
            last: if stop_phase { q + 301 } else { n },
        })
    }
}

/// What came back.
#[derive(Default)]
struct Seen {
    /// Torques per seq (valid answers), sized by our own N.
    answers: Vec<u8>,
    answered: u64,
    valid_sent: u64,
    ahead: u64,
    first_ahead: Option<(u64, Option<u64>)>,
    unsent: u64,
    nan_answered: u64,
    absurd_answered: u64,
    final_answered: u64,
    duplicates: u64,
    first_duplicate: Option<u64>,
    timestamps_bad: u64,
    flags_bad: u64,
    /// State publish → torque taken, of first answers [ns].
    latency_ns: Vec<u64>,
    after_safe: u64,
    after_stop: u64,
    status: Option<contract::Status>,
    ready_before_start: u64,
    other_before_start: u64,
    started: bool,
    last_status_ns: Option<u64>,
    longest_status_gap_ns: u64,
    peer_violation_detail: bool,
    done_ns: Option<u64>,
    done_before_stop: bool,
    stop_sent_ns: Option<u64>,
}

/// The played plant and supervisor.
struct Play {
    _node: ipc::IpcNode,
    plant_hb: Heartbeat,
    sup_hb: Heartbeat,
    cmd: Commander,
    state: ipc::Pub<State>,
    state_notify: ipc::Notifier,
    torque: ipc::Sub<Torque>,
    torque_listen: ipc::Listener,
    status: ipc::Sub<contract::Status>,
    plan: Plan,
    seen: Seen,
    /// Seq of the newest state published.
    newest: Option<u64>,
    /// The highest seq of any torque so far.
    highest_torque: Option<u64>,
    /// Torques taken since the newest state went out.
    received_since_publish: u64,
    /// The valid torque for the current tick, if it came.
    pending: Option<[f64; 2]>,
    current: u64,
    max_torque_nm: f64,
}

/// One phase against one run of the controller.
pub(super) fn phase(a: &Args, scn: &Scenario, stop_phase: bool, rules: &mut Vec<Rule>) -> anyhow::Result<()> {
    let plan = Plan::new(scn, stop_phase)?;
    let mut p = Play::connect(a, plan, scn.rig.max_torque_nm)?;
    p.run(scn);
    verdicts(&mut p.seen, &plan, stop_phase, rules);
    Ok(())
}

impl Play {
    fn connect(a: &Args, plan: Plan, max_torque_nm: f64) -> anyhow::Result<Play> {
        let node = ipc::node(&a.run_id, names::node_name::SUPERVISOR)?;
        let svc = Services::open(&node, "supervisor conform")?;
        let mut p = Play {
            plant_hb: Heartbeat::new(&svc.status_plant, role::PLANT, s::STATUS_PLANT)?,
            sup_hb: Heartbeat::new(&svc.status_supervisor, role::SUPERVISOR, s::STATUS_SUPERVISOR)?,
            cmd: Commander::open(&svc)?,
            state: ipc::publisher(&svc.state, s::STATE)?,
            state_notify: ipc::notifier(&svc.state_event, s::STATE_EVENT)?,
            torque: ipc::subscriber(&svc.torque, names::MONITOR_BUFFER, s::TORQUE)?,
            torque_listen: ipc::listener(&svc.torque_event, s::TORQUE_EVENT)?,
            status: ipc::subscriber(&svc.status_controller, 64, s::STATUS_CONTROLLER)?,
            _node: node,
            seen: Seen { answers: vec![0; plan.n as usize + 1], ..Default::default() },
            plan,
            newest: None,
            highest_torque: None,
            received_since_publish: 0,
            pending: None,
            current: 0,
            max_torque_nm,
        };
        let give_up = now_ns() + a.connect_timeout_ms * 1_000_000;
        loop {
            p.plant_hb.beat(phase::READY);
            p.sup_hb.beat(phase::READY);
            p.statuses(now_ns());
            let ready = p.seen.status.is_some_and(|s| s.phase == phase::READY);
            if ready
                && svc.torque.dynamic_config().number_of_publishers() >= 1
                && svc.state.dynamic_config().number_of_subscribers() >= 1
            {
                return Ok(p);
            }
            super::refused(&a.run_id)?;
            anyhow::ensure!(
                now_ns() < give_up,
                "no controller announced READY (with its torque publisher and state subscriber) on run `{}` within {} ms",
                a.run_id,
                a.connect_timeout_ms
            );
            sleep_until_ns(now_ns() + 1_000_000);
        }
    }

    fn command(&mut self, kind: u32, t0_ns: u64, ticks: u64) {
        self.cmd.send(kind, t0_ns, ticks);
    }

    fn statuses(&mut self, now: u64) {
        let o = &mut self.seen;
        while let Some(st) = ipc::receive(&self.status) {
            if let Some(l) = o.last_status_ns.filter(|_| o.started && o.done_ns.is_none()) {
                o.longest_status_gap_ns = o.longest_status_gap_ns.max(now.saturating_sub(l));
            }
            o.last_status_ns = Some(now);
            if !o.started {
                if st.phase == phase::READY {
                    o.ready_before_start += 1;
                } else {
                    o.other_before_start += 1;
                }
            }
            o.peer_violation_detail |= st.detail == detail::PEER_VIOLATION;
            if st.phase == phase::DONE && o.done_ns.is_none() {
                o.done_ns = Some(now);
                o.done_before_stop = o.stop_sent_ns.is_none() && self.newest != Some(self.plan.last);
            }
            o.status = Some(st);
        }
    }

    /// Takes and judges every torque that has arrived.
    fn torques(&mut self, now: u64, published_ns: u64) {
        while let Some(t) = ipc::receive(&self.torque) {
            let o = &mut self.seen;
            if t.t_send_ns < t.t_receive_ns {
                o.timestamps_bad += 1;
            }
            if t.flags & !torque_flags::KNOWN != 0 {
                o.flags_bad += 1;
            }
            let plan = &self.plan;
            let k = t.seq;
            self.highest_torque = self.highest_torque.max(Some(k));
            self.received_since_publish += 1;
            // what the stop rules count is any torque, whatever its seq says of its state
            if plan.k_safe.is_some_and(|s| k >= s + 10) && plan.k_stop.is_some_and(|s| k < s) {
                o.after_safe += 1;
            }
            if plan.k_stop.is_some_and(|s| k >= s + 2) {
                o.after_stop += 1;
            }
            if self.newest.is_none_or(|n| k > n) {
                o.ahead += 1;
                o.first_ahead.get_or_insert((k, self.newest));
            } else if Some(k) == plan.k_skip {
                o.unsent += 1;
            } else if Some(k) == plan.k_nan {
                o.nan_answered += 1;
            } else if Some(k) == plan.k_absurd {
                o.absurd_answered += 1;
            } else if k == plan.last {
                o.final_answered += 1;
            } else if let Some(slot) = o.answers.get_mut(k as usize).filter(|c| **c > 0) {
                *slot = slot.saturating_add(1);
                o.duplicates += 1;
                o.first_duplicate.get_or_insert(k);
            } else if let Some(slot) = o.answers.get_mut(k as usize) {
                *slot = 1;
                o.answered += 1;
                if k == self.current && plan.k_stop.is_none_or(|s| k < s) {
                    o.latency_ns.push(now.saturating_sub(published_ns));
                    let ok = [t.tau_l_nm, t.tau_r_nm].iter().all(|v| v.is_finite() && v.abs() <= self.max_torque_nm);
                    self.pending = ok.then_some([t.tau_l_nm, t.tau_r_nm]);
                }
            }
        }
    }

    /// Before a state the judgement depends on: waits (at most 50 ms) until the newest state
    /// has an answer — a torque with its seq or above, taken after it went out — and the
    /// torques have then been quiet for 2 ms, so that a late answer is judged as what it
    /// answers, not as an answer to the state about to go out (a controller that answers k−1
    /// with seq k, say, on a loaded machine).
    fn settle(&mut self, published_ns: u64) {
        let until = now_ns() + 50_000_000;
        let mut quiet = None;
        while now_ns() < until {
            let before = self.received_since_publish;
            ipc::wait(&self.torque_listen, std::time::Duration::from_micros(500));
            self.torques(now_ns(), published_ns);
            let answered = self.received_since_publish > 0 && self.highest_torque >= self.newest;
            if !answered || self.received_since_publish != before {
                quiet = None;
            } else if now_ns() >= *quiet.get_or_insert(now_ns() + 2_000_000) {
                return;
            }
        }
    }

    /// Takes the torques until τ_k is there or the deadline passes; a state broken on purpose
    /// stays the newest for HOLD_NS instead (a controller that keeps only the newest state
    /// cannot skip it on a slow wake-up). Returns what the schedule moves on by.
    fn await_torque(&mut self, k: u64, t_k: u64, published_ns: u64) -> u64 {
        let plan = self.plan;
        let hold = [plan.k_nan, plan.k_absurd].contains(&Some(k));
        let deadline = t_k + if hold { HOLD_NS } else { plan.d_ns };
        while (hold || self.pending.is_none()) && now_ns() < deadline {
            ipc::wait(&self.torque_listen, std::time::Duration::from_nanos(deadline.saturating_sub(now_ns())));
            self.torques(now_ns(), published_ns);
        }
        if hold {
            HOLD_NS
        } else {
            0
        }
    }

    fn run(&mut self, scn: &Scenario) {
        let plan = self.plan;
        let h_s = scn.sim.step_s;
        let dist = &scn.disturbance;
        let mut robot = Plant::new(scn.robot, scn.initial.pose, scn.sim.plant_substeps);
        let mut st = State::default();
        let (mut held, mut safe, mut next_flags) = ([0.0; 2], false, 0u32);
        let t0 = now_ns() + timing::START_LEAD_NS;
        self.command(command_kind::START, t0, plan.n);
        self.seen.started = true;
        self.plant_hb.beat(phase::RUNNING);
        self.sup_hb.beat(phase::RUNNING);
        let mut next_beat = now_ns() + timing::HEARTBEAT_PERIOD_NS;
        // the schedule moves on by what `settle` and a hold took (the controller cannot judge
        // t_nominal: it does not know t_0's clock)
        let mut shift_ns = 0;
        for k in 0..=plan.last {
            let mut t_k = t0 + shift_ns + k * plan.h_ns;
            sleep_until_ns(t_k);
            let wake = now_ns();
            self.torques(wake, st.t_publish_ns);
            self.statuses(wake);
            if Some(k) == plan.k_safe {
                self.command(command_kind::SAFE_STOP, 0, 0);
                safe = true;
            }
            if Some(k) == plan.k_stop {
                self.command(command_kind::STOP, 0, 0);
                self.seen.stop_sent_ns = Some(now_ns());
            }
            self.current = k;
            self.pending = None;
            let t_s = tick_time(k, h_s);
            let m = robot.measure(common::plant::DisturbanceSource::skid_mps(dist, t_s));
            let z = robot.state();
            st.seq = k;
            (st.t_nominal_ns, st.t_wake_ns, st.t_s) = (t_k, wake, t_s);
            (st.x_m, st.y_m, st.xdot_mps, st.ydot_mps, st.theta_rad) = (m.pos.x, m.pos.y, m.vel.x, m.vel.y, m.theta);
            (st.u_mps, st.r_radps) = (z[3], z[4]);
            st.flags = next_flags | if safe { state_flags::SAFE_STOP } else { 0 };
            if safe && z[3] == 0.0 && z[4] == 0.0 {
                st.flags |= state_flags::AT_REST;
            }
            if k == plan.last {
                st.flags |= state_flags::FINAL | if k < plan.n { state_flags::STOPPED } else { 0 };
            }
            if [plan.k_nan, plan.k_absurd, plan.k_skip.map(|s| s + 1), Some(plan.last)].contains(&Some(k)) {
                self.settle(st.t_publish_ns);
                let late = now_ns().saturating_sub(t_k);
                (shift_ns, t_k) = (shift_ns + late, t_k + late);
            }
            let mut out = st;
            if Some(k) == plan.k_nan {
                out.x_m = f64::NAN;
            } else if Some(k) == plan.k_absurd {
                out.u_mps = 1e4;
            } else if st.flags & state_flags::FINAL == 0 && plan.k_stop.is_none_or(|s| k < s) {
                // a state the controller must answer (after STOP it must not)
                self.seen.valid_sent += 1;
            }
            out.t_publish_ns = now_ns();
            st.t_publish_ns = out.t_publish_ns;
            if Some(k) != plan.k_skip && ipc::send(&self.state, out).is_ok() {
                ipc::notify(&self.state_notify);
                self.newest = Some(k);
                self.received_since_publish = 0;
            }
            if k == plan.last {
                break;
            }
            // τ_k until the deadline; then the hold policy, or the brake
            shift_ns += self.await_torque(k, t_k, st.t_publish_ns);
            next_flags = 0;
            if safe {
                robot.brake_step(h_s, timing::BRAKE_DECEL_MPS2, timing::BRAKE_ALPHA_RADPS2);
                st.prev_applied_wheel_nm = [0.0; 2];
            } else {
                let tau = self.pending.unwrap_or_else(|| {
                    next_flags = state_flags::PREV_MISSED;
                    st.misses_total += 1;
                    held
                });
                held = tau;
                st.prev_applied_wheel_nm = robot.step(t_s, h_s, tau, dist).applied_wheel_nm;
            }
            if now_ns() >= next_beat {
                next_beat += timing::HEARTBEAT_PERIOD_NS;
                self.plant_hb.status.last_seq = k;
                self.plant_hb.beat(if safe { phase::SAFE_STOP } else { phase::RUNNING });
                self.sup_hb.beat(phase::RUNNING);
            }
        }
        self.await_done(st.t_publish_ns);
    }

    /// DONE within a second of the end (FINAL, or STOP), reading what still comes.
    fn await_done(&mut self, t_publish_ns: u64) {
        let until = now_ns() + 1_000_000_000;
        while self.seen.done_ns.is_none() && now_ns() < until {
            sleep_until_ns(now_ns() + 2_000_000);
            self.torques(now_ns(), t_publish_ns);
            self.statuses(now_ns());
        }
        self.plant_hb.beat(phase::DONE);
        self.sup_hb.beat(phase::DONE);
    }
}

fn p99(v: &mut [u64]) -> u64 {
    v.sort_unstable();
    v.get(((v.len().max(1) - 1) as f64 * 0.99).round() as usize).copied().unwrap_or(0)
}

fn verdicts(o: &mut Seen, plan: &Plan, stop_phase: bool, rules: &mut Vec<Rule>) {
    let st = o.status.unwrap_or_default();
    rule(
        rules,
        "status: role and version",
        st.role == role::CONTROLLER && st.contract_version == contract::CONTRACT_VERSION,
        format!("role {} v{}", role::name(st.role), st.contract_version),
        format!("controller v{}", contract::CONTRACT_VERSION),
    );
    rule(
        rules,
        "READY until START",
        o.ready_before_start >= 1 && o.other_before_start == 0,
        format!("{} READY, {} other statuses before START", o.ready_before_start, o.other_before_start),
        "≥ 1 READY, nothing else",
    );
    let ahead = match o.first_ahead {
        Some((k, Some(n))) => format!(", first: seq {k} while the newest state was {n}"),
        Some((k, None)) => format!(", first: seq {k} before any state"),
        None => String::new(),
    };
    rule(
        rules,
        "answers state k with seq k",
        o.ahead == 0 && o.answered > 0,
        format!("{} states answered, {} torques ahead of the newest state{ahead}", o.answered, o.ahead),
        "every torque's seq a state sent",
    );
    rule(
        rules,
        "never answers twice",
        o.duplicates == 0,
        format!(
            "{} duplicate torques{}",
            o.duplicates,
            o.first_duplicate.map_or(String::new(), |k| format!(", first seq {k}"))
        ),
        "0",
    );
    rule(
        rules,
        "torque timestamps and flags",
        o.timestamps_bad == 0 && o.flags_bad == 0,
        format!("{} with t_send < t_receive, {} with unknown flags", o.timestamps_bad, o.flags_bad),
        "0 and 0",
    );
    if stop_phase {
        stop_rules(o, rules);
    } else {
        run_rules(o, plan, rules);
    }
    let lat = p99(&mut o.latency_ns);
    let share = o.latency_ns.len() as f64 / o.valid_sent.max(1) as f64;
    timing_rule(
        rules,
        "answers before the deadline",
        share >= 0.99 && lat <= plan.d_ns,
        format!("{:.1} % in time, p99 {:.1} µs after publish", share * 100.0, lat as f64 / 1e3),
        format!("≥ 99 %, p99 ≤ D = {} µs", plan.d_ns / 1000),
    );
    timing_rule(
        rules,
        "heartbeat period",
        o.longest_status_gap_ns <= 2 * timing::HEARTBEAT_PERIOD_NS,
        format!("longest gap {:.1} ms", o.longest_status_gap_ns as f64 / 1e6),
        format!("≤ {} ms", 2 * timing::HEARTBEAT_PERIOD_NS / 1_000_000),
    );
    rule(rules, "status DONE at the end", o.done_ns.is_some(), yes(o.done_ns.is_some()).to_string(), "DONE within 1 s");
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

/// The rules of the `stop` phase: SAFE_STOP goes on, STOP ends.
fn stop_rules(o: &Seen, rules: &mut Vec<Rule>) {
    rule(
        rules,
        "SAFE_STOP does not end the run",
        o.after_safe > 0 && !o.done_before_stop,
        format!("{} torques during safe-stop, DONE before STOP: {}", o.after_safe, yes(o.done_before_stop)),
        "answers go on, no DONE",
    );
    let done_after = o.done_ns.zip(o.stop_sent_ns).map(|(d, s)| d.saturating_sub(s));
    rule(
        rules,
        "STOP honoured",
        o.after_stop == 0 && done_after.is_some_and(|d| d <= 1_000_000_000),
        format!(
            "{} torques from 2 ticks after STOP, DONE {}",
            o.after_stop,
            done_after.map_or("never".into(), |d| format!("{:.1} ms after STOP", d as f64 / 1e6))
        ),
        "none, DONE ≤ 1 s",
    );
}

/// The rules of the `run` phase: the states broken on purpose, and FINAL.
fn run_rules(o: &Seen, plan: &Plan, rules: &mut Vec<Rule>) {
    rule(
        rules,
        "never answers a state it was not sent",
        o.unsent == 0,
        format!("{} torques for tick {} (left out)", o.unsent, plan.k_skip.unwrap_or(0)),
        "0",
    );
    rule(
        rules,
        "non-finite state refused",
        o.nan_answered == 0 && o.peer_violation_detail,
        format!(
            "{} torques for state {} (x = NaN), status detail peer violation: {}",
            o.nan_answered,
            plan.k_nan.unwrap_or(0),
            yes(o.peer_violation_detail)
        ),
        "not answered, detail 2",
    );
    rule(
        rules,
        "absurd state refused",
        o.absurd_answered == 0,
        format!("{} torques for state {} (u = 1e4 m/s)", o.absurd_answered, plan.k_absurd.unwrap_or(0)),
        "not answered",
    );
    rule(
        rules,
        "FINAL ends the run",
        o.final_answered == 0 && o.done_ns.is_some(),
        format!("{} torques for FINAL, DONE: {}", o.final_answered, yes(o.done_ns.is_some())),
        "not answered, then DONE",
    );
}
