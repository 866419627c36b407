//! drive-bridge: the contract's plant endpoint with ODrive axes behind it, over CAN Simple.
//!
//!     drive-bridge --run-id ID --scenario FILE --config BRIDGE.toml [--rt]
//!
//! The scenario gives geometry, period, deadline and miss policy; its initial pose is the
//! odometry's origin. Start-up (closed-loop torque control on every axis) happens before READY.
//!
//! Exit codes: 0 run done, 2 bad configuration (including a bus load over 80 %), 3 start-up
//! refused (an axis did not reach CLOSED_LOOP_CONTROL without error), 5 bus, IPC or internal
//! error, 6 contract-version mismatch.

use anyhow::{Context, Result};
use clap::Parser;
use common::scenario::Scenario;
use contract::alloc_count::CountingAlloc;
use contract::endpoint::{describe_fault, IpcPlantTransport, MonotonicClock, PlantConfig, PlantEndpoint};
use contract::ipc::{self, Services};
use contract::{role, rt, Status};
use drive_bridge::bus::{AxisShared, Bus};
use drive_bridge::config::{BridgeConfig, MAX_BUS_LOAD};
use drive_bridge::drive::{Axis, OdriveDrive};
use drive_bridge::odometry::Geometry;
use drive_bridge::startup::{self, StartupRefused};
use peer::PeerArgs;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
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
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("drive-bridge: error: {e:#}");
            let code = if e.chain().any(|c| c.downcast_ref::<StartupRefused>().is_some()) {
                3
            } else {
                peer::exit_code(e.as_ref())
            };
            std::process::ExitCode::from(code)
        }
    }
}

fn run() -> Result<()> {
    let a = Args::parse();
    if !peer::follow_parent(&a.peer) {
        return Ok(());
    }
    let stop = peer::stop_flag()?;
    let scn = Scenario::load(&a.peer.scenario)?;
    let cfg = BridgeConfig::load(&a.config)?;
    let h_s = scn.sim.step_s;
    check_bus_loads(&cfg, &a.config, h_s)?;

    // buses and axes, then start-up: all before READY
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
            Axis::new(
                cfg.bus.iter().position(|b| b.name == x.bus).unwrap_or(0),
                x.node_id,
                x.side,
                x.direction,
                s.clone(),
            )
        })
        .collect();
    let names: Vec<String> = cfg.bus.iter().map(|b| b.name.clone()).collect();
    eprintln!(
        "drive-bridge: firmware {} (CAN Simple of ODrive {})",
        cfg.firmware().label(),
        match cfg.firmware() {
            drive_bridge::cansimple::Firmware::V0_5_6 => "v3.6",
            drive_bridge::cansimple::Firmware::V0_6 => "S1, Pro, Micro",
        }
    );
    if let Err(e) = startup::start(cfg.firmware(), &mut buses, &axes, &names, cfg.drive.startup_timeout_ms) {
        for a in &axes {
            buses[a.bus].send(drive_bridge::cansimple::set_axis_state(a.node, 1));
        }
        return Err(e.into());
    }
    eprintln!("drive-bridge: {} axes in CLOSED_LOOP_CONTROL", axes.len());
    if let Some(n) = a.probe_round_trip {
        return probe(&mut buses, &axes, n);
    }
    let r = &scn.robot;
    let geo = Geometry {
        wheel_radius_m: r.r_m,
        half_track_m: r.b_m,
        t_ahead_m: r.d_m + r.l_m,
        gear_ratio: cfg.drive.gear_ratio,
    };
    let node = ipc::node(&a.peer.run_id, contract::names::node_name::PLANT)?;
    let svc = Services::open(&node, "drive-bridge")?;
    let telemetry = ipc::publisher(&ipc::drive_service(&node, "drive-bridge")?, contract::service::DRIVE)?;
    let mut drive = OdriveDrive::new(&cfg, buses, axes, geo, scn.initial.pose, r.m_kg).with_telemetry(telemetry);
    let transport = IpcPlantTransport::open(&svc)?;
    let profile = peer::rt_profile(&scn.rig.rt, a.peer.rt || scn.rig.rt.enabled);
    let applied = peer::apply_rt("drive-bridge", &profile, peer::Loop::Plant);
    // the bus threads serve the tick: one step below it, so the tick thread wins its own CPU at
    // the boundary and they run on the other (they are not pinned)
    if let Some(p) = applied.sched_fifo_priority {
        let bus_priority = p.saturating_sub(1).max(1);
        for b in &drive.buses {
            match b.set_fifo(bus_priority) {
                Ok(()) => eprintln!("drive-bridge: bus {} threads at SCHED_FIFO {bus_priority}", b.name),
                Err(e) => eprintln!(
                    "drive-bridge: warning: SCHED_FIFO {bus_priority} refused for bus {}'s threads ({e}): they run at normal priority",
                    b.name
                ),
            }
        }
    }
    let h_ns = (h_s * 1e9).round() as u64;
    let pcfg = PlantConfig {
        h_ns,
        h_s,
        deadline_ns: scn.deadline_ns(),
        max_torque_nm: scn.rig.max_torque_nm,
        miss_policy: peer::miss_policy(scn.rig.miss_policy),
        watchdog_ticks: scn.rig.plant_watchdog_ticks,
        lockstep: false,
        lockstep_timeout_ns: contract::timing::LOCKSTEP_TORQUE_TIMEOUT_NS,
        spin_ns: 0,
    };
    let status = Status {
        role: role::PLANT,
        pid: std::process::id(),
        contract_version: contract::spoken_version(),
        rt_flags: applied.flags(),
        ..Default::default()
    };
    drive.zero_odometry();
    let mut ep = PlantEndpoint::new(pcfg, drive, MonotonicClock, transport, status);
    let Some(start) = ep.wait_start(&stop) else {
        return Ok(());
    };
    ep.drive.zero_odometry();
    let s = ep.run(start, &stop);
    if let Some(f) = ep.drive.fault() {
        eprintln!("drive-bridge: drive fault: {} ({}); Estop sent", describe_fault(f.code), f.what);
        if let Some(w) = ep.drive.fault_words() {
            eprintln!("drive-bridge: drive fault: {w}");
        }
    }
    if ep.drive.telemetry_failed > 0 {
        eprintln!("drive-bridge: {} drive samples could not be sent", ep.drive.telemetry_failed);
    }
    peer::print_violations("drive-bridge", &s.violations);
    for b in &ep.drive.buses {
        let c = &b.counters;
        let g = |x: &std::sync::atomic::AtomicU64| x.load(Ordering::Relaxed);
        eprintln!(
            "drive-bridge: bus {}: {} frames out, {} in, {} bad lines, {} adapter errors, {} queue overflows",
            b.name,
            g(&c.frames_tx),
            g(&c.frames_rx),
            g(&c.bad_lines),
            g(&c.adapter_errors),
            g(&c.send_overflow)
        );
    }
    Ok(())
}

/// Prints each bus's load; one over 80 % is a config error that gives the numbers.
fn check_bus_loads(cfg: &BridgeConfig, config: &std::path::Path, h_s: f64) -> Result<()> {
    let loads = cfg.bus_loads(h_s);
    for l in &loads {
        eprintln!(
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
fn probe(buses: &mut [Bus], axes: &[Axis], n: usize) -> Result<()> {
    use drive_bridge::cansimple::set_input_torque;
    use std::sync::atomic::Ordering::Relaxed;
    let a = axes.first().context("no axis")?;
    let mut rt_us = Vec::with_capacity(n);
    let mut lost = 0;
    for i in 0..n {
        // keep every other axis's watchdog fed
        for o in &axes[1..] {
            buses[o.bus].try_send(drive_bridge::cansimple::set_input_torque(o.node, 0.0));
        }
        let v0 = a.shared.encoder().1;
        let t_send = rt::now_ns();
        buses[a.bus].try_send(set_input_torque(a.node, if i % 2 == 0 { 0.05 } else { -0.05 }));
        let until = t_send + 50_000_000;
        loop {
            let t_enc = a.shared.encoder_ns.load(Relaxed);
            if t_enc > t_send && a.shared.encoder().1 != v0 {
                rt_us.push((t_enc - t_send) as f64 / 1e3);
                break;
            }
            if rt::now_ns() > until {
                lost += 1;
                break;
            }
            std::hint::spin_loop();
        }
        buses[a.bus].try_send(set_input_torque(a.node, 0.0));
        rt::sleep_until_ns(rt::now_ns() + 5_000_000);
    }
    rt_us.sort_by(f64::total_cmp);
    let q = |p: f64| rt_us.get(((rt_us.len().max(1) - 1) as f64 * p).round() as usize).copied().unwrap_or(f64::NAN);
    println!(
        "CAN round trip (torque frame → encoder estimate reflecting it), {} pulses, {lost} lost: p50 {:.0} µs, p90 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        rt_us.len(), q(0.5), q(0.9), q(0.99), q(1.0)
    );
    for x in axes {
        buses[x.bus].send(drive_bridge::cansimple::set_axis_state(x.node, 1));
    }
    Ok(())
}
