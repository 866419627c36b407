//! `supervisor conform`: a conformance check for peer authors, one role at a time.
//!
//! `--role plant` (the default) connects to a plant that is already running (as `run --attach`
//! does), plays the controller and the supervisor, and checks every plant-side rule of
//! docs/contract.md, breaking the controller's side on purpose where a rule is about bad input
//! (one late torque, one NaN torque) ([`plant`]). `--role controller` connects to a controller
//! that is already running (as `run --attach-controller` does), plays the plant and the
//! supervisor, and checks every controller-side rule, sending one NaN, one absurd state and
//! leaving one tick out on purpose ([`controller`]). One line per rule: pass/fail, the measured
//! value and the limit; rules about this machine's latency are marked `(timing)`; exit 0 only if
//! every rule passes (1 otherwise).
//!
//! Two phases, each one run of the peer: `run` goes to N; `stop` sends SAFE_STOP, then STOP.
//! `all` (the default) runs both and waits between them for the peer to be started again.

mod controller;
mod plant;

use crate::exit::{self, Outcome, WithCode};
use crate::scenario::{load_scenario, parse_kind};
use common::control::ControllerKind;
use contract::ipc;
use contract::names;
use contract::rt::{now_ns, sleep_until_ns};
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub run_id: String,
    /// The peer under test: plant (a plant or drive bridge) or controller.
    #[arg(long, default_value = "plant", value_parser = ["plant", "controller"])]
    pub role: String,
    #[arg(long)]
    pub scenario: PathBuf,
    /// Run length of the `run` phase [s] (default 2 s: enough for every rule).
    #[arg(long, default_value_t = 2.0)]
    pub duration: f64,
    /// run, stop or all.
    #[arg(long, default_value = "all", value_parser = ["run", "stop", "all"])]
    pub phase: String,
    /// Echo tolerance: |prev_applied − sent| ≤ this × max(1, |sent|) (a drive that sends f32
    /// torques needs ~1e-6).
    #[arg(long, default_value_t = 1e-6)]
    pub echo_tolerance: f64,
    /// How long to wait for the peer to announce READY [ms].
    #[arg(long, default_value_t = 20_000)]
    pub connect_timeout_ms: u64,
    /// The law conform answers with when it plays the controller (`--role plant`).
    #[arg(long, default_value = "fpp-nftsmc", value_parser = parse_kind)]
    pub controller: ControllerKind,
    #[arg(long)]
    pub json: bool,
}

/// One rule's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Rule {
    pub rule: &'static str,
    /// A latency limit (the peer's own timing on this machine), not a rule of behaviour: a
    /// loaded or stalling machine may break it while the peer is correct.
    pub timing: bool,
    pub pass: bool,
    pub measured: String,
    pub limit: String,
}

/// The supervisor's command port, as conform plays the supervisor in either role: each command
/// with the next seq, a failed send retried every millisecond (bounded), then the event.
struct Commander {
    publisher: ipc::Pub<contract::Command>,
    notify: ipc::Notifier,
    seq: u64,
}

impl Commander {
    fn open(svc: &ipc::Services) -> Result<Commander, ipc::IpcError> {
        use contract::names::service as s;
        Ok(Commander {
            publisher: ipc::publisher(&svc.command, s::COMMAND)?,
            notify: ipc::notifier(&svc.command_event, s::COMMAND_EVENT)?,
            seq: 0,
        })
    }

    fn send(&mut self, kind: u32, t0_ns: u64, ticks: u64) {
        self.seq += 1;
        let c = contract::Command { seq: self.seq, kind, t0_ns, ticks, ..Default::default() };
        for _ in 0..=contract::timing::COMMAND_SEND_RETRIES {
            if ipc::send(&self.publisher, c).is_ok() {
                ipc::notify(&self.notify);
                return;
            }
            sleep_until_ns(now_ns() + 1_000_000);
        }
    }
}

fn rule(v: &mut Vec<Rule>, name: &'static str, pass: bool, measured: String, limit: impl Into<String>) {
    v.push(Rule { rule: name, timing: false, pass, measured, limit: limit.into() });
}

/// A latency rule ([`Rule::timing`]).
fn timing_rule(v: &mut Vec<Rule>, name: &'static str, pass: bool, measured: String, limit: impl Into<String>) {
    v.push(Rule { rule: name, timing: true, pass, measured, limit: limit.into() });
}

/// The peer refused its configuration (`contract::refusal`): it left its words for this run.
#[derive(Debug)]
pub struct Refused {
    program: String,
    words: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} refused its configuration (exit 2) before it announced READY: \"{}\"", self.program, self.words)
    }
}

impl std::error::Error for Refused {}

/// Err if the peer under test left a refusal of its configuration for run `run_id`.
fn refused(run_id: &str) -> Result<(), Refused> {
    match contract::refusal::read(run_id) {
        Some((program, words)) => Err(Refused { program, words }),
        None => Ok(()),
    }
}

/// A phase that could not be played: a refused configuration is exit 2, anything else a peer
/// that was not there (exit 4).
fn peer_failure(e: anyhow::Error) -> exit::Failure {
    let code = if e.downcast_ref::<Refused>().is_some() { exit::CONFIG } else { exit::PEER_LOST };
    exit::Failure { code, error: e }
}

pub fn run(a: Args) -> Outcome {
    contract::names::validate_run_id(&a.run_id).code(exit::CONFIG)?;
    let r = check(&a);
    // iceoryx2's per-prefix files of this run, on every path (the peer removes its own on exit)
    crate::run::cleanup::remove_prefix_files(&a.run_id);
    r
}

/// Every phase, then the table; the clean-up is the caller's.
fn check(a: &Args) -> Outcome {
    let (mut scn, _) = load_scenario(&a.scenario, None, Some(a.duration), &[])?;
    scn.inject.clear();
    let mut rules = Vec::new();
    let phases: &[&str] = match a.phase.as_str() {
        "run" => &["run"],
        "stop" => &["stop"],
        _ => &["run", "stop"],
    };
    let peer = if a.role == "controller" { names::node_name::CONTROLLER } else { names::node_name::PLANT };
    for (i, ph) in phases.iter().enumerate() {
        if i > 0 {
            eprintln!("conform: phase `{ph}`: start the {} again with run id {}", a.role, a.run_id);
        }
        let stop_phase = ph == &"stop";
        if a.role == "controller" {
            controller::phase(a, &scn, stop_phase, &mut rules).map_err(peer_failure)?;
        } else {
            let mut p = plant::Phase::connect(a, &scn).map_err(peer_failure)?;
            p.ready_rules(&mut rules);
            p.play(a, &scn, stop_phase, &mut rules);
        }
        // let the peer's node go before the next phase (or the clean-up) touches the prefix
        let until = now_ns() + 2_000_000_000;
        while now_ns() < until && ipc::list_nodes(&a.run_id).is_ok_and(|n| n.iter().any(|(name, _)| name == peer)) {
            sleep_until_ns(now_ns() + 5_000_000);
        }
        let _ = ipc::clean_dead_nodes(&a.run_id);
    }
    let ok = rules.iter().all(|r| r.pass);
    if a.json {
        println!("{}", serde_json::json!({ "run_id": a.run_id, "role": a.role, "pass": ok, "rules": rules }));
    } else {
        for r in &rules {
            let name = if r.timing { format!("{} (timing)", r.rule) } else { r.rule.to_string() };
            println!(
                "{} {:<40} measured {:<40} limit {}",
                if r.pass { "PASS" } else { "FAIL" },
                name,
                r.measured,
                r.limit
            );
        }
        println!("{}", if ok { "conform: every rule passed" } else { "conform: FAILED" });
    }
    Ok(if ok { exit::OK } else { 1 })
}
