//! drive-bridge: the contract's plant endpoint with ODrive axes behind it, over CAN Simple.
//!
//!     drive-bridge --run-id ID --scenario FILE --config BRIDGE.toml [--rt]
//!
//! The scenario gives geometry, period, deadline and miss policy; its initial pose is the
//! odometry's origin. The order is what keeps a motor from being left energised: the buses,
//! the IPC services and the real-time set-up first (each may fail, and nothing is armed yet);
//! then start-up arms the axes (closed-loop torque control) and at once hands them to the one
//! owner of the armed state ([`OdriveDrive`]), which feeds their watchdogs while READY and
//! through the START lead and idles them on every exit; a panic or a fatal signal writes Estop
//! to the ports, twice, and nothing after it (`drive_bridge::bus::crash`).
//!
//! Exit codes: 0 run done (or stopped before START), 2 bad configuration (including a bus load
//! over 80 %), 3 start-up refused (an axis did not reach CLOSED_LOOP_CONTROL without error),
//! 4 no START within `ready_timeout_ms` (every axis IDLE), 5 bus, IPC or internal error,
//! 6 contract-version mismatch, 7 the run ended on a drive fault (Estop sent), 8 the stop was
//! not confirmed on the bus: an axis never said IDLE in a heartbeat after the bridge asked it
//! (again, then by Estop) — it is named, and may still be energised.

use anyhow::{Context, Result};
use clap::Parser;
use common::scenario::Scenario;
use contract::alloc_count::CountingAlloc;
use contract::endpoint::{describe_fault, IpcPlantTransport, MonotonicClock, NoStart, PlantEndpoint, Summary};
use contract::ipc::{self, Services};
use contract::{role, rt, Status};
use drive_bridge::bus::{crash, AxisShared, Bus};
use drive_bridge::config::{BridgeConfig, MAX_BUS_LOAD};
use drive_bridge::drive::{Axis, OdriveDrive, RunLimits};
use drive_bridge::odometry::Geometry;
use drive_bridge::startup::{self, StartupError};
use peer::PeerArgs;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[derive(Parser)]
#[command(
    name = "drive-bridge",
    version,
    about = "wmr-hil drive bridge: ODrive axes over CAN Simple as the rig's plant"
)]
struct Args {
    #[command(flatten)]
    peer: PeerArgs,
    #[arg(long)]
    config: PathBuf,
    /// Measure the CAN round trip instead of serving a run: N torque pulses on the first axis,
    /// each timed from the Set_Input_Torque hand-off to the first encoder estimate whose velocity
    /// changed; prints percentiles and exits.
    #[arg(long)]
    probe_round_trip: Option<usize>,
    /// Test hook: die at a tick of the run (`panic@TICK`, `abort@TICK`), to show the crash path.
    #[arg(long, hide = true)]
    test_crash: Option<drive_bridge::bus::crash::TestCrash>,
}

/// The exit code of a run that ended on a drive fault (as the supervisor's).
const EXIT_DRIVE_FAULT: u8 = 7;
/// The exit code of a bridge whose stop the bus did not confirm (an axis named).
const EXIT_STOP_UNCONFIRMED: u8 = 8;
/// The exit code of a bridge that was armed and READY but got no START in time.
const EXIT_NO_START: u8 = 4;

fn main() -> std::process::ExitCode {
    match run() {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            peer::say!("drive-bridge: error: {e:#}");
            let refused =
                e.chain().any(|c| matches!(c.downcast_ref::<StartupError>(), Some(StartupError::Refused { .. })));
            let code = if refused { 3 } else { peer::exit_code(e.as_ref()) };
            peer::refusal::report(code, &format!("{e:#}"));
            std::process::ExitCode::from(code)
        }
    }
}

/// What the bridge opened before anything is armed.
struct Opened {
    buses: Vec<Bus>,
    axes: Vec<Axis>,
    bus_names: Vec<String>,
    /// Dropped after the endpoint (a parameter outlives the locals of `serve`), the services
    /// before their node (fields drop in order).
    _svc: Services,
    _node: ipc::IpcNode,
    telemetry: ipc::Pub<contract::telemetry::DriveSample>,
    transport: IpcPlantTransport,
    rt_flags: u32,
}

fn run() -> Result<u8> {
    let a = Args::parse();
    peer::refusal::note(&a.peer.run_id, "plant", "drive-bridge");
    if !peer::follow_parent(&a.peer) {
        return Ok(0);
    }
    let stop = peer::stop_flag()?;
    let scn = Scenario::load(&a.peer.scenario)?;
    let cfg = BridgeConfig::load(&a.config)?;
    check_bus_loads(&cfg, &a.config, scn.sim.step_s)?;
    // from the first open port on, a panic or a fatal signal Estops every axis straight through
    // the ports, and nothing is sent after it
    let refused = crash::install();
    if !refused.is_empty() {
        peer::say!("drive-bridge: warning: no crash-path handler for signals {refused:?}: they would end the bridge without an Estop");
    }
    let mut o = open(&a, &cfg, &scn)?;
    peer::say!(
        "drive-bridge: firmware {} (CAN Simple of ODrive {})",
        cfg.firmware().label(),
        match cfg.firmware() {
            drive_bridge::cansimple::Firmware::V0_5_6 => "v3.6",
            drive_bridge::cansimple::Firmware::V0_6 => "S1, Pro, Micro",
        }
    );
    let watchdog = drive_bridge::watchdog::Spec::of(&cfg.drive);
    let (buses, axes) = (std::mem::take(&mut o.buses), std::mem::take(&mut o.axes));
    // every way out of start-up but Ok has set every axis IDLE (the armed axes' guard)
    let mut armed =
        match startup::start(cfg.firmware(), &watchdog, buses, axes, &o.bus_names, cfg.drive.startup_timeout_ms, &stop)
        {
            Ok((armed, watchdog_line)) => {
                peer::say!("drive-bridge: {watchdog_line}");
                armed
            }
            Err(StartupError::Interrupted) => {
                peer::say!("drive-bridge: interrupted during start-up: every axis set IDLE");
                return Ok(0);
            }
            Err(e) => return Err(e.into()),
        };
    peer::say!("drive-bridge: {} axes in CLOSED_LOOP_CONTROL", armed.axes().len());
    if let Some(n) = a.probe_round_trip {
        let (buses, axes) = armed.parts_mut();
        // the armed axes set IDLE as `armed` goes
        return probe(buses, axes, n, &stop).map(|()| 0);
    }
    serve(&cfg, &scn, o, armed, &stop, a.test_crash)
}

/// Buses, IPC services and the real-time set-up: everything that can fail or take long,
/// before any axis is armed.
fn open(a: &Args, cfg: &BridgeConfig, scn: &Scenario) -> Result<Opened> {
    let shared: Vec<Arc<AxisShared>> = cfg.axis.iter().map(|_| Arc::new(AxisShared::default())).collect();
    let mut buses = Vec::new();
    for b in &cfg.bus {
        let on: Vec<(u8, Arc<AxisShared>)> = cfg
            .axis
            .iter()
            .zip(&shared)
            .filter(|(x, _)| x.bus == b.name)
            .map(|(x, s)| (x.node_id, s.clone()))
            .collect();
        buses.push(Bus::open(b, cfg.firmware(), on)?);
    }
    let axes: Vec<Axis> = cfg
        .axis
        .iter()
        .zip(&shared)
        .map(|(x, s)| {
            let bus = cfg.bus.iter().position(|b| b.name == x.bus).unwrap_or(0);
            Axis::new(bus, x.node_id, x.side, x.direction, s.clone())
        })
        .collect();
    let node = ipc::node(&a.peer.run_id, contract::names::node_name::PLANT)?;
    let svc = Services::open(&node, "drive-bridge")?;
    let telemetry = ipc::publisher(&ipc::drive_service(&node, "drive-bridge")?, contract::service::DRIVE)?;
    let transport = IpcPlantTransport::open(&svc)?;
    let profile = peer::rt_profile(&scn.rig.rt, a.peer.rt || scn.rig.rt.enabled);
    let applied = peer::apply_rt("drive-bridge", &profile, peer::Loop::Plant);
    // the bus threads serve the tick: one step below it, so the tick thread wins its own CPU at
    // the boundary and they run on the other (they are not pinned)
    if let Some(p) = applied.sched_fifo_priority {
        let bus_priority = p.saturating_sub(1).max(1);
        for b in &buses {
            match b.set_fifo(bus_priority) {
                Ok(()) => peer::say!("drive-bridge: bus {} threads at SCHED_FIFO {bus_priority}", b.name),
                Err(e) => peer::say!(
                    "drive-bridge: warning: SCHED_FIFO {bus_priority} refused for bus {}'s threads ({e}): they run at normal priority",
                    b.name
                ),
            }
        }
    }
    let bus_names = cfg.bus.iter().map(|b| b.name.clone()).collect();
    Ok(Opened { buses, axes, bus_names, _node: node, _svc: svc, telemetry, transport, rt_flags: applied.flags() })
}

/// The armed axes as the plant endpoint's drive: READY until START (the watchdogs fed), the
/// run, and the exit code of how it ended.
fn serve(
    cfg: &BridgeConfig,
    scn: &Scenario,
    o: Opened,
    armed: startup::Armed,
    stop: &AtomicBool,
    test_crash: Option<crash::TestCrash>,
) -> Result<u8> {
    let r = &scn.robot;
    let geo = Geometry {
        wheel_radius_m: r.r_m,
        half_track_m: r.b_m,
        t_ahead_m: r.d_m + r.l_m,
        gear_ratio: cfg.drive.gear_ratio,
    };
    let fw_label = cfg.firmware().label();
    // the armed state's one owner, from here to the last frame (its Drop idles every axis)
    let run = RunLimits { h_s: scn.sim.step_s, max_torque_nm: scn.rig.max_torque_nm };
    let (buses, axes) = armed.into_parts();
    let mut drive = OdriveDrive::new(cfg, buses, axes, geo, scn.initial.pose, (r.m_kg, r.iz_kgm2), run)
        .with_telemetry(o.telemetry)
        .with_test_crash(test_crash);
    drive.zero_odometry();
    let pcfg = peer::plant_config(scn);
    let status = Status {
        role: role::PLANT,
        pid: std::process::id(),
        contract_version: contract::spoken_version(),
        rt_flags: o.rt_flags,
        settings: peer::settings::plant(scn, &pcfg, scn.initial.pose, Some(fw_label)),
        ..Default::default()
    };
    let mut ep = PlantEndpoint::new(pcfg, drive, MonotonicClock, o.transport, status);
    let until = rt::now_ns() + cfg.drive.ready_timeout_ms * 1_000_000;
    let start = match ep.wait_start_until(stop, until) {
        Ok(s) => s,
        Err(NoStart::Stopped) => {
            ep.shutdown();
            return Ok(stop_confirmed(&ep.drive, 0));
        }
        Err(NoStart::TimedOut) => {
            ep.shutdown();
            peer::say!(
                "drive-bridge: no START within ready_timeout_ms = {}: every axis set IDLE",
                cfg.drive.ready_timeout_ms
            );
            return Ok(stop_confirmed(&ep.drive, EXIT_NO_START));
        }
    };
    ep.drive.zero_odometry();
    let s = ep.run(start, stop);
    peer::print_stop("drive-bridge", ep.cfg.h_s, &s);
    Ok(print_end(&ep.drive, &s))
}

/// What the run left: the fault in the drive's words, refused messages, each bus's counters;
/// the exit code.
fn print_end(drive: &OdriveDrive, s: &Summary) -> u8 {
    let fault = drive.fault();
    if let Some(f) = fault {
        let estop = if drive.estop_sent() {
            "Estop sent to every axis"
        } else {
            "no Estop went out (the priority lane stayed full): IDLE only"
        };
        peer::say!("drive-bridge: drive fault: {} ({}); {estop}", describe_fault(f.code), f.what);
        if let Some(w) = drive.fault_words() {
            peer::say!("drive-bridge: drive fault: {w}");
        }
    }
    if drive.telemetry_failed() > 0 {
        peer::say!("drive-bridge: {} drive samples could not be sent", drive.telemetry_failed());
    }
    peer::print_violations("drive-bridge", &s.violations);
    for b in drive.buses() {
        let c = &b.counters;
        let g = |x: &std::sync::atomic::AtomicU64| x.load(Ordering::Relaxed);
        peer::say!(
            "drive-bridge: bus {}: {} frames out, {} in, {} bad lines, {} adapter errors, {} queue overflows, {} stale torques discarded, {} write errors, {} stop-frame writes tried again",
            b.name,
            g(&c.frames_tx),
            g(&c.frames_rx),
            g(&c.bad_lines),
            g(&c.adapter_errors),
            g(&c.send_overflow),
            g(&c.discarded_stale),
            g(&c.write_errors),
            g(&c.stop_write_retries)
        );
    }
    if drive.brake_bound_hit() {
        peer::say!("drive-bridge: the braking reached its bound (STOP_BRAKE_MAX_NS) before the robot was at rest");
    }
    stop_confirmed(drive, if fault.is_some() { EXIT_DRIVE_FAULT } else { 0 })
}

/// What the bus confirmed of the stop, in the log; `code`, or [`EXIT_STOP_UNCONFIRMED`] when an
/// axis never said IDLE (that outranks every other ending: a motor may still be energised).
fn stop_confirmed(drive: &OdriveDrive, code: u8) -> u8 {
    match drive.stop_report() {
        Some(r) if r.confirmed => {
            peer::say!("drive-bridge: stop: {}", r.words());
            code
        }
        Some(r) => {
            peer::say!("drive-bridge: stop: {}", r.words());
            EXIT_STOP_UNCONFIRMED
        }
        None => code,
    }
}

/// Prints each bus's load; one over 80 % is a config error that gives the numbers.
fn check_bus_loads(cfg: &BridgeConfig, config: &std::path::Path, h_s: f64) -> Result<()> {
    let loads = cfg.bus_loads(h_s);
    for l in &loads {
        peer::say!(
            "drive-bridge: bus {}: {} axes, {:.0} frames/s, {:.0} kbit/s worst case, {:.1} % load",
            l.bus,
            l.axes,
            l.frames_per_s,
            l.bits_per_s / 1e3,
            l.load * 100.0
        );
        if l.load > MAX_BUS_LOAD {
            return Err(common::ConfigError::out_of_range(
                &config.display().to_string(),
                &format!("bus `{}`", l.bus),
                format!(
                    "{:.1} % load ({} axes at {:.0} Hz: {:.0} frames/s, {:.0} bit/s on {} bit/s)",
                    l.load * 100.0,
                    l.axes,
                    1.0 / h_s,
                    l.frames_per_s,
                    l.bits_per_s,
                    cfg.bus.iter().find(|b| b.name == l.bus).map_or(0, |b| b.bitrate)
                ),
                "≤ 80 % (split the axes over two buses, one per side, or lower the rate)",
            )
            .into());
        }
    }

    Ok(())
}

/// The CAN round trip: torque frame handed to the send thread → the first encoder estimate that
/// reflects it (its velocity differs from the one before the pulse).
fn probe(buses: &mut [Bus], axes: &[Axis], n: usize, stop: &AtomicBool) -> Result<()> {
    use drive_bridge::cansimple::set_input_torque;
    let a = axes.first().context("no axis")?;
    let mut rt_us = Vec::with_capacity(n);
    let mut lost = 0;
    // every axis's watchdog fed every 5 ms, also while a pulse waits for its answer: the others
    // with zero, the probed one with the torque it holds
    let mut fed_ns = 0u64;
    let mut feed = |buses: &mut [Bus], held_nm: f32| {
        if rt::now_ns().saturating_sub(fed_ns) >= 5_000_000 {
            for o in &axes[1..] {
                buses[o.bus].try_send(set_input_torque(o.node, 0.0));
            }
            buses[a.bus].try_send(set_input_torque(a.node, held_nm));
            fed_ns = rt::now_ns();
        }
    };
    for i in 0..n {
        if stop.load(Ordering::Relaxed) {
            peer::say!("drive-bridge: probe interrupted after {i} of {n} pulses");
            break;
        }
        feed(buses, 0.0);
        let v0 = a.shared.encoder().map_or(f32::NAN, |e| e.vel_revps);
        let t_send = rt::now_ns();
        let pulse_nm = if i % 2 == 0 { 0.05 } else { -0.05 };
        buses[a.bus].try_send(set_input_torque(a.node, pulse_nm));
        let until = t_send + 50_000_000;
        loop {
            let e = a.shared.encoder().unwrap_or_default();
            if e.at_ns > t_send && e.vel_revps != v0 {
                rt_us.push((e.at_ns - t_send) as f64 / 1e3);
                break;
            }
            if rt::now_ns() > until || stop.load(Ordering::Relaxed) {
                lost += 1;
                break;
            }
            feed(buses, pulse_nm);
            std::hint::spin_loop();
        }
        buses[a.bus].try_send(set_input_torque(a.node, 0.0));
        let pause = rt::now_ns() + 5_000_000;
        while rt::now_ns() < pause {
            feed(buses, 0.0);
            rt::sleep_until_ns(pause.min(rt::now_ns() + 1_000_000));
        }
    }
    rt_us.sort_by(f64::total_cmp);
    let q = |p: f64| rt_us.get(((rt_us.len().max(1) - 1) as f64 * p).round() as usize).copied().unwrap_or(f64::NAN);
    println!(
        "CAN round trip (torque frame → encoder estimate reflecting it), {} pulses, {lost} lost: p50 {:.0} µs, p90 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        rt_us.len(), q(0.5), q(0.9), q(0.99), q(1.0)
    );
    Ok(())
}
