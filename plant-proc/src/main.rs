//! plant-proc: the contract's plant endpoint with the simulated WMR behind it. The endpoint
//! (`contract::endpoint`) owns every timing rule (READY, START, the t_k clock, deadline, miss
//! policy, watchdog, safe-stop, STOP, FINAL); this file only wires the scenario to it.
//!
//! Exit codes: 0 run done, 2 bad configuration, 5 IPC or internal error, 6 contract-version
//! mismatch (the message names both versions).

#[cfg(feature = "fmu")]
mod fmu_drive;
mod misbehave;
mod sim_drive;

use anyhow::{bail, Context, Result};
use clap::Parser;
use common::plant::Plant;
use common::scenario::{MissPolicy, Scenario};
use contract::alloc_count::CountingAlloc;
use contract::endpoint::{self, IpcPlantTransport, MonotonicClock, PlantConfig, PlantEndpoint, PlantTransport};
use contract::ipc::{self, Services};
use contract::{role, Status};
use peer::PeerArgs;
use std::sync::atomic::AtomicBool;

/// This process's name in what it prints.
const NAME: &str = "plant-proc";

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[derive(Parser)]
#[command(name = "plant-proc", version, about = "wmr-hil plant process: integrates the WMR and owns the clock")]
struct Args {
    #[command(flatten)]
    peer: PeerArgs,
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
    #[arg(long, default_value_t = contract::timing::LOCKSTEP_TORQUE_TIMEOUT_NS / 1_000_000)]
    lockstep_timeout_ms: u64,
    /// Lockstep only: poll for each torque this long [µs, 0–1000] before blocking on the
    /// torque event. Normal priority only: refused with the real-time profile.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1000))]
    spin_us: u64,
    /// An FMI 2.0 co-simulation FMU as the plant, instead of the built-in model (docs/fmu.md).
    #[arg(long, requires = "map")]
    fmu: Option<std::path::PathBuf>,
    /// The mapping of the FMU's variables to the contract's signals (TOML, docs/fmu.md).
    #[arg(long, requires = "fmu")]
    map: Option<std::path::PathBuf>,
    /// Test hook: break one rule of the contract on purpose.
    #[arg(long, hide = true, value_enum)]
    test_misbehave: Option<misbehave::Mode>,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            peer::say!("plant-proc: error: {e:#}");
            let code = peer::exit_code(e.as_ref());
            peer::refusal::report(code, &format!("{e:#}"));
            std::process::ExitCode::from(code)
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

fn run() -> Result<()> {
    let a = Args::parse();
    peer::refusal::note(&a.peer.run_id, "plant", "plant-proc");
    if !peer::follow_parent(&a.peer) {
        return Ok(());
    }
    let stop = peer::stop_flag()?;
    let scn = Scenario::load(&a.peer.scenario)?;
    let rt_on = a.peer.rt || scn.rig.rt.enabled;
    let pose = match &a.initial {
        Some(s) => parse_pose(s)?,
        None => scn.initial.pose,
    };
    let policy = match a.miss_policy.as_deref() {
        None => scn.rig.miss_policy,
        Some(p) => MissPolicy::parse(p).map_err(|e| anyhow::anyhow!("--miss-policy: {e}"))?,
    };
    let h_s = scn.sim.step_s;
    let h_ns = (h_s * 1e9).round() as u64;
    let deadline_ns = a.deadline_us.map_or(scn.deadline_ns(), |us| us * 1000);
    if deadline_ns == 0 || deadline_ns >= h_ns {
        bail!("deadline {} µs must be between 1 µs and the step {} µs", deadline_ns / 1000, h_ns / 1000);
    }
    if a.spin_us > 0 && rt_on {
        bail!("--spin-us is refused with the real-time profile: a spinning loop at SCHED_FIFO starves its peer");
    }
    let cfg = PlantConfig {
        h_ns,
        h_s,
        deadline_ns,
        max_torque_nm: scn.rig.max_torque_nm,
        miss_policy: peer::miss_policy(policy),
        watchdog_ticks: a.watchdog_ticks.unwrap_or(scn.rig.plant_watchdog_ticks),
        lockstep: a.lockstep,
        lockstep_timeout_ns: a.lockstep_timeout_ms * 1_000_000,
        spin_ns: a.spin_us * 1000,
    };
    let injections = scn.physical_injections();
    let drive = sim_drive::SimDrive::new(
        Plant::new(scn.robot, pose, scn.sim.plant_substeps),
        scn.robot,
        &scn.disturbance,
        &injections,
        h_s,
    );

    // an FMU is loaded, checked and mapped before anything opens: a model that cannot serve is a
    // configuration error (exit 2) naming the file, the variable and the reason
    #[cfg(feature = "fmu")]
    let fmu_drive = match (&a.fmu, &a.map) {
        (Some(file), Some(map)) => Some(fmu_plant(file, map, h_s, pose)?),
        _ => None,
    };
    #[cfg(not(feature = "fmu"))]
    if a.fmu.is_some() {
        return Err(common::ConfigError::Parse {
            file: "--fmu".into(),
            message: "this plant-proc is built without FMU import (cargo build -p plant-proc, default features)".into(),
        }
        .into());
    }
    let node = ipc::node(&a.peer.run_id, contract::names::node_name::PLANT)?;
    let svc = Services::open(&node, "plant-proc")?;
    let transport = IpcPlantTransport::open(&svc)?;

    // real-time set-up before READY: nothing of it may fall into the START lead
    let applied = peer::apply_rt(NAME, &peer::rt_profile(&scn.rig.rt, rt_on), peer::Loop::Plant);
    let status = Status {
        role: role::PLANT,
        pid: std::process::id(),
        contract_version: contract::spoken_version(),
        rt_flags: applied.flags(),
        settings: peer::settings::plant(&scn, &cfg, pose, None),
        ..Default::default()
    };
    #[cfg(feature = "fmu")]
    if let Some(drive) = fmu_drive {
        use contract::endpoint::Drive as _;
        peer::say!("plant-proc: the plant is the FMU {} (doStep timed as the plant step)", drive.name());
        return serve(PlantEndpoint::new(cfg, drive, MonotonicClock, transport, status), &stop);
    }
    match a.test_misbehave {
        None => serve(PlantEndpoint::new(cfg, drive, MonotonicClock, transport, status), &stop),
        Some(m) => serve(
            PlantEndpoint::new(cfg, drive, MonotonicClock, misbehave::Misbehaving::new(transport, m), status),
            &stop,
        ),
    }
}

/// The FMU plant, loaded, checked and mapped; a refusal is a configuration error (exit 2).
#[cfg(feature = "fmu")]
fn fmu_plant(file: &std::path::Path, map: &std::path::Path, h_s: f64, pose: [f64; 3]) -> Result<fmu_drive::FmuDrive> {
    let config = |flag: &str, message: String| common::ConfigError::Parse { file: flag.into(), message };
    let text = std::fs::read_to_string(map).with_context(|| format!("reading {}", map.display()))?;
    let tool =
        fmu::mapping::execution_tool_provided(&text).map_err(|e| config("--map", format!("{}: {e}", map.display())))?;
    let fmu = fmu::Fmu::open(file, h_s, tool).map_err(|e| config("--fmu", e.to_string()))?;
    let mapping = fmu::mapping::resolve(&text, &fmu.description)
        .map_err(|e| config("--map", format!("{} (for {}): {e}", map.display(), file.display())))?;
    if mapping.role != fmu::mapping::Role::Plant {
        return Err(config("--map", format!("{}: role is not \"plant\"", map.display())).into());
    }
    Ok(fmu_drive::FmuDrive::new(fmu, mapping, h_s, pose).map_err(|e| config("--fmu", e.to_string()))?)
}

fn serve<D: endpoint::Drive, T: PlantTransport>(
    mut ep: PlantEndpoint<D, MonotonicClock, T>,
    stop: &AtomicBool,
) -> Result<()> {
    let Some(start) = ep.wait_start(stop) else {
        return Ok(());
    };
    let s = ep.run(start, stop);
    peer::print_stop(NAME, ep.cfg.h_s, &s);
    peer::print_violations(NAME, &s.violations);
    if s.send_failures > 0 {
        peer::say!("plant-proc: warning: {} state/status sends failed (retried)", s.send_failures);
    }
    Ok(())
}
