//! `supervisor run`: starts plant-proc and controller-proc, connects to every service, starts the
//! run on a common t_0, watches it (child exit, dead nodes, heartbeats, Ctrl-C), stops everything
//! and writes the report. The supervisor is not on the 1 kHz path: it reads state and torque as
//! one more subscriber with a deep buffer.

use crate::cleanup;
use crate::exit::{self, Failure, Outcome, WithCode};
use crate::report::{self, Collected, Loss, RunInfo};
use crate::simulate::{load_scenario, parse_kind};
use anyhow::{anyhow, Context};
use common::contract::{self, command_kind, phase, role, state_flags, Command, State, Status, Torque};
use common::control::ControllerKind;
use common::inject::{Inject, InjectKind};
use common::ipc::{self, Heartbeat, Services};
use common::rt::{now_ns, sleep_until_ns};
use common::scenario::MissPolicy;
use iceoryx2::service::port_factory::PortFactory;
use std::path::PathBuf;
use std::process::{Child, Command as Proc, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args, Clone)]
pub struct Args {
    #[arg(long)]
    pub scenario: PathBuf,
    /// fpp-nftsmc, smc, nftsmc or ft-nftsmc.
    #[arg(long, default_value = "fpp-nftsmc", value_parser = parse_kind)]
    pub controller: ControllerKind,
    /// Run length [s]; default the scenario's duration.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Initial pose X,Y,THETA overriding the scenario's.
    #[arg(long, value_parser = crate::simulate::parse_pose, allow_hyphen_values = true)]
    pub initial: Option<[f64; 3]>,
    /// No clock: the plant waits for each torque (as fast as the IPC goes).
    #[arg(long)]
    pub lockstep: bool,
    /// Deadline D after each tick [µs]; default the scenario's, else h/2.
    #[arg(long)]
    pub deadline_us: Option<u64>,
    /// Loop period h [µs], overriding the scenario's `sim.step_s` (the deadline default follows).
    #[arg(long)]
    pub step_us: Option<u64>,
    /// warn, hold or zero: what a missed tick means (default the scenario's `rig.miss_policy`).
    #[arg(long, value_parser = MissPolicy::parse)]
    pub miss_policy: Option<MissPolicy>,
    /// Consecutive misses after which safe-stop is commanded and the run fails (hold, zero).
    #[arg(long)]
    pub escalate_after: Option<u64>,
    /// The plant's own watchdog: ticks without a valid torque before it safe-stops by itself.
    #[arg(long)]
    pub plant_watchdog_ticks: Option<u64>,
    /// A scheduled disturbance or fault, e.g. "at=5s kind=force px=20 for=0.5s",
    /// "at=1s kind=kill", "at=2s kind=stall for=50ms" (repeatable).
    #[arg(long = "inject")]
    pub inject: Vec<String>,
    /// Real-time profile (SCHED_FIFO, mlockall, affinity, timer slack, DMA latency).
    #[arg(long)]
    pub rt: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Run folder; default runs/<UTC time>-<run id>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id (the iceoryx2 namespace); default generated.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Connect to a plant already running with this run id (a drive bridge) instead of spawning one.
    #[arg(long)]
    pub attach: bool,
    #[arg(long)]
    pub plant_bin: Option<PathBuf>,
    #[arg(long)]
    pub controller_bin: Option<PathBuf>,
    /// Do not write plots (faster; CSV and report are still written).
    #[arg(long)]
    pub no_plots: bool,
    /// How controller-proc blocks for state: listener (default) or waitset.
    #[arg(long, default_value = "listener", value_parser = ["listener", "waitset"])]
    pub controller_wait: String,
    /// Test hook: start controller-proc speaking another contract version.
    #[arg(long, hide = true)]
    pub controller_contract_version: Option<u32>,
}

/// A spawned child process; killed and reaped when dropped, so no exit path leaves one running.
pub struct ChildProc {
    pub name: &'static str,
    pub child: Child,
    pub exit: Option<std::process::ExitStatus>,
}

impl ChildProc {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
    /// Non-blocking reap; Some once it has exited.
    pub fn poll(&mut self) -> Option<std::process::ExitStatus> {
        if self.exit.is_none() {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.exit = Some(s);
            }
        }
        self.exit
    }
    /// Waits up to `ms` for a voluntary exit, then kills.
    pub fn finish(&mut self, ms: u64) {
        let until = now_ns() + ms * 1_000_000;
        while self.poll().is_none() && now_ns() < until {
            sleep_until_ns(now_ns() + 2_000_000);
        }
        if self.poll().is_none() {
            let _ = self.child.kill();
            self.exit = self.child.wait().ok();
        }
    }
}

impl Drop for ChildProc {
    fn drop(&mut self) {
        if self.poll().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn bin_path(name: &str, over: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    if let Some(p) = over {
        return Ok(p.clone());
    }
    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    let p = exe.parent().ok_or_else(|| anyhow!("supervisor has no parent folder"))?.join(name);
    if !p.exists() {
        anyhow::bail!(
            "{} not found beside the supervisor ({}); build the workspace or pass --{}-bin",
            name,
            p.display(),
            name.trim_end_matches("-proc")
        );
    }
    Ok(p)
}

pub fn generated_run_id() -> String {
    format!("r{}x{}", std::process::id(), now_ns() % 1_000_000_000)
}

/// Utility: UTC timestamp `YYYYmmddTHHMMSSZ` without a date crate.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // civil-from-days (Howard Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

struct Ports {
    state_sub: ipc::Sub<State>,
    torque_sub: ipc::Sub<Torque>,
    status_plant: ipc::Sub<Status>,
    status_ctrl: ipc::Sub<Status>,
    cmd_pub: ipc::Pub<Command>,
    cmd_notify: ipc::Notifier,
    cmd_seq: u64,
}

impl Ports {
    fn command(&mut self, kind: u32, t0_ns: u64, ticks: u64) {
        self.cmd_seq += 1;
        ipc::send(&self.cmd_pub, Command { seq: self.cmd_seq, kind, t0_ns, ticks, ..Default::default() });
        let _ = self.cmd_notify.notify();
    }
}

/// Latest status of a child, and when its heartbeat last changed.
#[derive(Default, Clone, Copy)]
pub struct Seen {
    pub status: Option<Status>,
    pub last_beat_ns: u64,
}

fn drain_status(sub: &ipc::Sub<Status>, seen: &mut Seen) {
    while let Ok(Some(s)) = sub.receive() {
        if seen.status.is_none_or(|o| o.beat != s.beat) {
            seen.last_beat_ns = now_ns();
        }
        seen.status = Some(*s);
    }
}

/// The process-wide stop flag, set by SIGINT/SIGTERM. ctrlc allows one handler per process, and
/// `bench` runs the rig several times, so it is installed once.
pub fn stop_flag() -> Result<Arc<AtomicBool>, Failure> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    // installed before any priority change, so the handler thread inherits none
    ctrlc::set_handler(move || s2.store(true, Ordering::Relaxed))
        .context("installing the SIGINT/SIGTERM handler")
        .code(exit::INTERNAL)?;
    Ok(FLAG.get_or_init(|| stop).clone())
}

pub fn run(a: Args) -> Outcome {
    let json = a.json;
    let (rep, _, out_dir) = execute(&a)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rep).code(exit::INTERNAL)?);
    } else {
        print!("{}", report::text(&rep));
        println!("run folder: {}", out_dir.display());
    }
    Ok(rep.exit_code)
}

/// One rig run: returns its report, its per-tick timing and its run folder.
pub fn execute(a: &Args) -> Result<(report::RunReport, Vec<report::TickTiming>, PathBuf), Failure> {
    let (mut scn, pose) = load_scenario(&a.scenario, a.initial, a.duration, &a.inject)?;
    let run_id = a.run_id.clone().unwrap_or_else(generated_run_id);
    contract::validate_run_id(&run_id).map_err(|e| anyhow!("--run-id: {e}")).code(exit::CONFIG)?;
    if let Some(p) = a.miss_policy {
        scn.rig.miss_policy = p;
    }
    if let Some(n) = a.escalate_after {
        scn.rig.escalate_after = n;
    }
    if let Some(n) = a.plant_watchdog_ticks {
        scn.rig.plant_watchdog_ticks = n;
    }
    if let Some(h) = a.step_us {
        scn.sim.step_s = h as f64 * 1e-6;
        if a.deadline_us.is_none() {
            scn.rig.deadline_us = None;
        }
    }
    if let Some(d) = a.deadline_us {
        scn.rig.deadline_us = Some(d);
    }
    if a.rt {
        scn.rig.rt.enabled = true;
    }
    scn.validate("command line").code(exit::CONFIG)?;
    let ticks = scn.ticks();
    let out_dir = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{run_id}", utc_stamp())));
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("creating {}", out_dir.display()))
        .code(exit::INTERNAL)?;
    // the children read exactly the scenario the supervisor resolved (CLI overrides included)
    let resolved = out_dir.join("scenario.resolved.toml");
    let text = scn.to_toml().map_err(|e| anyhow!("serialising the resolved scenario: {e}")).code(exit::INTERNAL)?;
    std::fs::write(&resolved, text).with_context(|| format!("writing {}", resolved.display())).code(exit::INTERNAL)?;

    let stop = stop_flag()?;
    let cleaned = cleanup::clean_dead_runs(&run_id);

    let mut info = RunInfo {
        run_id: run_id.clone(),
        scenario_file: a.scenario.display().to_string(),
        controller: a.controller,
        lockstep: a.lockstep,
        deadline_ns: scn.deadline_ns(),
        h_ns: (scn.sim.step_s * 1e9).round() as u64,
        initial: pose,
        miss_policy: scn.rig.miss_policy,
        pids: report::Pids { supervisor: std::process::id(), plant: None, controller: None },
        stale_runs_cleaned: cleaned,
        t0_ns: 0,
        loss: None,
        interrupted: false,
        escalated: None,
        faults: Vec::new(),
        residue: Vec::new(),
        exit_plant: None,
        exit_controller: None,
        status_plant: None,
        status_controller: None,
        rt_supervisor: None,
    };

    let result = {
        // everything iceoryx2 lives in this scope, so it is gone before the files are swept
        let r = drive(a, &scn, &resolved, &run_id, ticks, &stop, &mut info);
        let _ = ipc::clean_dead_nodes(&run_id);
        r
    };
    cleanup::remove_prefix_files(&run_id);
    info.residue = cleanup::residue(&run_id);
    let collected = result?;
    let rep = report::build(&scn, &info, &collected);
    report::write_folder(&out_dir, &scn, &info, &rep, &collected, !a.no_plots)
        .with_context(|| format!("writing the run folder {}", out_dir.display()))
        .code(exit::INTERNAL)?;
    Ok((rep, report::tick_timings(&info, &collected), out_dir))
}

/// A fault the supervisor itself carries out (stall, kill), and what became of it.
#[derive(Debug, Clone, Copy)]
pub struct SupervisorFault {
    /// Index of the entry in the scenario's `inject` list.
    pub index: usize,
    pub spec: Inject,
    pub applied_ns: Option<u64>,
    pub resumed_ns: Option<u64>,
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: plain kill(2) on a child of ours.
    unsafe { libc::kill(pid as i32, sig) };
}

/// Spawns, connects, runs and stops; returns what was collected. Children are reaped on every path.
fn drive(
    a: &Args,
    scn: &common::scenario::Scenario,
    resolved: &std::path::Path,
    run_id: &str,
    ticks: u64,
    stop: &AtomicBool,
    info: &mut RunInfo,
) -> Result<Collected, Failure> {
    let node = ipc::node(run_id, "supervisor").code(exit::INTERNAL)?;
    let svc = Services::open(&node, "supervisor").code(exit::INTERNAL)?;
    let mut hb =
        Heartbeat::new(&svc.status_supervisor, role::SUPERVISOR, "wmr/status/supervisor").code(exit::INTERNAL)?;
    hb.beat(phase::READY);
    let mut ports = Ports {
        state_sub: ipc::subscriber(&svc.state, contract::MONITOR_BUFFER, "wmr/state").code(exit::INTERNAL)?,
        torque_sub: ipc::subscriber(&svc.torque, contract::MONITOR_BUFFER, "wmr/torque").code(exit::INTERNAL)?,
        status_plant: ipc::subscriber(&svc.status_plant, 16, "wmr/status/plant").code(exit::INTERNAL)?,
        status_ctrl: ipc::subscriber(&svc.status_controller, 16, "wmr/status/controller").code(exit::INTERNAL)?,
        cmd_pub: ipc::publisher(&svc.command, "wmr/command").code(exit::INTERNAL)?,
        cmd_notify: ipc::notifier(&svc.command_event, "wmr/command/event").code(exit::INTERNAL)?,
        cmd_seq: 0,
    };

    let scenario = resolved.display().to_string();
    let spawn = |name: &'static str, bin: PathBuf, extra: Vec<String>| -> Result<ChildProc, Failure> {
        let mut cmd = Proc::new(&bin);
        cmd.arg("--run-id").arg(run_id).arg("--scenario").arg(&scenario).arg("--supervised").args(extra);
        // own process group: a terminal's Ctrl-C reaches the supervisor only, which stops the rig
        use std::os::unix::process::CommandExt;
        cmd.process_group(0).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
        let child = cmd.spawn().with_context(|| format!("starting {}", bin.display())).code(exit::INTERNAL)?;
        Ok(ChildProc { name, child, exit: None })
    };
    let mut plant = if a.attach {
        None
    } else {
        let extra = if a.lockstep { vec!["--lockstep".to_string()] } else { Vec::new() };
        Some(spawn("plant-proc", bin_path("plant-proc", &a.plant_bin).code(exit::INTERNAL)?, extra)?)
    };
    let mut extra =
        vec!["--controller".to_string(), a.controller.name().to_string(), "--wait".into(), a.controller_wait.clone()];
    if let Some(v) = a.controller_contract_version {
        extra.push("--speak-contract-version".into());
        extra.push(v.to_string());
    }
    let mut ctrl =
        spawn("controller-proc", bin_path("controller-proc", &a.controller_bin).code(exit::INTERNAL)?, extra)?;
    info.pids.plant = plant.as_ref().map(|p| p.pid());
    info.pids.controller = Some(ctrl.pid());

    // Connect: both peers READY, every endpoint present.
    let mut seen_plant = Seen::default();
    let mut seen_ctrl = Seen::default();
    let give_up = now_ns() + scn.rig.connect_timeout_ms * 1_000_000;
    let mismatch = |seen_plant: &Seen, seen_ctrl: &Seen| -> Option<Failure> {
        for (s, who) in [(seen_plant, "plant-proc"), (seen_ctrl, "controller-proc")] {
            if let Some(v) = s.status.map(|s| s.contract_version).filter(|&v| v != contract::spoken_version()) {
                return Some(Failure {
                    code: exit::CONFIG,
                    error: anyhow!(
                        "contract mismatch: {who} speaks wmr contract v{v}, this supervisor speaks v{}; rebuild both from the same source",
                        contract::spoken_version()
                    ),
                });
            }
        }
        None
    };
    loop {
        drain_status(&ports.status_plant, &mut seen_plant);
        drain_status(&ports.status_ctrl, &mut seen_ctrl);
        if let Some(f) = mismatch(&seen_plant, &seen_ctrl) {
            return Err(f);
        }
        let mut missing = Vec::new();
        if seen_plant.status.is_none_or(|s| s.phase != phase::READY) {
            missing.push("plant READY status (wmr/status/plant)");
        }
        if seen_ctrl.status.is_none_or(|s| s.phase != phase::READY) {
            missing.push("controller READY status (wmr/status/controller)");
        }
        if svc.state.dynamic_config().number_of_publishers() < 1 {
            missing.push("state publisher (plant)");
        }
        if svc.torque.dynamic_config().number_of_publishers() < 1 {
            missing.push("torque publisher (controller)");
        }
        if svc.torque.dynamic_config().number_of_subscribers() < 2 {
            missing.push("torque subscriber (plant)");
        }
        if svc.state.dynamic_config().number_of_subscribers() < 2 {
            missing.push("state subscriber (controller)");
        }
        if missing.is_empty() {
            break;
        }
        for c in plant.iter_mut().chain(std::iter::once(&mut ctrl)) {
            if let Some(st) = c.poll() {
                if st.code() == Some(i32::from(ipc::EXIT_CONTRACT_MISMATCH)) {
                    return Err(anyhow!(
                        "contract mismatch: {} does not speak wmr contract v{} as this supervisor does (its message above names its version); rebuild both from the same source",
                        c.name,
                        contract::spoken_version()
                    ))
                    .code(exit::CONFIG);
                }
                // its last status may say why: read it before giving up
                drain_status(&ports.status_plant, &mut seen_plant);
                drain_status(&ports.status_ctrl, &mut seen_ctrl);
                if let Some(f) = mismatch(&seen_plant, &seen_ctrl) {
                    return Err(f);
                }
                return Err(anyhow!(
                    "{} exited with {st} before the rig connected (its error is printed above); still missing: {}",
                    c.name,
                    missing.join(", ")
                ))
                .code(exit::PEER_LOST);
            }
        }
        if stop.load(Ordering::Relaxed) {
            return Err(anyhow!("interrupted while connecting")).code(exit::INTERRUPTED);
        }
        hb.beat(phase::READY);
        if now_ns() > give_up {
            return Err(anyhow!(
                "timed out after {} ms waiting for: {}",
                scn.rig.connect_timeout_ms,
                missing.join(", ")
            ))
            .code(exit::PEER_LOST);
        }
        sleep_until_ns(now_ns() + 1_000_000);
    }

    // The monitor runs below the loop processes' priority (and only with the real-time profile).
    if scn.rig.rt.enabled {
        let prio = scn.rig.rt.supervisor_priority;
        info.rt_supervisor = Some(match common::rt::set_fifo(prio) {
            Ok(()) => format!("SCHED_FIFO {prio}"),
            Err(e) => {
                eprintln!("supervisor: warning: SCHED_FIFO {prio} refused ({e}): monitor at normal priority");
                "normal".to_string()
            }
        });
    }

    // Start on a common t_0 a little ahead, so both peers see START before the first tick.
    let t0 = now_ns() + 20_000_000;
    info.t0_ns = t0;
    ports.command(command_kind::START, t0, ticks);
    hb.beat(phase::RUNNING);
    eprintln!(
        "supervisor: started run {run_id}: {ticks} ticks, plant pid {}, controller pid {}",
        info.pids.plant.map_or("attached".to_string(), |p| p.to_string()),
        ctrl.pid()
    );

    let mut faults: Vec<SupervisorFault> = scn
        .inject
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i.kind, InjectKind::Stall | InjectKind::Kill))
        .map(|(index, &spec)| SupervisorFault { index, spec, applied_ns: None, resumed_ns: None })
        .collect();
    let progress = crate::progress::Progress::new(ticks);
    let escalate = scn.rig.miss_policy != MissPolicy::Warn;
    let mut col = Collected::new(ticks);
    let mut next = now_ns();
    let mut stop_sent = false;
    let mut safe_stop_sent_ns: Option<u64> = None;
    let mut next_node_check = now_ns();
    let period = 1_000_000u64;
    loop {
        next += period;
        sleep_until_ns(next);
        let now = now_ns();
        col.drain(&ports.state_sub, &ports.torque_sub);
        drain_status(&ports.status_plant, &mut seen_plant);
        drain_status(&ports.status_ctrl, &mut seen_ctrl);
        progress.update(&col);
        if col.final_state.is_some() {
            break;
        }
        if stop.load(Ordering::Relaxed) && !stop_sent {
            info.interrupted = true;
            ports.command(command_kind::STOP, 0, 0);
            stop_sent = true;
        }
        // scheduled rig faults, keyed to the plant's simulation time
        let t_sim = col.last_state.map_or(0.0, |s| s.t_s);
        for f in faults.iter_mut() {
            if f.applied_ns.is_none() && t_sim >= f.spec.at_s && ctrl.exit.is_none() {
                f.applied_ns = Some(now);
                signal(ctrl.pid(), if f.spec.kind == InjectKind::Kill { libc::SIGKILL } else { libc::SIGSTOP });
            }
            if let (Some(at), None, InjectKind::Stall) = (f.applied_ns, f.resumed_ns, f.spec.kind) {
                if now >= at + (f.spec.for_s.unwrap_or(0.0) * 1e9) as u64 {
                    f.resumed_ns = Some(now);
                    signal(ctrl.pid(), libc::SIGCONT);
                }
            }
        }
        // deadline policy: N misses in a row → safe-stop, and the run fails
        if escalate && info.escalated.is_none() && info.loss.is_none() && col.miss_run >= scn.rig.escalate_after {
            ports.command(command_kind::SAFE_STOP, 0, 0);
            safe_stop_sent_ns = Some(now);
            info.escalated =
                Some(report::Escalation { at_s: t_sim, consecutive_misses: col.miss_run, commanded_ns: now });
        }
        // watchdog: a child that exited, a node iceoryx2 sees dead, or a silent heartbeat
        let mut node_dead: Option<&'static str> = None;
        if now >= next_node_check {
            // slow path (allocates): every 20 ms
            next_node_check = now + 20_000_000;
            if let Ok(nodes) = ipc::list_nodes(run_id) {
                for (name, dead) in nodes {
                    if dead && (name == "controller" || name == "plant") {
                        node_dead = Some(if name == "plant" { "plant" } else { "controller" });
                    }
                }
            }
        }
        let stalled_by_us =
            faults.iter().any(|f| f.spec.kind == InjectKind::Stall && f.applied_ns.is_some() && f.resumed_ns.is_none());
        let ctrl_silent = !stalled_by_us && seen_ctrl.last_beat_ns > 0 && now > seen_ctrl.last_beat_ns + 1_000_000_000;
        // a child that exits at the end of the run has already published (or received) the final
        // state: drain before calling anything a loss
        if ctrl.poll().is_some() || plant.as_mut().is_some_and(|p| p.poll().is_some()) {
            col.drain(&ports.state_sub, &ports.torque_sub);
            if col.final_state.is_some() {
                break;
            }
        }
        if info.loss.is_none() {
            let ctrl_exit = ctrl.poll();
            if ctrl_exit.is_some() || node_dead == Some("controller") || ctrl_silent {
                let how = match ctrl_exit {
                    Some(st) => format!("controller-proc exited: {st}"),
                    None if ctrl_silent => "controller heartbeat silent for 1 s".to_string(),
                    None => "controller node dead (iceoryx2)".to_string(),
                };
                let mut loss = Loss::new("controller", &how, now, col.last_torque_sent_ns);
                // protect the robot first; cleaning the dead node's resources takes milliseconds
                ports.command(command_kind::SAFE_STOP, 0, 0);
                safe_stop_sent_ns = Some(now_ns());
                loss.safe_stop_commanded_ns = safe_stop_sent_ns;
                loss.stale_nodes_cleaned = ipc::clean_dead_nodes(run_id).unwrap_or_default();
                info.loss = Some(loss);
            } else {
                let plant_exit = plant.as_mut().and_then(|p| p.poll());
                if plant_exit.is_some() || node_dead == Some("plant") {
                    let how = plant_exit
                        .map_or("plant node dead (iceoryx2)".to_string(), |st| format!("plant-proc exited: {st}"));
                    let mut loss = Loss::new("plant", &how, now, col.last_state_published_ns);
                    loss.stale_nodes_cleaned = ipc::clean_dead_nodes(run_id).unwrap_or_default();
                    info.loss = Some(loss);
                    ports.command(command_kind::STOP, 0, 0);
                    break;
                }
            }
        }
        // after safe-stop: let the robot come to rest (or 2 s), then end the run
        if let Some(t) = safe_stop_sent_ns {
            let at_rest = col.last_state.is_some_and(|s| s.flags & state_flags::AT_REST != 0);
            if (at_rest || now > t + 2_000_000_000) && !stop_sent {
                ports.command(command_kind::STOP, 0, 0);
                stop_sent = true;
            }
        }
        // a plant that says nothing for 2 s while running is lost too
        if info.loss.is_none() && col.last_state_ns > 0 && now > col.last_state_ns + 2_000_000_000 && !a.lockstep {
            info.loss = Some(Loss::new("plant", "no state for 2 s", now, col.last_state_published_ns));
            ports.command(command_kind::STOP, 0, 0);
            break;
        }
    }
    progress.finish();
    // the rest (stopping, reaping, the report, plots) is not real-time work
    if scn.rig.rt.enabled {
        common::rt::set_normal();
    }
    // resume a stalled controller so it can exit, stop everything that still runs, and reap it
    for f in faults.iter_mut() {
        if f.spec.kind == InjectKind::Stall && f.applied_ns.is_some() && f.resumed_ns.is_none() {
            f.resumed_ns = Some(now_ns());
            signal(ctrl.pid(), libc::SIGCONT);
        }
    }
    if !stop_sent {
        ports.command(command_kind::STOP, 0, 0);
    }
    ctrl.finish(3000);
    if let Some(p) = plant.as_mut() {
        p.finish(3000);
    }
    col.drain(&ports.state_sub, &ports.torque_sub);
    drain_status(&ports.status_plant, &mut seen_plant);
    drain_status(&ports.status_ctrl, &mut seen_ctrl);
    info.faults = faults;
    info.exit_plant = plant.as_ref().and_then(|p| p.exit.map(|s| s.to_string()));
    info.exit_controller = ctrl.exit.map(|s| s.to_string());
    info.status_plant = seen_plant.status;
    info.status_controller = seen_ctrl.status;
    hb.beat(phase::DONE);
    Ok(col)
}
