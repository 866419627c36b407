//! plant-proc: integrates the WMR plant and owns the 1 kHz clock.
//!
//! Real-time mode: wakes at t_k = t_0 + k·h (clock_nanosleep, TIMER_ABSTIME), publishes state k,
//! sleeps to the deadline t_k + D, takes τ_k if it arrived (valid: finite and within range) or
//! applies the miss policy, and integrates [t_k, t_{k+1}]. A late τ is discarded, never applied to
//! a later step. Lockstep mode: no clock; waits for τ_k before integrating.
//! Safe-stop (on command, or when no valid torque arrived for the watchdog time): zero torque,
//! robot braked to rest, state still published.
//!
//! Exit codes: 0 run done, 2 bad configuration, 5 IPC or internal error, 6 contract-version
//! mismatch (the message names both versions).

use anyhow::{bail, Context, Result};
use clap::Parser;
use common::alloc_count::{allocations, CountingAlloc};
use common::contract::{command_kind, phase, role, state_flags, Command, State, Torque};
use common::inject::WithInjections;
use common::ipc::{self, Heartbeat, Services};
use common::plant::{tick_time, DisturbanceSource, Plant};
use common::rt::{self, now_ns, sleep_until_ns};
use common::scenario::{MissPolicy, Scenario};
use common::sim::apply_payload;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// Brake limits of safe-stop.
const BRAKE_DECEL_MPS2: f64 = 2.0;
const BRAKE_ALPHA_RADPS2: f64 = 8.0;

#[derive(Parser)]
#[command(name = "plant-proc", version, about = "wmr-hil plant process: integrates the WMR and owns the clock")]
struct Args {
    /// Run id: the iceoryx2 namespace of this run.
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    scenario: PathBuf,
    /// Initial pose X,Y,THETA overriding the scenario's.
    #[arg(long, allow_hyphen_values = true)]
    initial: Option<String>,
    /// No clock: wait for each torque before integrating.
    #[arg(long)]
    lockstep: bool,
    /// Deadline D after t_k [µs]; default from the scenario, else h/2.
    #[arg(long)]
    deadline_us: Option<u64>,
    /// warn, hold or zero (warn applies the last torque, as hold does).
    #[arg(long)]
    miss_policy: Option<String>,
    /// Consecutive ticks without a valid torque after which the plant engages safe-stop by
    /// itself; default the scenario's `rig.plant_watchdog_ticks`.
    #[arg(long)]
    watchdog_ticks: Option<u64>,
    /// Lockstep only: how long to wait for one torque before counting a miss [ms].
    #[arg(long, default_value_t = 5000)]
    lockstep_timeout_ms: u64,
    /// Apply the real-time profile of the scenario's [rig.rt] table.
    #[arg(long)]
    rt: bool,
    /// Started by the supervisor: exit when it dies.
    #[arg(long)]
    supervised: bool,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant-proc: error: {e:#}");
            std::process::ExitCode::from(ipc::child_exit_code(e.as_ref()))
        }
    }
}

fn parse_pose(s: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().context("--initial")?;
    match v.as_slice() {
        [x, y, t] => Ok([*x, *y, *t]),
        _ => bail!("--initial: expected X,Y,THETA"),
    }
}

struct Loop<'a, D: DisturbanceSource> {
    plant: Plant,
    dist: &'a D,
    h_s: f64,
    max_torque: f64,
    policy: MissPolicy,
    last_good: [f64; 2],
    state: State,
    miss_run: u64,
    safe_stop: bool,
}

impl<D: DisturbanceSource> Loop<'_, D> {
    /// State k as published: measurement, truth, disturbances, and what happened on tick k−1.
    #[inline]
    fn fill_state(&mut self, k: u64, t_nominal: u64, t_wake: u64) {
        let t = tick_time(k, self.h_s);
        let inp = self.dist.inputs(t);
        let m = self.plant.measure(inp.vs);
        let z = self.plant.state();
        let s = &mut self.state;
        s.seq = k;
        s.t_nominal_ns = t_nominal;
        s.t_wake_ns = t_wake;
        s.t_s = t;
        s.x_m = m.pos.x;
        s.y_m = m.pos.y;
        s.xdot_mps = m.vel.x;
        s.ydot_mps = m.vel.y;
        s.theta_rad = m.theta;
        s.u_mps = z[3];
        s.r_radps = z[4];
        s.disturbance = [inp.vs, inp.dvs, inp.dul_s, inp.dur_s, inp.px, inp.py, inp.md];
        if self.safe_stop {
            s.flags |= state_flags::SAFE_STOP;
        }
        if z[3] == 0.0 && z[4] == 0.0 {
            s.flags |= state_flags::AT_REST;
        }
    }

    #[inline]
    fn valid(&self, t: &Torque) -> bool {
        t.tau_l_nm.is_finite()
            && t.tau_r_nm.is_finite()
            && t.tau_l_nm.abs() <= self.max_torque
            && t.tau_r_nm.abs() <= self.max_torque
    }

    /// Integrates tick k with τ_k (or the miss policy) and prepares the flags of state k+1.
    #[inline]
    fn integrate(&mut self, k: u64, tau: Option<[f64; 2]>, rejected: bool) {
        let t = tick_time(k, self.h_s);
        let t_start = now_ns();
        self.state.flags = 0;
        if self.safe_stop {
            self.plant.brake_step(self.h_s, BRAKE_DECEL_MPS2, BRAKE_ALPHA_RADPS2);
            self.state.prev_applied_wheel_nm = [0.0, 0.0];
        } else {
            let wheel = match tau {
                Some(w) => {
                    self.miss_run = 0;
                    self.last_good = w;
                    w
                }
                None => {
                    self.miss_run += 1;
                    self.state.misses_total += 1;
                    self.state.flags |= state_flags::PREV_MISSED;
                    if rejected {
                        self.state.flags |= state_flags::PREV_REJECTED;
                    }
                    match self.policy {
                        MissPolicy::Warn | MissPolicy::Hold => self.last_good,
                        MissPolicy::Zero => [0.0, 0.0],
                    }
                }
            };
            let info = self.plant.step(t, self.h_s, wheel, self.dist);
            if info.saturated {
                self.state.saturated_total += 1;
            }
            self.state.prev_applied_wheel_nm = info.applied_wheel_nm;
        }
        self.state.prev_step_ns = now_ns().saturating_sub(t_start);
    }
}

fn run() -> Result<()> {
    let a = Args::parse();
    if a.supervised {
        common_child::die_with_parent();
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the SIGINT/SIGTERM handler")?;
    }
    let scn = Scenario::load(&a.scenario)?;
    let pose = match &a.initial {
        Some(s) => parse_pose(s)?,
        None => scn.initial.pose,
    };
    let policy = match a.miss_policy.as_deref() {
        None => scn.rig.miss_policy,
        Some(p) => MissPolicy::parse(p).map_err(|e| anyhow::anyhow!("--miss-policy: {e}"))?,
    };
    let watchdog_ticks = a.watchdog_ticks.unwrap_or(scn.rig.plant_watchdog_ticks);
    let injections = scn.physical_injections();
    let dist = WithInjections { base: &scn.disturbance, injections: &injections };
    let h_s = scn.sim.step_s;
    let h_ns = (h_s * 1e9).round() as u64;
    let deadline_ns = a.deadline_us.map_or(scn.deadline_ns(), |us| us * 1000);
    if deadline_ns == 0 || deadline_ns >= h_ns {
        bail!("deadline {} µs must be between 1 µs and the step {} µs", deadline_ns / 1000, h_ns / 1000);
    }

    let node = ipc::node(&a.run_id, "plant")?;
    let svc = Services::open(&node, "plant-proc")?;
    let mut hb = Heartbeat::new(&svc.status_plant, role::PLANT, "wmr/status/plant")?;
    let state_pub = ipc::publisher(&svc.state, "wmr/state")?;
    let state_notify = ipc::notifier(&svc.state_event, "wmr/state/event")?;
    let torque_sub = ipc::subscriber(&svc.torque, 16, "wmr/torque")?;
    let torque_listen = ipc::listener(&svc.torque_event, "wmr/torque/event")?;
    let cmd_sub = ipc::subscriber(&svc.command, 16, "wmr/command")?;

    // Wait for START, announcing READY.
    let (t0, ticks) = loop {
        hb.beat(phase::READY);
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        if let Some(c) = receive_command(&cmd_sub) {
            match c.kind {
                command_kind::START => break (c.t0_ns, c.ticks),
                command_kind::STOP => return Ok(()),
                _ => {}
            }
        }
        sleep_until_ns(now_ns() + 2_000_000);
    };

    let rt_cfg = common::rt::RtConfig { enabled: a.rt || scn.rig.rt.enabled, ..scn.rig.rt };
    let applied = rt::apply(&rt_cfg, rt_cfg.plant_priority, rt_cfg.plant_cpu);
    for w in &applied.warnings {
        eprintln!("plant-proc: warning: {w}");
    }
    hb.status.rt_flags = applied.flags();
    rt::prefault_stack(128 * 1024);

    let mut lp = Loop {
        plant: Plant::new(scn.robot, pose, scn.sim.plant_substeps),
        dist: &dist,
        h_s,
        max_torque: scn.rig.max_torque_nm,
        policy,
        last_good: [0.0, 0.0],
        state: State::default(),
        miss_run: 0,
        safe_stop: false,
    };
    let (own0, ipc0) = allocations();
    hb.beat(phase::RUNNING);
    let mut k = 0u64;
    loop {
        let t_nom = if a.lockstep { 0 } else { t0 + k * h_ns };
        if !a.lockstep {
            sleep_until_ns(t_nom);
        }
        let t_wake = now_ns();
        // commands: stop ends the run at this tick; safe-stop brakes from now on
        let mut stopped = stop.load(Ordering::Relaxed);
        while let Some(c) = receive_command(&cmd_sub) {
            match c.kind {
                command_kind::STOP => stopped = true,
                command_kind::SAFE_STOP => lp.safe_stop = true,
                _ => {}
            }
        }
        apply_payload(&mut lp.plant, &scn.robot, &injections, tick_time(k, h_s));
        lp.fill_state(k, t_nom, t_wake);
        let last = k >= ticks || stopped;
        if last {
            lp.state.flags |= state_flags::FINAL;
            if stopped && k < ticks {
                lp.state.flags |= state_flags::STOPPED;
            }
        }
        lp.state.t_publish_ns = now_ns();
        ipc::send(&state_pub, lp.state);
        ipc::notify(&state_notify);
        if last {
            break;
        }

        // τ_k: at the deadline (real-time) or as soon as it arrives (lockstep)
        let (tau, rejected) = if lp.safe_stop {
            drain_torque(&torque_sub);
            (None, false)
        } else if a.lockstep {
            let give_up = now_ns() + a.lockstep_timeout_ms * 1_000_000;
            loop {
                if let Some(r) = take_torque(&torque_sub, k, &mut lp) {
                    break r;
                }
                if now_ns() >= give_up || stop.load(Ordering::Relaxed) {
                    break (None, false);
                }
                ipc::wait(&torque_listen, core::time::Duration::from_millis(20));
            }
        } else {
            sleep_until_ns(t_nom + deadline_ns);
            take_torque(&torque_sub, k, &mut lp).unwrap_or((None, false))
        };
        lp.integrate(k, tau, rejected);
        if !lp.safe_stop && lp.miss_run >= watchdog_ticks {
            // the controller is gone or hopeless: protect the robot without waiting for orders
            lp.safe_stop = true;
        }
        k += 1;
        if k.is_multiple_of(100) {
            hb.status.last_seq = k;
            let (own, ipc_n) = allocations();
            (hb.status.loop_allocations, hb.status.loop_allocations_ipc) = (own - own0, ipc_n - ipc0);
            hb.beat(if lp.safe_stop { phase::SAFE_STOP } else { phase::RUNNING });
        }
    }
    hb.status.last_seq = k;
    let (own, ipc_n) = allocations();
    (hb.status.loop_allocations, hb.status.loop_allocations_ipc) = (own - own0, ipc_n - ipc0);
    hb.beat(phase::DONE);
    Ok(())
}

#[inline]
fn receive_command(sub: &ipc::Sub<Command>) -> Option<Command> {
    ipc::receive(sub)
}

/// Takes every torque sample waiting. Returns Some((torque, rejected)) once τ_k was seen: a valid
/// one gives Some(τ), an invalid one None with rejected = true. Older seqs are late: discarded.
#[inline]
fn take_torque<D: DisturbanceSource>(
    sub: &ipc::Sub<Torque>,
    k: u64,
    lp: &mut Loop<D>,
) -> Option<(Option<[f64; 2]>, bool)> {
    let mut found = None;
    while let Some(s) = ipc::receive(sub) {
        if s.seq == k {
            found = Some(if lp.valid(&s) {
                (Some([s.tau_l_nm, s.tau_r_nm]), false)
            } else {
                lp.state.rejected_total += 1;
                (None, true)
            });
        } else if s.seq < k {
            lp.state.late_total += 1;
        }
    }
    found
}

/// Safe-stop: torques are no longer applied; drain them so the buffer stays empty. They are
/// ignored by design, so they are neither late nor rejected.
#[inline]
fn drain_torque(sub: &ipc::Sub<Torque>) {
    while ipc::receive(sub).is_some() {}
}

mod common_child {
    /// Ask the kernel for SIGTERM when the parent (supervisor) dies, so no child outlives it.
    pub fn die_with_parent() {
        // SAFETY: plain prctl/getppid calls.
        unsafe {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            if libc::getppid() == 1 {
                libc::raise(libc::SIGTERM);
            }
        }
    }
}
