//! controller-proc: one controller of `common` behind the contract's controller endpoint.
//!
//! The endpoint (`contract::controller`) owns every rule of the contract — READY, START, each
//! state checked before the law sees it, one torque per state, FINAL/STOP, heartbeats; this
//! file is the law adapter (state → reference at t_s → `common::Controller` → wheel torques,
//! and the controller faults a scenario injects) and the process around it. The control maths is
//! exactly what `supervisor simulate` runs.
//!
//! Exit codes: 0 run done, 2 bad configuration, 5 IPC or internal error, 6 contract-version
//! mismatch (the message names both versions).

#[cfg(feature = "fmu")]
mod fmu_law;

use anyhow::{bail, Result};
use clap::Parser;
use common::control::{AnyController, Controller, ControllerKind, Measurement};
use common::inject::ControllerFaults;
use common::scenario::Scenario;
use common::sim::build_controller;
use common::trajectory::Trajectory;
use contract::alloc_count::CountingAlloc;
use contract::controller::{
    ControlLaw, ControllerConfig, ControllerEndpoint, Ending, IpcControllerTransport, LawOutput, StateWait,
};
use contract::endpoint::MonotonicClock;
use contract::ipc::{self, Heartbeat, Services};
use contract::names::service as s;
use contract::rt::{self, now_ns};
use contract::{phase, role, timing, State, Status};
use nalgebra::Vector2;
use peer::PeerArgs;

/// This process's name in what it prints.
const NAME: &str = "controller-proc";

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[derive(Parser)]
#[command(name = "controller-proc", version, about = "wmr-hil controller process")]
struct Args {
    #[command(flatten)]
    peer: PeerArgs,
    /// fpp-nftsmc, smc, nftsmc or ft-nftsmc.
    #[arg(long, default_value = "fpp-nftsmc")]
    controller: ControllerKind,
    /// How to block for the next state: `listener` (ppoll on the state event's file descriptor,
    /// then one non-blocking drain; measured allocation-free) or `waitset` (iceoryx2 WaitSet, 2
    /// allocations per wait).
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
    /// An FMI 2.0 co-simulation FMU as the controller, instead of a built-in law (docs/fmu.md).
    #[arg(long, requires = "map")]
    fmu: Option<std::path::PathBuf>,
    /// The mapping of the FMU's variables to the contract's signals (TOML, docs/fmu.md).
    #[arg(long, requires = "fmu")]
    map: Option<std::path::PathBuf>,
    /// Test hook: speak another contract version, as a build from other sources would.
    #[arg(long, hide = true)]
    speak_contract_version: Option<u32>,
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            peer::say!("controller-proc: error: {e:#}");
            let code = peer::exit_code(e.as_ref());
            peer::refusal::report(code, &format!("{e:#}"));
            std::process::ExitCode::from(code)
        }
    }
}

/// The law: the reference at the state's t_s, `common`'s controller, and the faults this
/// process carries out itself (corrupt, delay, drop; the supervisor does stall and kill).
struct Law {
    ctrl: AnyController,
    traj: Trajectory,
    faults: ControllerFaults,
    id: u32,
}

impl ControlLaw for Law {
    fn id(&self) -> u32 {
        self.id
    }
    fn step(&mut self, st: &State) -> Option<LawOutput> {
        let m = Measurement {
            pos: Vector2::new(st.x_m, st.y_m),
            vel: Vector2::new(st.xdot_mps, st.ydot_mps),
            theta: st.theta_rad,
        };
        let out = self.ctrl.step(st.t_s, &m, &self.traj.eval(st.t_s));
        let mut wheel_nm = out.wheel_torques_nm();
        let fx = self.faults.effects(st.t_s);
        if let Some(v) = fx.corrupt {
            wheel_nm = [v, v];
        }
        if fx.delay_us > 0.0 {
            rt::sleep_until_ns(now_ns() + (fx.delay_us * 1000.0) as u64);
        }
        (!fx.drop).then_some(LawOutput {
            wheel_nm,
            sigma: [out.sigma.x, out.sigma.y],
            flags: peer::torque_flags(out.flags),
        })
    }
}

#[cfg(feature = "fmu")]
fn law_file(a: &Args) -> String {
    a.fmu.as_ref().map_or(String::new(), |f| f.display().to_string())
}

/// The FMU controller, loaded, checked and mapped; a refusal is a configuration error (exit 2).
/// Its torques carry the id of `--controller` (the law the settings agreement names).
#[cfg(feature = "fmu")]
fn fmu_controller(file: &std::path::Path, map: &std::path::Path, scn: &Scenario, id: u32) -> Result<fmu_law::FmuLaw> {
    use anyhow::Context;
    let config = |flag: &str, message: String| common::ConfigError::Parse { file: flag.into(), message };
    let text = std::fs::read_to_string(map).with_context(|| format!("reading {}", map.display()))?;
    let tool =
        fmu::mapping::execution_tool_provided(&text).map_err(|e| config("--map", format!("{}: {e}", map.display())))?;
    let fmu = fmu::Fmu::open(file, scn.sim.step_s, tool).map_err(|e| config("--fmu", e.to_string()))?;
    let mapping = fmu::mapping::resolve(&text, &fmu.description)
        .map_err(|e| config("--map", format!("{} (for {}): {e}", map.display(), file.display())))?;
    if mapping.role != fmu::mapping::Role::Controller {
        return Err(config("--map", format!("{}: role is not \"controller\"", map.display())).into());
    }
    fmu_law::FmuLaw::new(fmu, mapping, scn.trajectory.build(), scn.sim.step_s, id)
        .map_err(|e| config("--fmu", e.to_string()).into())
}

fn run() -> Result<()> {
    let a = Args::parse();
    peer::refusal::note(&a.peer.run_id, "controller", "controller-proc");
    if !peer::follow_parent(&a.peer) {
        return Ok(());
    }
    if let Some(v) = a.speak_contract_version {
        contract::speak_version_for_test(v);
    }
    let stop = peer::stop_flag()?;
    let scn = Scenario::load(&a.peer.scenario)?;
    let rt_on = a.peer.rt || scn.rig.rt.enabled;
    if (a.busy_poll || a.spin_us > 0) && rt_on {
        bail!("--busy-poll and --spin-us are refused with the real-time profile: a busy loop at SCHED_FIFO is throttled and starves the plant");
    }
    // an FMU is loaded, checked and mapped before anything opens: one that cannot serve is a
    // configuration error (exit 2) naming the file, the variable and the reason
    #[cfg(feature = "fmu")]
    let fmu_law = match (&a.fmu, &a.map) {
        (Some(file), Some(map)) => Some(fmu_controller(file, map, &scn, a.controller.id())?),
        _ => None,
    };
    #[cfg(not(feature = "fmu"))]
    let fmu_law: Option<Law> = match a.fmu {
        Some(_) => return Err(common::ConfigError::Parse {
            file: "--fmu".into(),
            message:
                "this controller-proc is built without FMU import (cargo build -p controller-proc, default features)"
                    .into(),
        }
        .into()),
        None => None,
    };
    let node = ipc::node(&a.peer.run_id, contract::names::node_name::CONTROLLER)?;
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
    let wait = if a.wait == "waitset" { StateWait::WaitSet } else { StateWait::Listener };
    let transport = IpcControllerTransport::open(&svc, wait)?;
    // real-time set-up before READY: nothing of it may fall into the START lead
    let applied = peer::apply_rt(NAME, &peer::rt_profile(&scn.rig.rt, rt_on), peer::Loop::Controller);
    let status = Status {
        role: role::CONTROLLER,
        pid: std::process::id(),
        contract_version: contract::spoken_version(),
        rt_flags: applied.flags(),
        settings: peer::settings::controller(&scn, a.controller.id()),
        ..Default::default()
    };
    let cfg = ControllerConfig {
        h_ns: (scn.sim.step_s * 1e9).round() as u64,
        max_torque_nm: scn.rig.max_torque_nm,
        spin_ns: a.spin_us * 1000,
        busy_poll: a.busy_poll,
        give_up_ns: timing::CONTROLLER_GIVE_UP_NS,
    };
    let sum = match fmu_law {
        #[cfg(feature = "fmu")]
        Some(law) => {
            peer::say!("controller-proc: the controller is the FMU {}", law_file(&a));
            let mut ep = ControllerEndpoint::new(cfg, law, MonotonicClock, transport, status);
            let sum = ep.run(&stop);
            peer::say!("{}", ep.law.summary());
            sum
        }
        // (without the feature fmu_law is always None: --fmu is refused above)
        #[cfg(not(feature = "fmu"))]
        Some(law) => ControllerEndpoint::new(cfg, law, MonotonicClock, transport, status).run(&stop),
        None => {
            let law = Law {
                ctrl: build_controller(&scn, a.controller),
                traj: scn.trajectory.build(),
                faults: ControllerFaults::of(&scn.inject),
                id: a.controller.id(),
            };
            ControllerEndpoint::new(cfg, law, MonotonicClock, transport, status).run(&stop)
        }
    };
    print_end(&sum);
    Ok(())
}

/// What the run's end says: the refusals, a late START, failed sends, a plant gone silent.
fn print_end(sum: &contract::controller::ControllerSummary) {
    peer::print_violations(NAME, &sum.violations);
    if sum.before_start > 0 {
        peer::say!(
            "controller-proc: warning: {} states came before START (answered; START was late)",
            sum.before_start
        );
    }
    if sum.send_failures > 0 {
        peer::say!("controller-proc: warning: {} torques could not be sent", sum.send_failures);
    }
    if sum.ending == Ending::PlantSilent {
        peer::say!(
            "controller-proc: no state for {} s after START: the plant (or the link) is gone; ending",
            timing::CONTROLLER_GIVE_UP_NS / 1_000_000_000
        );
    }
}
