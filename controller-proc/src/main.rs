//! controller-proc: runs one controller of `common` against the plant over iceoryx2.
//!
//! Blocks on the state event (Listener wait by default, or an iceoryx2 WaitSet; no busy loop;
//! `--busy-poll` is an opt-in for normal priority only), computes τ_k from state k with the reference trajectory of the same scenario,
//! publishes it and notifies. The control maths is exactly what `supervisor simulate` runs.
//!
//! Exit codes: 0 run done, 2 bad configuration, 5 IPC or internal error, 6 contract-version
//! mismatch (the message names both versions).

use anyhow::{bail, Context, Result};
use clap::Parser;
use common::control::{flags as cf, Controller, ControllerKind, Measurement};
use common::inject::ControllerFaults;
use common::scenario::Scenario;
use common::sim::build_controller;
use contract::alloc_count::{allocations, CountingAlloc};
use contract::ipc::{self, Heartbeat, Services};
use contract::names::{service as s, COMMAND_BUFFER};
use contract::rt::{self, now_ns};
use contract::{command_kind, phase, role, state_flags, timing, torque_flags as tf, Command, State, Torque};
use iceoryx2::prelude::*;
use nalgebra::Vector2;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[derive(Parser)]
#[command(name = "controller-proc", version, about = "wmr-hil controller process")]
struct Args {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    scenario: PathBuf,
    /// fpp-nftsmc, smc, nftsmc or ft-nftsmc.
    #[arg(long, default_value = "fpp-nftsmc")]
    controller: ControllerKind,
    /// How to block for the next state: `listener` (Listener::timed_wait on the state event,
    /// measured allocation-free) or `waitset` (iceoryx2 WaitSet, 2 allocations per wait).
    #[arg(long, default_value = "listener", value_parser = ["listener", "waitset"])]
    wait: String,
    /// Poll for state instead of blocking (normal priority only: at SCHED_FIFO a busy loop is
    /// throttled by the kernel and starves the plant).
    #[arg(long)]
    busy_poll: bool,
    /// Poll for the next state this long [µs, 0–1000] after each answer before blocking on the
    /// state event (bounded; normal priority only, refused with the real-time profile).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1000))]
    spin_us: u64,
    #[arg(long)]
    rt: bool,
    #[arg(long)]
    supervised: bool,
    /// Test hook: speak another contract version, as a build from other sources would.
    #[arg(long, hide = true)]
    speak_contract_version: Option<u32>,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller-proc: error: {e:#}");
            std::process::ExitCode::from(ipc::child_exit_code::<common::ConfigError>(e.as_ref()))
        }
    }
}

/// Allocations since the first state was answered: (our own, iceoryx2's).
fn set_allocs(hb: &mut Heartbeat, since: Option<(u64, u64)>) {
    if let Some((own0, ipc0)) = since {
        let (own, ipc_n) = allocations();
        hb.status.loop_allocations = own - own0;
        hb.status.loop_allocations_ipc = ipc_n - ipc0;
    }
}

/// The controller's event bits as the contract's torque flags (the two crates do not know
/// each other; this is the one place they meet).
fn torque_flags(f: u32) -> u32 {
    [
        (cf::CLAMP_X, tf::CLAMP_X),
        (cf::CLAMP_Y, tf::CLAMP_Y),
        (cf::NONFINITE_INPUT, tf::NONFINITE_INPUT),
        (cf::NONFINITE_INTERNAL, tf::NONFINITE_INTERNAL),
    ]
    .iter()
    .filter(|(c, _)| f & c != 0)
    .fold(0, |acc, (_, t)| acc | t)
}

/// The scenario's `[rig.rt]` table as the contract's profile.
fn rt_profile(c: &common::scenario::RtConfig, enabled: bool) -> rt::RtProfile {
    let common::scenario::RtConfig {
        plant_priority,
        controller_priority,
        supervisor_priority,
        plant_cpu,
        controller_cpu,
        dma_latency_zero,
        timer_slack_ns,
        ..
    } = *c;
    rt::RtProfile {
        enabled,
        plant_priority,
        controller_priority,
        supervisor_priority,
        plant_cpu,
        controller_cpu,
        dma_latency_zero,
        timer_slack_ns,
    }
}

fn run() -> Result<()> {
    let a = Args::parse();
    if a.supervised && !rt::die_with_parent() {
        return Ok(());
    }
    if let Some(v) = a.speak_contract_version {
        contract::speak_version_for_test(v);
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    let scn = Scenario::load(&a.scenario)?;
    if (a.busy_poll || a.spin_us > 0) && (a.rt || scn.rig.rt.enabled) {
        bail!("--busy-poll and --spin-us are refused with the real-time profile: a busy loop at SCHED_FIFO is throttled and starves the plant");
    }
    let spin_ns = a.spin_us * 1000;
    let traj = scn.trajectory.build();
    let mut ctrl = build_controller(&scn, a.controller);

    let node = ipc::node(&a.run_id, contract::names::node_name::CONTROLLER)?;
    let svc = match Services::open(&node, "controller-proc") {
        Ok(s) => s,
        Err(e) => {
            // tell the supervisor why, in the one payload every version understands
            if let Ok(st) = ipc::status_service(&node, s::STATUS_CONTROLLER) {
                if let Ok(mut hb) = Heartbeat::new(&st, role::CONTROLLER, s::STATUS_CONTROLLER) {
                    hb.beat(phase::FAILED);
                }
            }
            return Err(e.into());
        }
    };
    let mut hb = Heartbeat::new(&svc.status_controller, role::CONTROLLER, s::STATUS_CONTROLLER)?;
    let torque_pub = ipc::publisher(&svc.torque, s::TORQUE)?;
    let torque_notify = ipc::notifier(&svc.torque_event, s::TORQUE_EVENT)?;
    let state_sub = ipc::subscriber(&svc.state, 1, s::STATE)?;
    let state_listen = ipc::listener(&svc.state_event, s::STATE_EVENT)?;
    let cmd_sub = ipc::subscriber(&svc.command, COMMAND_BUFFER, s::COMMAND)?;

    // real-time set-up before READY: nothing of it may fall into the START lead
    let rt_cfg = rt_profile(&scn.rig.rt, a.rt || scn.rig.rt.enabled);
    let applied = rt::apply(&rt_cfg, rt_cfg.controller_priority, rt_cfg.controller_cpu);
    for w in &applied.warnings {
        eprintln!("controller-proc: warning: {w}");
    }
    hb.status.rt_flags = applied.flags();
    rt::prefault_stack(128 * 1024);

    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<iceoryx2::service::ipc::Service>()
        .map_err(|e| anyhow::anyhow!("iceoryx2: creating the WaitSet: {e:?}"))?;
    let guard = waitset
        .attach_notification(&state_listen)
        .map_err(|e| anyhow::anyhow!("iceoryx2: attaching the state listener: {e:?}"))?;

    let kind_id = a.controller.id();
    // faults this process carries out itself (the supervisor does stall and kill)
    let mut faults = ControllerFaults::of(&scn.inject);
    let mut answered: Option<u64> = None;
    let mut alloc0: Option<(u64, u64)> = None;
    let mut last_beat = now_ns();
    let mut send_failures = 0u64;
    // N from START: bounds the states the controller believes
    let mut ticks: Option<u64> = None;
    let mut refused = 0u64;
    hb.beat(phase::READY);
    let mut finished = false;
    // until when to poll instead of blocking (the spin budget runs from the last answer)
    let mut spin_until = 0u64;
    while !finished && !stop.load(Ordering::Relaxed) {
        if a.busy_poll || (spin_ns > 0 && now_ns() < spin_until) {
            // opt-in, normal priority only (refused with --rt above); the plant's notify stays
            // pending while we poll, so the first fallback wait returns at once
            core::hint::spin_loop();
        } else if a.wait == "listener" {
            ipc::wait(&state_listen, Duration::from_millis(50));
        } else {
            let _ = contract::alloc_count::ipc_scope(|| {
                waitset.wait_and_process_once_with_timeout(
                    |id| {
                        if id.has_event_from(&guard) {
                            // drain, or the WaitSet wakes again at once
                            let _ = state_listen.try_wait(|_| {});
                        }
                        CallbackProgression::Stop
                    },
                    Duration::from_millis(50),
                )
            });
        }
        // newest state (buffer 1): answer it once
        if let Some(st) = ipc::receive::<State>(&state_sub) {
            let t_receive = now_ns();
            // the plant is a peer too: a FINAL at a tick the contract does not allow, or a state
            // beyond N, is not believed (the supervisor reports it as a violation)
            let stopped = st.flags & state_flags::STOPPED != 0;
            let final_ok = ticks.is_none_or(|n| st.seq == n || (stopped && st.seq < n));
            if st.flags & state_flags::FINAL != 0 && final_ok {
                finished = true;
            } else if st.flags & state_flags::FINAL != 0 || ticks.is_some_and(|n| st.seq >= n) {
                refused += 1;
            } else if answered != Some(st.seq) {
                if alloc0.is_none() {
                    alloc0 = Some(allocations());
                }
                answered = Some(st.seq);
                let m = Measurement {
                    pos: Vector2::new(st.x_m, st.y_m),
                    vel: Vector2::new(st.xdot_mps, st.ydot_mps),
                    theta: st.theta_rad,
                };
                let r = traj.eval(st.t_s);
                let out = ctrl.step(st.t_s, &m, &r);
                let mut w = out.wheel_torques_nm();
                let fx = faults.effects(st.t_s);
                if let Some(v) = fx.corrupt {
                    w = [v, v];
                }
                if fx.delay_us > 0.0 {
                    rt::sleep_until_ns(now_ns() + (fx.delay_us * 1000.0) as u64);
                }
                let tq = Torque {
                    seq: st.seq,
                    tau_l_nm: w[0],
                    tau_r_nm: w[1],
                    t_receive_ns: t_receive,
                    t_send_ns: now_ns(),
                    sigma: [out.sigma.x, out.sigma.y],
                    flags: torque_flags(out.flags),
                    controller_id: kind_id,
                };
                if !fx.drop {
                    // a torque that cannot be sent is a miss at the plant, counted there
                    if ipc::send(&torque_pub, tq).is_err() {
                        send_failures += 1;
                    }
                    ipc::notify(&torque_notify);
                }
                hb.status.last_seq = st.seq;
                spin_until = now_ns().saturating_add(spin_ns);
            }
        }
        while let Some(c) = ipc::receive::<Command>(&cmd_sub) {
            if c.kind == command_kind::START && c.ticks > 0 {
                ticks = Some(c.ticks);
            }
            if c.kind == command_kind::STOP {
                finished = true;
            }
        }
        let now = now_ns();
        if now - last_beat >= timing::HEARTBEAT_PERIOD_NS {
            last_beat = now;
            set_allocs(&mut hb, alloc0);
            hb.beat(if answered.is_some() { phase::RUNNING } else { phase::READY });
        }
    }
    set_allocs(&mut hb, alloc0);
    hb.beat(phase::DONE);
    if refused > 0 {
        eprintln!("controller-proc: warning: {refused} states refused (FINAL at a wrong tick, or seq beyond N)");
    }
    if send_failures > 0 {
        eprintln!("controller-proc: warning: {send_failures} torques could not be sent");
    }
    Ok(())
}
