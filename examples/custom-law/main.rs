//! A control law of your own on the contract's controller endpoint: the endpoint
//! (`contract::controller::ControllerEndpoint`) owns every rule of the contract — READY, START,
//! each state checked before the law sees it, one torque per state with its seq, FINAL/STOP,
//! heartbeats, DONE — so the law is one `step` from a checked state to wheel torques.
//!
//! The law here drives the tracking point T to a goal with a PD on its position, through the
//! inverse of the robot's input matrix M(θ) = R(θ)·diag(g_u, g_r) (SPEC §1.3, the gains of SPEC
//! §8). Run it in place of controller-proc (see README.md beside this file):
//!
//!     cargo run -p contract --example custom-law -- --run-id demo --goal 2.0,1.5

use contract::controller::{
    ControlLaw, ControllerConfig, ControllerEndpoint, IpcControllerTransport, LawOutput, StateWait,
};
use contract::endpoint::MonotonicClock;
use contract::ipc::{self, Services};
use contract::{names, role, timing, State, Status};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// PD on T's position; gains and the robot's input gains in SI units.
struct GoToGoal {
    goal_m: [f64; 2],
    kp_per_s2: f64,
    kd_per_s: f64,
    /// ẍ_T = R(θ)·diag(g_u, g_r)·[τ_u, τ_r] (plus terms this law leaves to the feedback).
    g_u: f64,
    g_r: f64,
}

impl ControlLaw for GoToGoal {
    fn id(&self) -> u32 {
        42
    }

    /// Called once per accepted state (finite, in range, in order): no allocation, no I/O.
    fn step(&mut self, s: &State) -> Option<LawOutput> {
        let e = [s.x_m - self.goal_m[0], s.y_m - self.goal_m[1]];
        let a =
            [-self.kp_per_s2 * e[0] - self.kd_per_s * s.xdot_mps, -self.kp_per_s2 * e[1] - self.kd_per_s * s.ydot_mps];
        // [τ_u, τ_r] = diag(1/g_u, 1/g_r)·R(θ)ᵀ·a, then body → wheel torques
        let (sin, cos) = s.theta_rad.sin_cos();
        let tau_u = (cos * a[0] + sin * a[1]) / self.g_u;
        let tau_r = (-sin * a[0] + cos * a[1]) / self.g_r;
        let wheel_nm = [0.5 * (tau_u + tau_r), 0.5 * (tau_u - tau_r)];
        Some(LawOutput { wheel_nm, sigma: e, flags: 0 })
    }
}

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let run_id = arg("--run-id").ok_or("--run-id RUN_ID is required")?;
    let goal: Vec<f64> =
        arg("--goal").unwrap_or_else(|| "2.0,1.5".into()).split(',').map(str::parse).collect::<Result<_, _>>()?;
    let step_us: u64 = arg("--step-us").map_or(Ok(1000), |s| s.parse())?;
    let goal_m = [*goal.first().ok_or("--goal X,Y")?, *goal.get(1).ok_or("--goal X,Y")?];

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;

    // the run's services, opened as every peer opens them, and the controller's ports on them
    let node = ipc::node(&run_id, names::node_name::CONTROLLER)?;
    let svc = Services::open(&node, "custom-law")?;
    let transport = IpcControllerTransport::open(&svc, StateWait::Listener)?;
    let cfg = ControllerConfig {
        h_ns: step_us * 1000,
        max_torque_nm: 1000.0,
        spin_ns: 0,
        busy_poll: false,
        give_up_ns: timing::CONTROLLER_GIVE_UP_NS,
    };
    let status = Status {
        role: role::CONTROLLER,
        pid: std::process::id(),
        contract_version: contract::CONTRACT_VERSION,
        ..Default::default()
    };
    let law = GoToGoal { goal_m, kp_per_s2: 4.0, kd_per_s: 4.0, g_u: 3.704, g_r: 3.150 };
    let mut endpoint = ControllerEndpoint::new(cfg, law, MonotonicClock, transport, status);
    let summary = endpoint.run(&stop);
    println!(
        "custom-law: {}: {} states answered, {} refused",
        summary.ending.name(),
        summary.answered,
        summary.violations.iter().map(|(_, e)| e.count).sum::<u64>()
    );
    Ok(())
}
