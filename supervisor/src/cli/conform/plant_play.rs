//! The played run of `conform`: START, answer every state as the controller, break the
//! controller's side on purpose once (late, NaN), command SAFE_STOP and STOP in the stop phase,
//! and judge each rule from the states that come back.

use super::{rule, timing_rule, Args, Phase, Rule};
use common::control::{Controller, Measurement};
use common::scenario::Scenario;
use common::sim::build_controller;
use contract::check::{RunShape, StateChecker};
use contract::ipc;
use contract::rt::{now_ns, sleep_until_ns};
use contract::{command_kind, phase, state_flags, timing, State, Torque};
use nalgebra::Vector2;

/// What the played run observed.
#[derive(Default)]
struct Seen {
    violations: u64,
    first_violation: Option<&'static str>,
    start_ok: Option<bool>,
    lockstep: bool,
    publish_late_ns: Vec<u64>,
    early: u64,
    echo_checked: u64,
    echo_bad: u64,
    echo_worst: f64,
    late_flagged: Option<bool>,
    late_applied: bool,
    late_counted: Option<bool>,
    /// `late_total` of state late_k+1: the late torque must raise it by the end of the run
    late_base: Option<u64>,
    nan_rejected: Option<bool>,
    safe_sent_k: Option<u64>,
    safe_seen_k: Option<u64>,
    rest_limit_ticks: u64,
    rest_seen_k: Option<u64>,
    stop_sent_k: Option<u64>,
    final_state: Option<State>,
    done: bool,
}

fn pct(v: &mut [u64], q: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    v[((v.len() - 1) as f64 * q).round() as usize]
}

impl Phase {
    pub(in crate::cli::conform) fn play(&mut self, a: &Args, scn: &Scenario, stop_phase: bool, rules: &mut Vec<Rule>) {
        let h_ns = (scn.sim.step_s * 1e9).round() as u64;
        let n = scn.ticks();
        let traj = scn.trajectory.build();
        let mut ctrl = build_controller(scn, a.controller);
        let late_k = n / 4;
        // the NaN torque must reach the plant before its deadline to be judged; a scheduler
        // stall that makes it late (or skips its state) moves the test 20 ticks on, 5 times
        let mut nan_k = late_k + 50;
        let mut nan_tries = 0;
        let late_value = 0.25;
        // sized by our own N, never by the plant
        let mut sent: Vec<Option<[f64; 2]>> = vec![None; n as usize];
        let mut checker =
            StateChecker::new(RunShape { ticks: n, h_ns, t0_ns: None, max_torque_nm: scn.rig.max_torque_nm });
        let t0 = now_ns() + timing::START_LEAD_NS;
        self.command(command_kind::START, t0, n);
        self.hb.beat(phase::RUNNING);
        let mut o = Seen::default();
        let mut prev: Option<State> = None;
        let mut last_state_ns = now_ns();
        while o.final_state.is_none() && now_ns() < last_state_ns + timing::NO_STATE_LIMIT_NS {
            ipc::wait(&self.state_listen, std::time::Duration::from_millis(5));
            while let Some(st) = ipc::receive(&self.state_sub) {
                last_state_ns = now_ns();
                let broken = checker.check(&st, now_ns());
                if !broken.is_empty() {
                    o.violations += 1;
                    o.first_violation = o.first_violation.or(broken.iter().next().map(|v| v.name()));
                    continue;
                }
                self.judge(&st, prev.as_ref(), &sent, t0, late_k, nan_k, late_value, a.echo_tolerance, &mut o);
                if st.seq == nan_k + 1 && o.nan_rejected == Some(false) && nan_tries < 5 && nan_k + 21 < n {
                    nan_tries += 1;
                    nan_k += 20;
                    o.nan_rejected = None;
                }
                if stop_phase {
                    self.drive_stop(&st, late_k, &mut o);
                }
                if st.flags & state_flags::FINAL != 0 {
                    o.final_state = Some(st);
                    break;
                }
                // answer as the controller
                let m = Measurement {
                    pos: Vector2::new(st.x_m, st.y_m),
                    vel: Vector2::new(st.xdot_mps, st.ydot_mps),
                    theta: st.theta_rad,
                };
                let out = ctrl.step(st.t_s, &m, &traj.eval(st.t_s));
                let mut w = out.wheel_torques_nm();
                let k = st.seq;
                if !stop_phase && k == late_k + 1 && !o.lockstep {
                    // τ_(late_k), late on purpose: sent only once state late_k+1 is out, so it is
                    // late whatever the scheduler does
                    self.send_torque(late_k, [late_value, late_value]);
                }
                if !stop_phase && k == late_k && !o.lockstep {
                    prev = Some(st);
                    continue;
                } else if !stop_phase && k == nan_k {
                    w = [f64::NAN, f64::NAN];
                }
                if self.send_torque(k, w) {
                    if let Some(slot) = sent.get_mut(k as usize) {
                        *slot = (k != late_k || o.lockstep || stop_phase).then_some(w);
                    }
                }
                prev = Some(st);
            }
        }
        self.wait_done(&mut o);
        self.hb.beat(phase::DONE);
        verdicts(&mut o, n, stop_phase, rules);
    }

    /// τ_seq = `w` sent as the controller, stamped now; false if the send failed.
    fn send_torque(&self, seq: u64, w: [f64; 2]) -> bool {
        let t = now_ns();
        let tq = Torque { seq, tau_l_nm: w[0], tau_r_nm: w[1], t_receive_ns: t, t_send_ns: t, ..Default::default() };
        let ok = ipc::send(&self.torque, tq).is_ok();
        if ok {
            ipc::notify(&self.torque_notify);
        }
        ok
    }

    /// Up to 1 s for the plant's status to say DONE.
    fn wait_done(&mut self, o: &mut Seen) {
        let until = now_ns() + 1_000_000_000;
        while !o.done && now_ns() < until {
            while let Some(s) = ipc::receive(&self.status) {
                o.done |= s.phase == phase::DONE;
            }
            sleep_until_ns(now_ns() + 2_000_000);
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn judge(
        &self,
        st: &State,
        prev: Option<&State>,
        sent: &[Option<[f64; 2]>],
        t0: u64,
        late_k: u64,
        nan_k: u64,
        late_value: f64,
        echo_tol: f64,
        o: &mut Seen,
    ) {
        let k = st.seq;
        if k == 0 {
            o.lockstep = st.t_nominal_ns == 0;
            o.start_ok = Some(o.lockstep || (st.t_nominal_ns == t0 && st.t_wake_ns >= t0));
        }
        if !o.lockstep {
            o.publish_late_ns.push(st.t_publish_ns.saturating_sub(st.t_nominal_ns));
            if st.t_wake_ns < st.t_nominal_ns {
                o.early += 1;
            }
        }
        let missed = st.flags & state_flags::PREV_MISSED != 0;
        let safe = st.flags & state_flags::SAFE_STOP != 0;
        if let (Some(p), Some(Some(w))) = (prev, k.checked_sub(1).and_then(|j| sent.get(j as usize))) {
            if !missed && !safe && st.saturated_total == p.saturated_total && w.iter().all(|x| x.is_finite()) {
                o.echo_checked += 1;
                let err = (0..2)
                    .map(|i| (st.prev_applied_wheel_nm[i] - w[i]).abs() / w[i].abs().max(1.0))
                    .fold(0.0, f64::max);
                o.echo_worst = o.echo_worst.max(err);
                if err > echo_tol {
                    o.echo_bad += 1;
                }
            }
        }
        if k == late_k + 1 && !o.lockstep {
            o.late_flagged = Some(missed);
            o.late_base = Some(st.late_total);
        }
        // the late torque reaches the plant at the deadline of tick late_k+1 or later (a slow
        // scheduler): it may never be applied to any tick after late_k
        if k > late_k && st.prev_applied_wheel_nm == [late_value, late_value] {
            o.late_applied = true;
        }
        if st.flags & state_flags::FINAL != 0 {
            o.late_counted = Some(o.lockstep || o.late_base.is_some_and(|b| st.late_total > b));
        }
        if k == nan_k + 1 {
            o.nan_rejected = Some(
                st.flags & state_flags::PREV_REJECTED != 0
                    && missed
                    && prev.is_some_and(|p| st.rejected_total > p.rejected_total),
            );
        }
    }

    /// The stop phase: SAFE_STOP at tick `at`, STOP once at rest.
    fn drive_stop(&mut self, st: &State, at: u64, o: &mut Seen) {
        let k = st.seq;
        if k == at && o.safe_sent_k.is_none() {
            // time to rest at the contract's brake limits, plus 100 ms
            let rest_s =
                st.u_mps.abs() / timing::BRAKE_DECEL_MPS2 + st.r_radps.abs() / timing::BRAKE_ALPHA_RADPS2 + 0.1;
            o.rest_limit_ticks = (rest_s * 1e3).ceil() as u64 + 2;
            o.safe_sent_k = Some(k);
            self.command(command_kind::SAFE_STOP, 0, 0);
        }
        if o.safe_sent_k.is_some() && o.safe_seen_k.is_none() && st.flags & state_flags::SAFE_STOP != 0 {
            o.safe_seen_k = Some(k);
        }
        if o.safe_seen_k.is_some() && o.rest_seen_k.is_none() && st.flags & state_flags::AT_REST != 0 {
            o.rest_seen_k = Some(k);
            o.stop_sent_k = Some(k);
            self.command(command_kind::STOP, 0, 0);
        }
    }
}

fn verdicts(o: &mut Seen, n: u64, stop_phase: bool, rules: &mut Vec<Rule>) {
    let na = |r: &mut Vec<Rule>, name| rule(r, name, true, "n/a (lockstep)".into(), "-");
    rule(
        rules,
        "START honoured at t_0",
        o.start_ok == Some(true),
        match o.start_ok {
            Some(true) => "state 0 at t_0".to_string(),
            Some(false) => "state 0 not at t_0 (or woke before it)".to_string(),
            None => "no state 0".to_string(),
        },
        "state 0: t_nominal = t_0, t_wake ≥ t_0",
    );
    rule(
        rules,
        "seq order and fields",
        o.violations == 0,
        format!("{} violating states ({})", o.violations, o.first_violation.unwrap_or("-")),
        "0",
    );
    if o.lockstep {
        na(rules, "state k at t_k");
    } else {
        let p99 = pct(&mut o.publish_late_ns, 0.99);
        timing_rule(
            rules,
            "state k at t_k",
            p99 <= 500_000 && o.early == 0,
            format!("p99 {:.1} µs after t_k, {} early", p99 as f64 / 1e3, o.early),
            "p99 ≤ 500 µs, none before t_k",
        );
    }
    let f = o.final_state;
    if stop_phase {
        let (sent, seen) = (o.safe_sent_k, o.safe_seen_k);
        let lag = sent.zip(seen).map(|(a, b)| b - a);
        rule(
            rules,
            "SAFE_STOP honoured",
            seen.is_some(),
            seen.map_or("never".into(), |k| format!("flag at tick {k}")),
            "SAFE_STOP flag before the end",
        );
        timing_rule(rules, "SAFE_STOP latency", lag.is_some_and(|l| l <= 2), ticks(lag), "≤ 2 ticks after the command");
        let rest = seen.zip(o.rest_seen_k).map(|(a, b)| b - a);
        rule(
            rules,
            "AT_REST reached",
            rest.is_some_and(|r| r <= o.rest_limit_ticks),
            ticks(rest),
            format!("≤ {} ticks (brake limits)", o.rest_limit_ticks),
        );
        let stop_lag = o.stop_sent_k.zip(f).map(|(a, s)| s.seq.saturating_sub(a));
        let stopped = f.is_some_and(|s| s.flags & state_flags::STOPPED != 0 && s.seq < n);
        rule(rules, "STOP honoured", stopped, final_seq(f), "FINAL|STOPPED with seq < N");
        timing_rule(rules, "STOP latency", stop_lag.is_some_and(|l| l <= 2), ticks(stop_lag), "≤ 2 ticks after STOP");
    } else {
        rule(
            rules,
            "FINAL at N",
            f.is_some_and(|s| s.seq == n && s.flags & state_flags::STOPPED == 0),
            final_seq(f),
            format!("seq = {n}"),
        );
        rule(
            rules,
            "prev_applied echoes the torque",
            o.echo_checked > 0 && o.echo_bad == 0,
            format!("{} of {} ticks off, worst {:.1e}", o.echo_bad, o.echo_checked, o.echo_worst),
            "0 off",
        );
        if o.lockstep {
            na(rules, "late torque never applied");
        } else {
            let ok = o.late_flagged == Some(true) && o.late_counted == Some(true) && !o.late_applied;
            rule(
                rules,
                "late torque never applied",
                ok,
                format!(
                    "missed {}, counted late {}, applied {}",
                    yes(o.late_flagged),
                    yes(o.late_counted),
                    yes(Some(o.late_applied))
                ),
                "missed, counted late, never applied",
            );
        }
        rule(
            rules,
            "invalid torque rejected",
            o.nan_rejected == Some(true),
            yes(o.nan_rejected).to_string(),
            "PREV_REJECTED, rejected_total + 1",
        );
    }
    rule(rules, "status DONE at the end", o.done, format!("{}", o.done), "DONE within 1 s");
}

/// "N ticks", or "never".
fn ticks(n: Option<u64>) -> String {
    n.map_or("never".into(), |n| format!("{n} ticks"))
}

/// "FINAL at seq N", or "no FINAL state".
fn final_seq(f: Option<State>) -> String {
    f.map_or("no FINAL state".into(), |s| format!("FINAL at seq {}", s.seq))
}

/// yes / no / not seen.
fn yes(b: Option<bool>) -> &'static str {
    match b {
        Some(true) => "yes",
        Some(false) => "no",
        None => "not seen",
    }
}
