//! What a rig run is asked to do (the `supervisor run` arguments) and how its child processes
//! are found, started and reaped. Below both `rig` (which runs a run) and `monitor` (which
//! watches it), so neither has to import the other.

use crate::scenario::parse_kind;
use anyhow::{anyhow, Context};
use common::control::ControllerKind;
use common::scenario::MissPolicy;
use contract::rt::{now_ns, sleep_until_ns};
use std::path::PathBuf;
use std::process::Child;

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
    #[arg(long, value_parser = crate::scenario::parse_pose, allow_hyphen_values = true)]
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
    /// Connect to a controller already running with this run id (your own controller, on the
    /// contract's controller endpoint or written from docs/contract.md) instead of spawning
    /// controller-proc. Checked like any peer; combine with --attach for a rig of two outside
    /// peers. With --remote-controller the far host's controller is always outside.
    #[arg(long)]
    pub attach_controller: bool,
    /// An FMI 2.0 co-simulation FMU as the plant (plant-proc --fmu; with --plant-map).
    #[arg(long, requires = "plant_map")]
    pub plant_fmu: Option<PathBuf>,
    /// The plant FMU's mapping file (docs/fmu.md).
    #[arg(long, requires = "plant_fmu")]
    pub plant_map: Option<PathBuf>,
    /// An FMI 2.0 co-simulation FMU as the controller (controller-proc --fmu; with
    /// --controller-map). Its torques carry --controller's id.
    #[arg(long, requires = "controller_map")]
    pub controller_fmu: Option<PathBuf>,
    /// The controller FMU's mapping file (docs/fmu.md).
    #[arg(long, requires = "controller_fmu")]
    pub controller_map: Option<PathBuf>,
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
    /// Serve the run live over the Foxglove WebSocket protocol (default 127.0.0.1:8765; port 0
    /// picks a free one, printed on stderr). The same channels as run.mcap.
    #[arg(long, num_args = 0..=1, default_missing_value = "127.0.0.1:8765", value_name = "ADDR:PORT")]
    pub live: Option<std::net::SocketAddr>,
    /// Bounded spin [µs, 0–1000]: controller-proc (and, in lockstep, plant-proc) poll this long
    /// for the next message before blocking on its event. Saves the two cross-CPU wake-ups of
    /// a tick; normal priority only (refused with --rt).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1000))]
    pub spin_us: u64,
    /// Test hook: start controller-proc speaking another contract version.
    #[arg(long, hide = true)]
    pub controller_contract_version: Option<u32>,
    /// The controller runs on another host: instead of controller-proc, start wmr-gateway
    /// (plant side) listening on this Zenoh endpoint, e.g. quic/10.0.0.1:7447 (this host's
    /// address on the link, with --link-certs); the far host runs controller-proc and
    /// `wmr-gateway --side controller --connect quic/THIS_HOST:7447 --certs DIR`
    /// (docs/two-machines.md).
    #[arg(long, value_name = "ENDPOINT")]
    pub remote_controller: Option<String>,
    /// With --remote-controller: the folder of `wmr-gateway certs` on this host (ca.pem,
    /// plant-side.pem/.key): the link is mutual TLS with access control (endpoint quic/…).
    #[arg(long, value_name = "DIR")]
    pub link_certs: Option<PathBuf>,
    /// With --remote-controller: plain TCP/UDP, no authentication or encryption (warned, and
    /// recorded in the report).
    #[arg(long)]
    pub insecure_plaintext: bool,
    #[arg(long)]
    pub gateway_bin: Option<PathBuf>,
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

/// Waits up to `ms` for every child to exit on its own (one wait for all, not one each), then
/// kills and reaps those still running: the teardown's bound.
pub fn finish_all<'a>(children: impl Iterator<Item = &'a mut ChildProc>, ms: u64) {
    let mut all: Vec<&mut ChildProc> = children.collect();
    let until = now_ns() + ms * 1_000_000;
    while all.iter_mut().any(|c| c.poll().is_none()) && now_ns() < until {
        sleep_until_ns(now_ns() + 2_000_000);
    }
    for c in all {
        c.finish(0);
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

pub fn bin_path(name: &str, over: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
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
            // the flags are --plant-bin, --controller-bin, --gateway-bin (not --wmr-gateway-bin)
            name.trim_end_matches("-proc").trim_start_matches("wmr-")
        );
    }
    Ok(p)
}
