//! The run pipeline: [`execute`] resolves the scenario and the run folder, then [`launch`]
//! (the run's arguments, the children) → [`monitor`] (connect, START, watch — the run's rules as
//! a state machine — and the bounded teardown) → [`collect`] and [`join`] (every message checked,
//! states and torques joined per tick) → [`analyse`] and [`ticks`] (metrics, histograms, misses)
//! → the report and the run folder (`crate::output::results`). The supervisor is not on the 1 kHz path:
//! it reads state and torque as one more subscriber with a deep buffer.

pub mod analyse;
pub mod cleanup;
pub mod collect;
pub mod drives;
pub mod hist;
pub mod join;
pub mod launch;
pub mod link;
pub mod live;
pub mod monitor;
pub mod overrun;
pub mod printer;
pub mod progress;
pub mod settings;
pub mod ticks;

use crate::exit::{self, Failure, WithCode};
use crate::output::report::{self, RunInfo};
use crate::scenario::load_scenario;
use anyhow::{anyhow, Context};
use common::inject::InjectKind;
use contract::ipc;
use contract::rt::now_ns;
pub use launch::{Args, ChildProc};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;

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

/// The process-wide count of SIGINT/SIGTERM received (the first stops the run, a second ends
/// it at once). ctrlc allows one handler per process, and `bench` runs the rig several times,
/// so it is installed once.
pub fn stop_flag() -> Result<Arc<AtomicU32>, Failure> {
    static FLAG: std::sync::OnceLock<Arc<AtomicU32>> = std::sync::OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let stop = Arc::new(AtomicU32::new(0));
    let s2 = stop.clone();
    // installed before any priority change, so the handler thread inherits none
    ctrlc::set_handler(move || {
        s2.fetch_add(1, Ordering::Relaxed);
    })
    .context("installing the SIGINT/SIGTERM handler")
    .code(exit::INTERNAL)?;
    Ok(FLAG.get_or_init(|| stop).clone())
}

/// `--remote-controller`: mutual TLS (quic/ endpoint, `--link-certs`) unless plaintext is asked
/// for by name; the flags of the link need a link.
fn check_link(a: &Args) -> Result<(), Failure> {
    let Some(ep) = &a.remote_controller else {
        if a.link_certs.is_some() || a.insecure_plaintext {
            return Err(anyhow!("--link-certs and --insecure-plaintext go with --remote-controller ENDPOINT"))
                .code(exit::CONFIG);
        }
        return Ok(());
    };
    let tls = ep.starts_with("quic/");
    match (a.insecure_plaintext, &a.link_certs) {
        (true, _) if tls => Err(anyhow!("--remote-controller {ep} with --insecure-plaintext: give a tcp/ or udp/ endpoint")),
        (true, Some(_)) => Err(anyhow!("--link-certs with --insecure-plaintext: choose one")),
        (true, None) => {
            crate::say!("supervisor: WARNING: --insecure-plaintext: the link to the controller is neither authenticated nor encrypted; anyone who reaches {ep} can read the run and drive the motors");
            Ok(())
        }
        (false, None) => Err(anyhow!(
            "--remote-controller {ep}: give --link-certs DIR (made by `wmr-gateway certs --out DIR`) for mutual TLS, or --insecure-plaintext"
        )),
        (false, Some(_)) if !tls => Err(anyhow!(
            "--remote-controller {ep}: with --link-certs the endpoint is quic/HOST:PORT (mutual TLS inside QUIC; plain tcp/udp only with --insecure-plaintext)"
        )),
        (false, Some(d)) if !d.join("plant-side.pem").exists() => Err(anyhow!(
            "--link-certs {}: no plant-side.pem there (make the credentials with `wmr-gateway certs --out DIR`)",
            d.display()
        )),
        _ => Ok(()),
    }
    .code(exit::CONFIG)
}

/// The run's command-line overrides of the scenario, and the checks of what the run's options
/// allow together (spin and real time, the link's flags, the faults a peer outside can't carry out).
fn apply_overrides(a: &Args, scn: &mut common::scenario::Scenario) -> Result<(), Failure> {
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
    if a.spin_us > 0 && scn.rig.rt.enabled {
        return Err(anyhow!(
            "--spin-us {} with the real-time profile ({}): a spinning loop at SCHED_FIFO starves its peer; use one or the other",
            a.spin_us,
            if a.rt { "--rt" } else { "rig.rt.enabled in the scenario" }
        ))
        .code(exit::CONFIG);
    }
    check_link(a)?;
    if a.remote_controller.is_some() {
        if let Some(i) = scn.inject.iter().find(|i| matches!(i.kind, InjectKind::Stall | InjectKind::Kill)) {
            return Err(anyhow!(
                "--remote-controller: a `{}` injection signals the controller process, which is on the other host",
                i.kind.name()
            ))
            .code(exit::CONFIG);
        }
    } else if a.attach_controller {
        // stall and kill signal a child of ours; delay, drop and corrupt are carried out by
        // controller-proc itself: an outside controller does neither
        if let Some(i) = scn.inject.iter().find(|i| i.kind.is_fault()) {
            return Err(anyhow!(
                "--attach-controller: the scenario's `{}` injection is a controller fault that only a controller-proc started by the supervisor carries out; remove it (or run without --attach-controller)",
                i.kind.name()
            ))
            .code(exit::CONFIG);
        }
    }
    Ok(())
}

/// What the command line asked for must be deliverable before anything starts: a run folder
/// that holds no run yet and takes files, and a free port for the live view. Otherwise exit 2
/// naming the folder or the port: never a run without its recording or its view. `live_view_built`:
/// this binary has the live view's server (the `live-view` feature).
fn deliverable(
    out_dir: &std::path::Path,
    live: Option<std::net::SocketAddr>,
    live_view_built: bool,
) -> Result<(), Failure> {
    for f in ["report.json", "run.mcap", "report.partial.json", "scenario.resolved.toml"] {
        if out_dir.join(f).exists() {
            return Err(anyhow!(
                "--out {}: the folder holds a run already ({f}); give a new folder (a run never writes over another's record)",
                out_dir.display()
            ))
            .code(exit::CONFIG);
        }
    }
    std::fs::create_dir_all(out_dir)
        .and_then(|()| {
            let probe = out_dir.join(".wmr-write-probe");
            std::fs::write(&probe, b"")?;
            std::fs::remove_file(&probe)
        })
        .with_context(|| format!("--out {}: the folder cannot take the run's recording", out_dir.display()))
        .code(exit::CONFIG)?;
    if let (Some(addr), false) = (live, live_view_built) {
        return Err(anyhow!(
            "--live {addr}: this supervisor was built without the live view (feature `live-view`; \
             `cargo build --release -p supervisor` builds it, and so does `scripts/main.sh --live`)"
        ))
        .code(exit::CONFIG);
    }
    if let Some(addr) = live {
        // the view's server binds it later; a port taken now would leave the run without it
        std::net::TcpListener::bind(addr)
            .with_context(|| format!("--live {addr}: the port cannot be served (taken, or not this machine's)"))
            .code(exit::CONFIG)?;
    }
    Ok(())
}

/// One rig run: returns its report, its analysis (the histograms after the warm-up) and its run
/// folder.
/// How long the end of a run waits for an attached peer's node to go before sweeping the run's
/// files: a drive bridge's confirmed stop takes up to 3.75 heartbeat periods (375 ms at 100 ms).
const ATTACHED_PEER_WAIT: std::time::Duration = std::time::Duration::from_secs(3);

pub fn execute(a: &Args) -> Result<(report::RunReport, crate::run::analyse::Analysis, PathBuf), Failure> {
    // terminal output from here on never waits for the terminal
    crate::run::printer::start();
    let (mut scn, pose) = load_scenario(&a.scenario, a.initial, a.duration, &a.inject)?;
    let run_id = a.run_id.clone().unwrap_or_else(generated_run_id);
    contract::names::validate_run_id(&run_id).map_err(|e| anyhow!("--run-id: {e}")).code(exit::CONFIG)?;
    apply_overrides(a, &mut scn)?;
    let ticks = scn.ticks();
    let out_dir = a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{run_id}", utc_stamp())));
    deliverable(&out_dir, a.live, cfg!(feature = "live-view"))?;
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
        controller_attached: a.attach_controller,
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
        drive_fault_at_s: None,
        faults: Vec::new(),
        residue: Vec::new(),
        exit_plant: None,
        exit_controller: None,
        status_plant: None,
        status_controller: None,
        rt_supervisor: None,
        command_send_retries: 0,
        recording: None,
        plant_fault_detail: None,
        remote_controller: a.remote_controller.clone(),
        run_end: None,
        link: None,
    };

    let result = {
        // everything iceoryx2 lives in this scope, so it is gone before the files are swept
        let r = crate::run::monitor::drive(a, &scn, &resolved, &run_id, ticks, &stop, &mut info);
        let _ = ipc::clean_dead_nodes(&run_id);
        r
    };
    // an attached peer (a drive bridge confirming its stop on the bus) may still hold the run's
    // services: the sweep waits for its node to go (bounded; not after a second signal), so its
    // services are not removed under it. The supervisor's own children are reaped by now.
    let attached = a.attach || a.attach_controller;
    if attached && stop.load(Ordering::Relaxed) < 2 && !cleanup::wait_nodes_gone(&run_id, ATTACHED_PEER_WAIT) {
        crate::say!(
            "supervisor: a peer of run {run_id} still runs after {ATTACHED_PEER_WAIT:?} (frozen?): its files are swept"
        );
    }
    cleanup::remove_prefix_files(&run_id);
    info.residue = cleanup::residue(&run_id);
    let mut collected = result?;
    collected.finish();
    let rep = report::build(&scn, &info, &collected);
    // a second Ctrl-C: write what is known and leave the plots for `supervisor report`
    let plots = !a.no_plots && stop.load(Ordering::Relaxed) < 2;
    if let Some(p) = collected.partial.as_mut() {
        p.finish();
    }
    crate::say!("supervisor: run {run_id} ended ({}): writing {}", rep.outcome, out_dir.display());
    crate::output::folder::write_folder(&out_dir, &info, &rep, &collected, plots)
        .with_context(|| format!("writing the run folder {}", out_dir.display()))
        .code(exit::INTERNAL)?;
    // report.json is in place: the partial one goes
    if let Some(p) = collected.partial.take() {
        p.remove();
    }
    // the page and the index come after the report and never fail the run: each says why not
    if plots {
        crate::output::html::run_page::publish(&out_dir);
    }
    crate::index::register_run_folder(&out_dir);
    // what the printer holds goes out before the caller prints the report (bounded: a stderr
    // nobody reads holds up nothing)
    crate::run::printer::flush(std::time::Duration::from_secs(1));
    Ok((rep, collected.analysis, out_dir))
}

#[cfg(test)]
mod tests {
    use super::deliverable;
    use crate::exit;

    /// A build without the live view refuses `--live` before START (exit 2, naming the option and
    /// the feature), and never a run without it; without `--live` it runs.
    #[test]
    fn live_without_the_live_view_built_is_refused_before_start() {
        let dir = std::env::temp_dir().join(format!("wmr-deliverable-{}", std::process::id()));
        let addr = Some("127.0.0.1:0".parse().unwrap());
        let e = deliverable(&dir, addr, false).unwrap_err();
        assert_eq!(e.code, exit::CONFIG);
        let text = format!("{:#}", e.error);
        assert!(text.contains("--live 127.0.0.1:0") && text.contains("live-view"), "{text}");
        assert!(deliverable(&dir, None, false).is_ok());
        assert!(deliverable(&dir, addr, true).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
