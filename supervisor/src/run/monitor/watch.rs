//! The monitor's two long stretches: the watch loop from START to the run's end (one period:
//! drain → observe → machine.step → send → note), and the bounded teardown after it.

use super::causes::{apply_faults, record_cause, NodeWatch, Noted};
use super::machine::{self, Cause, Ending, Monitor, Obs, PeerObs, Rules};
use super::{signal, Ports, CHILD_EXIT_WAIT_MS};
use crate::output::report::{RunInfo, SupervisorFault};
use crate::run::collect::Collected;
use crate::run::launch::{Args, ChildProc};
use common::inject::InjectKind;
use common::scenario::MissPolicy;
use contract::ipc;
use contract::rt::{now_ns, sleep_until_ns};
use contract::{command_kind, state_flags, timing};
use std::sync::atomic::{AtomicU32, Ordering};
use verdict::catalogue::ev;

/// What the watch loop works on.
pub(super) struct Watch<'a> {
    pub a: &'a Args,
    pub scn: &'a common::scenario::Scenario,
    pub run_id: &'a str,
    pub ticks: u64,
    pub stop: &'a AtomicU32,
    pub ports: &'a mut Ports,
    pub retries: &'a mut u64,
    pub plant: &'a mut Option<ChildProc>,
    pub ctrl: &'a mut Option<ChildProc>,
}

/// An event in run.mcap (none without a recording).
pub(super) fn event(col: &Collected, kind: &'static str, detail: &str) {
    if let Some(t) = &col.tap {
        t.event(now_ns(), kind, detail);
    }
}

/// The run from START to its end, one monitor period at a time: drain and check every message,
/// observe the peers, step the state machine, send what it says (the robot first), then write
/// down each cause it noted. Returns how the run ended.
pub(super) fn watch(
    w: Watch,
    col: &mut Collected,
    faults: &mut [SupervisorFault],
    info: &mut RunInfo,
    t0: u64,
) -> Option<machine::RunEnd> {
    let Watch { a, scn, run_id, ticks, stop, ports, retries, plant, ctrl } = w;
    let progress = crate::run::progress::Progress::new(ticks);
    let escalate_after = (scn.rig.miss_policy != MissPolicy::Warn).then_some(scn.rig.escalate_after);
    let mut m = Monitor::new(Rules { lockstep: a.lockstep, escalate_after, t0_ns: t0 });
    let mut next = now_ns();
    let mut next_node_check = now_ns();
    let mut next_partial = now_ns();
    let mut nodes = NodeWatch::default();
    let period = timing::MONITOR_PERIOD_NS;
    while m.end().is_none() {
        next += period;
        sleep_until_ns(next);
        let now = now_ns();
        col.drain(&ports.state_sub, &ports.torque_sub);
        col.drain_status(&ports.status_plant, &ports.status_ctrl);
        col.drain_drive(ports.drive_sub.as_ref());
        progress.update(col);
        live_injections(ports, col, info.h_ns, ticks, retries);
        offer_partial(col, (a, info, ticks, run_id), now, &mut next_partial);
        if now >= next_node_check {
            // slow path (allocates): every 20 ms
            next_node_check = now + timing::DEAD_NODE_CHECK_NS;
            nodes.check(run_id, a.attach, ctrl.is_none());
        }
        let ctrl_exited = ctrl.as_mut().is_some_and(|c| c.poll().is_some()) || nodes.controller_vanished;
        let plant_exited = plant.as_mut().is_some_and(|p| p.poll().is_some()) || nodes.plant_vanished;
        // a peer that exits at the end of the run has already published (or received) the final
        // state, and a node may vanish (or be listed dead) a moment before its process is
        // reaped: drain once more before anything is called a loss
        if ctrl_exited || plant_exited || nodes.plant_dead || nodes.controller_dead {
            col.drain(&ports.state_sub, &ports.torque_sub);
        }
        apply_faults(faults, col, ctrl.as_ref(), now, &event);
        let stalled_by_us =
            faults.iter().any(|f| f.spec.kind == InjectKind::Stall && f.applied_ns.is_some() && f.resumed_ns.is_none());
        let last = col.last_state;
        let obs = Obs {
            now_ns: now,
            final_accepted: col.final_state.is_some(),
            final_refused: col.final_refused.is_some(),
            violation: !col.violations.is_empty(),
            drive_fault: last.is_some_and(|s| s.flags & state_flags::DRIVE_FAULT != 0),
            miss_run: col.miss_run,
            at_rest: last.is_some_and(|s| s.flags & state_flags::AT_REST != 0),
            controller: PeerObs {
                exited: ctrl_exited,
                node_dead: nodes.controller_dead,
                last_sign_ns: col.controller.last_beat_ns,
            },
            controller_stalled_by_us: stalled_by_us,
            plant: PeerObs { exited: plant_exited, node_dead: nodes.plant_dead, last_sign_ns: col.last_state_ns },
            interrupts: stop.load(Ordering::Relaxed),
        };
        let step = m.step(&obs);
        // the robot first: commands go out before any bookkeeping
        if step.safe_stop {
            ports.command(command_kind::SAFE_STOP, 0, 0, retries);
        }
        if step.stop {
            ports.command(command_kind::STOP, 0, 0, retries);
        }
        let noted = Noted {
            step: &step,
            now,
            safe_stop_ns: m.safe_stop_sent_ns(),
            col,
            ctrl_exit: ctrl.as_ref().and_then(|c| c.exit),
            plant_exit: plant.as_ref().and_then(|p| p.exit),
            remote: &a.remote_controller,
            run_id,
        };
        for cause in step.noted() {
            record_cause(cause, &noted, info);
            let detail = match cause {
                Cause::Interrupted => "STOP sent".to_string(),
                Cause::ControllerLost | Cause::PlantLost => {
                    info.loss.as_ref().map_or(String::new(), |l| format!("{}: {}", l.what, l.how))
                }
                _ if step.safe_stop => "SAFE_STOP commanded".to_string(),
                _ => "during safe-stop".to_string(),
            };
            event(col, cause.name(), &detail);
        }
        command_events(col, &step, m.end().is_none());
    }
    progress.finish();
    m.end().cloned()
}

/// The commands a step sent, as events of their own after the causes that sent them (a
/// suite's response-within criteria time them from a cause: docs/testing.md).
fn command_events(col: &Collected, step: &machine::Step, going_on: bool) {
    if step.stop && !step.noted().any(|c| c == Cause::Interrupted) && going_on {
        event(col, ev::STOP, "STOP sent");
    }
    if step.safe_stop {
        event(col, ev::SAFE_STOP_SENT, "SAFE_STOP commanded");
    }
    if step.stop {
        event(col, ev::STOP_SENT, "STOP sent");
    }
}

/// What the run's folder says of it while it goes (`report.partial.json`): once `next` has
/// come (the slow path, it allocates: every second).
fn offer_partial(col: &Collected, run: (&Args, &RunInfo, u64, &str), now: u64, next: &mut u64) {
    if now < *next {
        return;
    }
    *next = now + crate::output::partial::PERIOD_MS * 1_000_000;
    let (a, info, ticks, run_id) = run;
    let Some(p) = &col.partial else { return };
    let last = col.last_state;
    let unix_ms =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
    p.offer(crate::output::partial::Snapshot {
        partial: true,
        run_id: run_id.to_string(),
        controller: if a.attach_controller { "attached".to_string() } else { a.controller.name().to_string() },
        timing_mode: if a.lockstep { "lockstep" } else { "real-time" },
        ticks_planned: ticks,
        t0_ns: info.t0_ns,
        updated_unix_ms: unix_ms,
        updated_mono_ns: now,
        supervisor_pid: info.pids.supervisor,
        plant_pid: info.pids.plant,
        controller_pid: info.pids.controller,
        last_tick: last.map(|s| s.seq),
        last_t_s: last.map(|s| s.t_s),
        misses_total: last.map_or(0, |s| s.misses_total),
        rejected_total: last.map_or(0, |s| s.rejected_total),
        safe_stop: last.is_some_and(|s| s.flags & state_flags::SAFE_STOP != 0),
        violating_messages: col.violations.messages,
        recording: "run.mcap",
        recording_flush_period_ms: crate::output::mcap::FLUSH_PERIOD_MS,
    });
}

/// Takes the requests waiting on the inject service (a few per period: a flood cannot stall
/// the monitor) and sends the next INJECT when none is in flight.
fn live_injections(ports: &mut Ports, col: &mut Collected, h_ns: u64, ticks: u64, retries: &mut u64) {
    if let Some(sub) = &ports.inject_sub {
        for _ in 0..8 {
            let Some(r) = ipc::receive(sub) else { break };
            col.live.request(r.text());
        }
    }
    let newest = col.last_state.map_or(0, |s| s.seq);
    col.live.check_timeout(newest);
    if let Some(cmd) = col.live.next_command(newest, h_ns as f64 / 1e9, ticks) {
        let ok = ports.send(cmd.to_command(0), retries);
        if let Some(t) = &col.tap {
            t.event(
                now_ns(),
                ev::INJECT_SENT,
                &format!("tick {} kind {}{}", cmd.k, cmd.kind, if ok { "" } else { " FAILED" }),
            );
        }
    }
}

/// What the teardown ends.
pub(super) struct Ends<'a> {
    pub plant: &'a mut Option<ChildProc>,
    pub ctrl: &'a mut Option<ChildProc>,
    pub link: Option<crate::run::link::LinkWatch>,
    pub recorder: Option<crate::output::mcap::Recorder>,
}

/// After the run's end: normal priority, a stalled controller resumed, the children given one
/// bounded wait together (none after a second signal) and then killed, the last messages
/// drained, and everything the report needs written into `info`.
pub(super) fn teardown(
    e: Ends,
    col: &mut Collected,
    mut faults: Vec<SupervisorFault>,
    ports: &mut Ports,
    scn: &common::scenario::Scenario,
    info: &mut RunInfo,
    retries: u64,
) {
    let Ends { plant, ctrl, link, recorder } = e;
    info.interrupted = info.run_end.as_ref().is_some_and(|e| e.has(Cause::Interrupted));
    let second_interrupt = info.run_end.as_ref().is_some_and(|e| e.ending == Ending::SecondInterrupt);
    // the rest (stopping, reaping, the report, plots) is not real-time work
    if scn.rig.rt.enabled {
        contract::rt::set_normal();
    }
    // resume a stalled controller so it can exit, stop everything that still runs, and reap it
    for f in faults.iter_mut() {
        if f.spec.kind == InjectKind::Stall && f.applied_ns.is_some() && f.resumed_ns.is_none() {
            f.resumed_ns = Some(now_ns());
            if let Some(c) = &ctrl {
                signal(c.pid(), libc::SIGCONT);
            }
        }
    }
    // bounded: both children get one wait together (none after a second Ctrl-C), then are killed
    let wait_ms = if second_interrupt { 0 } else { CHILD_EXIT_WAIT_MS };
    crate::run::launch::finish_all(ctrl.iter_mut().chain(plant.as_mut()), wait_ms);
    col.drain(&ports.state_sub, &ports.torque_sub);
    col.drain_status(&ports.status_plant, &ports.status_ctrl);
    col.drain_drive(ports.drive_sub.as_ref());
    col.live.finish();
    col.finish();
    info.faults = faults;
    info.exit_plant = plant.as_ref().and_then(|p| p.exit.map(|s| s.to_string()));
    info.exit_controller = ctrl.as_ref().and_then(|c| c.exit.map(|s| s.to_string()));
    info.command_send_retries = retries;
    info.status_plant = col.plant.status;
    info.plant_fault_detail = col.plant.drive_fault_detail;
    info.status_controller = col.controller.status;
    col.tap = None;
    info.link = link.map(|l| l.finish(info.remote_controller.as_deref().unwrap_or(""), info.t0_ns));
    info.recording = recorder.map(|r| r.finish());
}
