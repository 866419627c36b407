//! The run itself: connect to both peers, START on a common t_0, watch the run, then bring the
//! rig down and reap the children. This module is the shell: it opens the ports, spawns and
//! reaps, drains and validates ([`crate::run::collect`]), observes the peers (exit, dead or vanished
//! node, heartbeat, states) and carries out what the run's state machine ([`machine`]) decides:
//! every rule of when to SAFE_STOP, STOP and end lives there, tested on a virtual clock. Not
//! on the 1 kHz path: the supervisor reads state and torque as one more subscriber with a deep
//! buffer.

mod causes;
pub mod connect;
pub mod machine;
mod watch;

use crate::exit::{self, Failure, WithCode};
use crate::output::report::RunInfo;
use crate::output::report::SupervisorFault;
use crate::run::collect::{Collected, Seen};
use crate::run::launch::{bin_path, Args, ChildProc};
use crate::run::settings::Expected;
use anyhow::{anyhow, Context};
use common::inject::InjectKind;
use connect::{Connect, ConnectObs, ConnectStep};
use contract::check::RunShape;
use contract::ipc::{self, Heartbeat, Services};
use contract::names::{self, service as s};
use contract::rt::{now_ns, sleep_until_ns};
use contract::{command_kind, phase, role, timing, Command, State, Status, Torque};
use iceoryx2::service::port_factory::PortFactory;
use machine::Monitor;
use std::path::PathBuf;
use std::process::{Command as Proc, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use verdict::catalogue::ev;
use watch::{event, teardown, watch, Ends, Watch};

/// After the run, how long the children get to exit on their own before they are killed [ms].
const CHILD_EXIT_WAIT_MS: u64 = 2000;

struct Ports {
    state_sub: ipc::Sub<State>,
    torque_sub: ipc::Sub<Torque>,
    status_plant: ipc::Sub<Status>,
    status_ctrl: ipc::Sub<Status>,
    cmd_pub: ipc::Pub<Command>,
    cmd_notify: ipc::Notifier,
    cmd_seq: u64,
    /// Live injection requests (`supervisor inject`); None if the service could not be opened.
    inject_sub: Option<ipc::Sub<contract::InjectRequest>>,
    /// A drive bridge's samples (`wmr/drive`); None if the service could not be opened.
    drive_sub: Option<ipc::Sub<contract::telemetry::DriveSample>>,
}

impl Ports {
    /// Connects the monitor's subscribers to the publishers that connect saw, before START: a
    /// publisher gone before the monitor's first receive is lost to it ([`ipc::connect`]). A
    /// lockstep run of 200 ticks is over in a few ms, and a loaded machine can keep the monitor
    /// from running that long: the run ended with 0 states received and "plant lost" when the
    /// plant exited after FINAL (CI, about 1 run in 10 on a loaded machine).
    fn connect_subscribers(&self) -> Result<(), Failure> {
        ipc::connect(&self.state_sub, s::STATE).code(exit::INTERNAL)?;
        ipc::connect(&self.torque_sub, s::TORQUE).code(exit::INTERNAL)?;
        if let Some(d) = &self.drive_sub {
            ipc::connect(d, s::DRIVE).code(exit::INTERNAL)?;
        }
        Ok(())
    }

    /// Sends a command; a failed send is retried every millisecond up to
    /// [`timing::COMMAND_SEND_RETRIES`] times and each retry is counted in `retries` (the report
    /// shows them). Returns whether it went out.
    fn command(&mut self, kind: u32, t0_ns: u64, ticks: u64, retries: &mut u64) -> bool {
        self.send(Command { kind, t0_ns, ticks, ..Default::default() }, retries)
    }

    /// Sends `c` with the next seq (see [`Ports::command`]).
    fn send(&mut self, mut c: Command, retries: &mut u64) -> bool {
        self.cmd_seq += 1;
        c.seq = self.cmd_seq;
        for attempt in 0..=timing::COMMAND_SEND_RETRIES {
            if ipc::send(&self.cmd_pub, c).is_ok() {
                ipc::notify(&self.cmd_notify);
                return true;
            }
            if attempt < timing::COMMAND_SEND_RETRIES {
                *retries += 1;
                sleep_until_ns(now_ns() + 1_000_000);
            }
        }
        false
    }
}

/// Before START: the statuses only tell READY and the contract version.
fn drain_seen(sub: &ipc::Sub<Status>, seen: &mut Seen) {
    while let Some(st) = ipc::receive(sub) {
        seen.note(st, now_ns());
    }
}

/// SCHED_FIFO at `prio` for the monitor, or normal priority with a warning; in words, for the
/// report.
fn monitor_priority(prio: u8) -> String {
    match contract::rt::set_fifo(prio) {
        Ok(()) => format!("SCHED_FIFO {prio}"),
        Err(e) => {
            crate::say!("supervisor: warning: SCHED_FIFO {prio} refused ({e}): monitor at normal priority");
            "normal".to_string()
        }
    }
}

/// The run.mcap recorder in the run folder (a recording that cannot start never stops the run:
/// it says why on stderr).
fn start_recorder(
    a: &Args,
    scn: &common::scenario::Scenario,
    resolved: &std::path::Path,
    h_ns: u64,
) -> Option<crate::output::mcap::Recorder> {
    let dir = resolved.parent()?;
    let clock = crate::output::mcap::RunClock { lockstep: a.lockstep, h_ns };
    match crate::output::mcap::Recorder::start(&crate::output::mcap::path_in(dir), scn, clock, a.live) {
        Ok(r) => Some(r),
        Err(e) => {
            crate::say!("supervisor: warning: no run.mcap for this run: {e:#}");
            None
        }
    }
}

/// Starts the peers the run does not attach to: plant-proc (unless `--attach`), and
/// controller-proc or, with `--remote-controller`, the plant side's wmr-gateway (unless
/// `--attach-controller` without a remote). Each in its own process group.
fn spawn_peers(
    a: &Args,
    scn: &common::scenario::Scenario,
    resolved: &std::path::Path,
    run_id: &str,
) -> Result<(Option<ChildProc>, Option<ChildProc>), Failure> {
    let scenario = resolved.display().to_string();
    let spawn = |name: &'static str, bin: PathBuf, extra: Vec<String>| -> Result<ChildProc, Failure> {
        let mut cmd = Proc::new(&bin);
        cmd.arg("--run-id").arg(run_id).arg("--scenario").arg(&scenario).arg("--supervised").args(extra);
        // so the child can tell its parent died before it asked to die with it
        cmd.env(contract::rt::PARENT_PID_ENV, std::process::id().to_string());
        // own process group: a terminal's Ctrl-C reaches the supervisor only, which stops the rig
        use std::os::unix::process::CommandExt;
        // the gateway's stdout carries its link events to us; the rest print nothing we need
        let out = if name == "wmr-gateway" { Stdio::piped() } else { Stdio::null() };
        // its stderr reaches ours through the printer: a paused terminal holds up no peer
        cmd.process_group(0).stdin(Stdio::null()).stdout(out).stderr(Stdio::piped());
        let mut child = cmd.spawn().with_context(|| format!("starting {}", bin.display())).code(exit::INTERNAL)?;
        if let Some(err) = child.stderr.take() {
            crate::run::printer::forward_as(err, name);
        }
        Ok(ChildProc { name, child, exit: None })
    };
    let plant = if a.attach {
        None
    } else {
        let mut extra = if a.lockstep { vec!["--lockstep".to_string()] } else { Vec::new() };
        if a.lockstep && a.spin_us > 0 {
            extra.extend(["--spin-us".to_string(), a.spin_us.to_string()]);
        }
        fmu_args(&mut extra, &a.plant_fmu, &a.plant_map);
        Some(spawn("plant-proc", bin_path("plant-proc", &a.plant_bin).code(exit::INTERNAL)?, extra)?)
    };
    let mut extra =
        vec!["--controller".to_string(), a.controller.name().to_string(), "--wait".into(), a.controller_wait.clone()];
    if a.spin_us > 0 {
        extra.extend(["--spin-us".to_string(), a.spin_us.to_string()]);
    }
    fmu_args(&mut extra, &a.controller_fmu, &a.controller_map);
    if let Some(v) = a.controller_contract_version {
        extra.push("--speak-contract-version".into());
        extra.push(v.to_string());
    }
    let ctrl = match &a.remote_controller {
        // an outside controller on this host: nothing to spawn, its node is watched instead
        None if a.attach_controller => None,
        // the controller is on another host: its side of the run arrives through the gateway
        Some(ep) => spawn("wmr-gateway", bin_path("wmr-gateway", &a.gateway_bin).code(exit::INTERNAL)?, {
            let mut g = vec!["--side".into(), "plant".into(), "--listen".into(), ep.clone()];
            match &a.link_certs {
                Some(d) => g.extend(["--certs".into(), d.display().to_string()]),
                None => g.push("--insecure-plaintext".into()),
            }
            // the link is on the loop's path: with the real-time profile it runs at the
            // controller's priority (below the plant's)
            if scn.rig.rt.enabled {
                g.extend(["--rt-priority".into(), scn.rig.rt.controller_priority.to_string()]);
            }
            g
        })
        .map(Some)?,
        None => {
            Some(spawn("controller-proc", bin_path("controller-proc", &a.controller_bin).code(exit::INTERNAL)?, extra)?)
        }
    };
    Ok((plant, ctrl))
}

/// What `connect` works on: the supervisor's ports and the children.
struct Peers<'a> {
    run_id: &'a str,
    ports: &'a Ports,
    svc: &'a Services,
    hb: &'a mut Heartbeat,
    plant: &'a mut Option<ChildProc>,
    ctrl: &'a mut Option<ChildProc>,
}

/// How the connect phase ended, when it did not fail.
enum Connected {
    Ready,
    /// SIGINT/SIGTERM first; what was still missing.
    Interrupted(Vec<&'static str>),
}

/// The connect phase: both peers READY and every endpoint present, bounded by the scenario's
/// connect timeout; the rules are [`connect::Connect`]'s.
fn connect(
    p: Peers,
    scn: &common::scenario::Scenario,
    exp: &Expected,
    stop: &AtomicU32,
    seen_plant: &mut Seen,
    seen_ctrl: &mut Seen,
) -> Result<Connected, Failure> {
    let Peers { run_id, ports, svc, hb, plant, ctrl } = p;
    let connect = Connect::new(now_ns(), scn.rig.connect_timeout_ms * 1_000_000);
    loop {
        drain_seen(&ports.status_plant, seen_plant);
        drain_seen(&ports.status_ctrl, seen_ctrl);
        let missing = missing_endpoints(svc, seen_plant, seen_ctrl);
        let exited = plant.iter_mut().chain(ctrl.iter_mut()).find_map(|c| c.poll().map(|st| (c.name, st)));
        let refusal = contract::refusal::read(run_id);
        let obs = ConnectObs {
            now_ns: now_ns(),
            missing: missing.len(),
            mismatch: mismatch(seen_plant, seen_ctrl, exp).is_some(),
            refused: refusal.is_some(),
            peer_exited: exited.is_some(),
            interrupts: stop.load(Ordering::Relaxed),
        };
        match connect.step(&obs) {
            ConnectStep::Wait => {
                hb.beat(phase::READY);
                sleep_until_ns(now_ns() + 1_000_000);
            }
            ConnectStep::Start => {
                // every publisher is there now: the monitor's subscribers connect to them
                ports.connect_subscribers()?;
                return Ok(Connected::Ready);
            }
            ConnectStep::Mismatch => return Err(mismatch(seen_plant, seen_ctrl, exp).expect("a mismatch was seen")),
            ConnectStep::Refused => {
                let (program, words) = refusal.expect("a refusal was read");
                return Err(anyhow!(
                    "{program} refused its configuration (exit 2) before the rig connected: \"{words}\""
                ))
                .code(exit::CONFIG);
            }
            ConnectStep::PeerExited => {
                let (name, st) = exited.expect("a peer exited");
                if st.code() == Some(i32::from(ipc::EXIT_CONTRACT_MISMATCH)) {
                    return Err(anyhow!(
                        "contract mismatch: {name} does not speak wmr contract v{} as this supervisor does (its message above names its version); rebuild both from the same source",
                        contract::spoken_version()
                    ))
                    .code(exit::CONFIG);
                }
                // its last status may say why: read it before giving up
                drain_seen(&ports.status_plant, seen_plant);
                drain_seen(&ports.status_ctrl, seen_ctrl);
                if let Some(f) = mismatch(seen_plant, seen_ctrl, exp) {
                    return Err(f);
                }
                if st.code() == Some(i32::from(exit::CONFIG)) {
                    // a peer that refused its configuration (a bad FMU mapping, a bad bridge
                    // config): a configuration error, in its own words, not a lost peer
                    let words = crate::run::printer::last_error(name, std::time::Duration::from_millis(500));
                    let words = words.map_or("its error is printed above".into(), |w| format!("\"{}\"", w.trim()));
                    return Err(anyhow!("{name} refused its configuration (exit 2) before the rig connected: {words}"))
                        .code(exit::CONFIG);
                }
                return Err(anyhow!(
                    "{name} exited with {st} before the rig connected (its error is printed above); still missing: {}",
                    missing.join(", ")
                ))
                .code(exit::PEER_LOST);
            }
            ConnectStep::Interrupted => return Ok(Connected::Interrupted(missing)),
            ConnectStep::TimedOut => {
                return Err(anyhow!(
                    "timed out after {} ms waiting for: {}",
                    scn.rig.connect_timeout_ms,
                    missing.join(", ")
                ))
                .code(exit::PEER_LOST)
            }
        }
    }
}

/// A peer whose status speaks another contract version, or states settings other than the
/// supervisor's ([`crate::run::settings`]), as the error that names both.
fn mismatch(seen_plant: &Seen, seen_ctrl: &Seen, exp: &Expected) -> Option<Failure> {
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
    let mut diffs = Vec::new();
    for (s, who, e) in [(seen_plant, "plant", &exp.plant), (seen_ctrl, "controller", &exp.controller)] {
        if let Some(st) = s.status {
            diffs.extend(crate::run::settings::differences(who, e, &st.settings));
        }
    }
    if !diffs.is_empty() {
        return Some(Failure {
            code: exit::CONFIG,
            error: anyhow!(
                "START refused: the peers do not run what this supervisor runs:\n  {}\n(start every peer with the supervisor's scenario file and options, or give the supervisor theirs)",
                diffs.join("\n  ")
            ),
        });
    }
    None
}

/// What the connect phase still waits for: both READY statuses and every port of the contract.
fn missing_endpoints(svc: &Services, plant: &Seen, ctrl: &Seen) -> Vec<&'static str> {
    let mut missing = Vec::new();
    if plant.status.is_none_or(|s| s.phase != phase::READY) {
        missing.push("plant READY status (wmr/status/plant)");
    }
    if ctrl.status.is_none_or(|s| s.phase != phase::READY) {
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
    missing
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: plain kill(2) on a child of ours.
    unsafe { libc::kill(pid as i32, sig) };
}

/// The supervisor's subscriber of an optional service (drive samples, live injection), if the
/// service opened: a warning saying `what` is missing if not.
fn optional_subscriber<T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy>(
    svc: &Result<ipc::PubSub<T>, ipc::IpcError>,
    buffer: usize,
    service: &'static str,
    what: &str,
) -> Option<ipc::Sub<T>> {
    let sub = svc
        .as_ref()
        .map_err(|e| e.to_string())
        .and_then(|svc| ipc::subscriber(svc, buffer, service).map_err(|e| e.to_string()));
    match sub {
        Ok(sub) => Some(sub),
        Err(e) => {
            crate::say!("supervisor: warning: no {what}: {e}");
            None
        }
    }
}

/// `report.partial.json` in the run folder, written from now on (a warning if it cannot be).
fn start_partial(dir: &std::path::Path) -> Option<crate::output::partial::Partial> {
    match crate::output::partial::Partial::start(dir) {
        Ok(p) => Some(p),
        Err(e) => {
            crate::say!("supervisor: warning: no {}: {e}", crate::output::partial::FILE);
            None
        }
    }
}

/// The faults the supervisor carries out itself (stall, kill), from the scenario's list.
fn supervisor_faults(scn: &common::scenario::Scenario) -> Vec<SupervisorFault> {
    scn.inject
        .iter()
        .enumerate()
        .filter(|(_, i)| matches!(i.kind, InjectKind::Stall | InjectKind::Kill))
        .map(|(index, &spec)| SupervisorFault { index, spec, applied_ns: None, resumed_ns: None })
        .collect()
}

impl Ports {
    /// The supervisor's ends of the run's services (the optional ones, inject and drive, are
    /// added by the caller, who owns their services).
    fn open(svc: &Services) -> Result<Ports, Failure> {
        Ok(Ports {
            state_sub: ipc::subscriber(&svc.state, names::MONITOR_BUFFER, s::STATE).code(exit::INTERNAL)?,
            torque_sub: ipc::subscriber(&svc.torque, names::MONITOR_BUFFER, s::TORQUE).code(exit::INTERNAL)?,
            status_plant: ipc::subscriber(&svc.status_plant, 16, s::STATUS_PLANT).code(exit::INTERNAL)?,
            status_ctrl: ipc::subscriber(&svc.status_controller, 16, s::STATUS_CONTROLLER).code(exit::INTERNAL)?,
            cmd_pub: ipc::publisher(&svc.command, s::COMMAND).code(exit::INTERNAL)?,
            cmd_notify: ipc::notifier(&svc.command_event, s::COMMAND_EVENT).code(exit::INTERNAL)?,
            cmd_seq: 0,
            inject_sub: None,
            drive_sub: None,
        })
    }
}

/// Spawns, connects, runs and stops; returns what was collected. Children are reaped on every path.
pub fn drive(
    a: &Args,
    scn: &common::scenario::Scenario,
    resolved: &std::path::Path,
    run_id: &str,
    ticks: u64,
    stop: &AtomicU32,
    info: &mut RunInfo,
) -> Result<Collected, Failure> {
    let node = ipc::node(run_id, names::node_name::SUPERVISOR).code(exit::INTERNAL)?;
    let svc = Services::open(&node, "supervisor").code(exit::INTERNAL)?;
    let mut hb = Heartbeat::new(&svc.status_supervisor, role::SUPERVISOR, s::STATUS_SUPERVISOR).code(exit::INTERNAL)?;
    hb.beat(phase::READY);
    let mut ports = Ports::open(&svc)?;
    // the drive-telemetry service, for as long as this scope (a plant without drives never
    // publishes on it)
    let drive_svc = ipc::drive_service(&node, "supervisor");
    ports.drive_sub = optional_subscriber(&drive_svc, names::MONITOR_BUFFER, s::DRIVE, "drive telemetry");
    // the run's inject service lives as long as this scope (the node owns it); a rig without it
    // still runs, and says why on stderr
    let inject_svc = ipc::inject_service(&node, true);
    ports.inject_sub = optional_subscriber(&inject_svc, 16, s::INJECT, "live injection");
    let mut retries_n = 0u64;
    let retries = &mut retries_n;

    let (mut plant, mut ctrl) = spawn_peers(a, scn, resolved, run_id)?;
    let link = link_watch(a, &mut ctrl);
    info.pids.plant = plant.as_ref().map(|p| p.pid());
    info.pids.controller = ctrl.as_ref().map(|c| c.pid());

    // Connect: both peers READY, every endpoint present.
    crate::say!("supervisor: run {run_id}: connecting (up to {} ms)", scn.rig.connect_timeout_ms);
    let mut seen_plant = Seen::default();
    let mut seen_ctrl = Seen::default();
    let peers = Peers { run_id, ports: &ports, svc: &svc, hb: &mut hb, plant: &mut plant, ctrl: &mut ctrl };
    let exp = crate::run::settings::expected(scn, a.controller);
    let connected = match connect(peers, scn, &exp, stop, &mut seen_plant, &mut seen_ctrl) {
        Ok(c) => c,
        Err(f) => {
            leave_before_start(&mut plant, &mut ctrl);
            return Err(f);
        }
    };
    if let Connected::Interrupted(missing) = connected {
        // nothing ran: the report says so, and the children are reaped on the way out
        crate::say!("supervisor: interrupted while connecting; still missing: {}", missing.join(", "));
        info.run_end = Some(Monitor::interrupted_connecting(now_ns()));
        info.interrupted = true;
        let shape = RunShape { ticks, h_ns: info.h_ns, t0_ns: None, max_torque_nm: scn.rig.max_torque_nm };
        let analysis = crate::run::analyse::Analysis::new(scn, a.lockstep, info.h_ns, 0);
        hb.beat(phase::DONE);
        crate::run::launch::finish_all(ctrl.iter_mut().chain(plant.as_mut()), 0);
        info.exit_plant = plant.as_ref().and_then(|p| p.exit.map(|s| s.to_string()));
        info.exit_controller = ctrl.as_ref().and_then(|c| c.exit.map(|s| s.to_string()));
        info.link = link.map(|l| l.finish(a.remote_controller.as_deref().unwrap_or(""), now_ns()));
        return Ok(Collected::new(shape, seen_plant, seen_ctrl, analysis));
    }

    // the monitor runs below the loop processes' priority (and only with the real-time profile)
    info.rt_supervisor = scn.rig.rt.enabled.then(|| monitor_priority(scn.rig.rt.supervisor_priority));

    // run.mcap, written while the run goes, started before START (in lockstep the first states
    // follow START at once)
    let recorder = start_recorder(a, scn, resolved, info.h_ns);
    // Start on a common t_0 a little ahead, so both peers see START before the first tick.
    let t0 = now_ns() + timing::START_LEAD_NS;
    info.t0_ns = t0;
    if !ports.command(command_kind::START, t0, ticks, retries) {
        return Err(anyhow!("START could not be sent on {}", s::COMMAND)).code(exit::INTERNAL);
    }
    hb.beat(phase::RUNNING);
    crate::say!(
        "supervisor: started run {run_id}: {ticks} ticks, plant pid {}, controller pid {}",
        info.pids.plant.map_or("attached".to_string(), |p| p.to_string()),
        info.pids.controller.map_or("attached".to_string(), |p| p.to_string()),
    );

    let mut faults = supervisor_faults(scn);
    let shape =
        RunShape { ticks, h_ns: info.h_ns, t0_ns: (!a.lockstep).then_some(t0), max_torque_nm: scn.rig.max_torque_nm };
    let warmup = crate::output::report::warmup_ticks(scn, info) as u64;
    let analysis = crate::run::analyse::Analysis::new(scn, a.lockstep, info.h_ns, warmup);
    let mut col = Collected::new(shape, seen_plant, seen_ctrl, analysis);
    col.tap = recorder.as_ref().map(|r| r.tap.clone());
    col.partial = resolved.parent().and_then(start_partial);
    if let (Some(l), Some(r)) = (&link, &recorder) {
        l.record_into(r.tap.clone());
    }
    event(&col, ev::START, &format!("{ticks} ticks, t0 {t0} ns"));
    let w = Watch { a, scn, run_id, ticks, stop, ports: &mut ports, retries, plant: &mut plant, ctrl: &mut ctrl };
    info.run_end = watch(w, &mut col, &mut faults, info, t0);
    let ends = Ends { plant: &mut plant, ctrl: &mut ctrl, link, recorder };
    teardown(ends, &mut col, faults, &mut ports, scn, info, retries_n);
    hb.beat(phase::DONE);
    Ok(col)
}

/// The gateway's link events and summary (JSON lines on its stdout), with a remote controller.
fn link_watch(a: &Args, ctrl: &mut Option<ChildProc>) -> Option<crate::run::link::LinkWatch> {
    a.remote_controller
        .as_ref()
        .and_then(|_| ctrl.as_mut().and_then(|c| c.child.stdout.take()))
        .map(crate::run::link::LinkWatch::start)
}

/// A run that ends before START (a mismatch, a peer that exited, the connect timeout): the
/// peers still running are asked to go (SIGTERM) and given [`CHILD_EXIT_WAIT_MS`] to leave their
/// services whole before they are killed. A peer killed in the middle of opening its services
/// leaves its half-registered ports for the sweep to clean (a node that died mid-set-up).
fn leave_before_start(plant: &mut Option<ChildProc>, ctrl: &mut Option<ChildProc>) {
    for c in plant.iter_mut().chain(ctrl.iter_mut()) {
        if c.poll().is_none() {
            signal(c.pid(), libc::SIGTERM);
        }
    }
    crate::run::launch::finish_all(ctrl.iter_mut().chain(plant.as_mut()), CHILD_EXIT_WAIT_MS);
}

/// `--fmu FILE --map MAP` for a child, when the run gives them.
fn fmu_args(extra: &mut Vec<String>, fmu: &Option<PathBuf>, map: &Option<PathBuf>) {
    if let (Some(f), Some(m)) = (fmu, map) {
        extra.extend(["--fmu".into(), f.display().to_string(), "--map".into(), m.display().to_string()]);
    }
}
