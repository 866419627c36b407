//! `supervisor conform`: a conformance check for plant authors. It connects to a plant that is
//! already running (as `run --attach` does), plays the controller and the supervisor, and checks
//! every plant-side rule of docs/contract.md, breaking the controller's side on purpose where a
//! rule is about bad input (one late torque, one NaN torque). One line per rule: pass/fail, the
//! measured value and the limit; exit 0 only if every rule passes (1 otherwise).
//!
//! Two phases, each one run of the plant: `run` goes to N (READY, START, timing, seq order,
//! FINAL at N, echo, late, NaN); `stop` sends SAFE_STOP, waits for AT_REST, then STOP. `all` (the
//! default) runs both and waits between them for the plant to be started again.

use crate::collect::Seen;
use crate::exit::{self, Outcome, WithCode};
use crate::simulate::{load_scenario, parse_kind};
use common::control::{Controller, ControllerKind, Measurement};
use contract::check::{RunShape, StateChecker};
use contract::ipc::{self, Heartbeat, Services};
use contract::names::{self, service as s};
use contract::rt::{now_ns, sleep_until_ns};
use contract::{command_kind, phase, role, state_flags, timing, Command, State, Torque};
use nalgebra::Vector2;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub run_id: String,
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
    /// How long to wait for the plant to announce READY [ms].
    #[arg(long, default_value_t = 20_000)]
    pub connect_timeout_ms: u64,
    #[arg(long, default_value = "fpp-nftsmc", value_parser = parse_kind)]
    pub controller: ControllerKind,
    #[arg(long)]
    pub json: bool,
}

/// One rule's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Rule {
    pub rule: &'static str,
    /// A latency limit (the plant's own timing on this machine), not a rule of behaviour: a
    /// loaded or stalling machine may break it while the plant is correct.
    pub timing: bool,
    pub pass: bool,
    pub measured: String,
    pub limit: String,
}

fn rule(v: &mut Vec<Rule>, name: &'static str, pass: bool, measured: String, limit: impl Into<String>) {
    v.push(Rule { rule: name, timing: false, pass, measured, limit: limit.into() });
}

/// A latency rule ([`Rule::timing`]).
fn timing_rule(v: &mut Vec<Rule>, name: &'static str, pass: bool, measured: String, limit: impl Into<String>) {
    v.push(Rule { rule: name, timing: true, pass, measured, limit: limit.into() });
}

pub fn run(a: Args) -> Outcome {
    contract::names::validate_run_id(&a.run_id).code(exit::CONFIG)?;
    let (mut scn, _) = load_scenario(&a.scenario, None, Some(a.duration), &[])?;
    scn.inject.clear();
    let mut rules = Vec::new();
    let phases: &[&str] = match a.phase.as_str() {
        "run" => &["run"],
        "stop" => &["stop"],
        _ => &["run", "stop"],
    };
    for (i, ph) in phases.iter().enumerate() {
        if i > 0 {
            eprintln!("conform: phase `{ph}`: start the plant again with run id {}", a.run_id);
        }
        let mut p = Phase::connect(&a, &scn).code(exit::PEER_LOST)?;
        p.ready_rules(&mut rules);
        p.play(&a, &scn, ph == &"stop", &mut rules);
        drop(p);
        // let the plant's node go before the next phase (or the clean-up) touches the prefix
        let until = now_ns() + 2_000_000_000;
        while now_ns() < until
            && ipc::list_nodes(&a.run_id).is_ok_and(|n| n.iter().any(|(name, _)| name == names::node_name::PLANT))
        {
            sleep_until_ns(now_ns() + 5_000_000);
        }
        let _ = ipc::clean_dead_nodes(&a.run_id);
    }
    // iceoryx2's per-prefix files of this run (the plant removes its own on exit)
    crate::cleanup::remove_prefix_files(&a.run_id);
    let ok = rules.iter().all(|r| r.pass);
    if a.json {
        println!("{}", serde_json::json!({ "run_id": a.run_id, "pass": ok, "rules": rules }));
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

/// One connection to one run of the plant.
struct Phase {
    _node: ipc::IpcNode,
    hb: Heartbeat,
    cmd: ipc::Pub<Command>,
    cmd_notify: ipc::Notifier,
    torque: ipc::Pub<Torque>,
    torque_notify: ipc::Notifier,
    state_sub: ipc::Sub<State>,
    state_listen: ipc::Listener,
    status: ipc::Sub<contract::Status>,
    seen: Seen,
    /// READY beats: count and the longest gap between two [ns].
    ready: (u64, u64),
    cmd_seq: u64,
}

impl Phase {
    fn connect(a: &Args, _scn: &common::scenario::Scenario) -> anyhow::Result<Phase> {
        let node = ipc::node(&a.run_id, names::node_name::SUPERVISOR)?;
        let svc = Services::open(&node, "supervisor conform")?;
        let mut p = Phase {
            hb: Heartbeat::new(&svc.status_supervisor, role::SUPERVISOR, s::STATUS_SUPERVISOR)?,
            cmd: ipc::publisher(&svc.command, s::COMMAND)?,
            cmd_notify: ipc::notifier(&svc.command_event, s::COMMAND_EVENT)?,
            torque: ipc::publisher(&svc.torque, s::TORQUE)?,
            torque_notify: ipc::notifier(&svc.torque_event, s::TORQUE_EVENT)?,
            state_sub: ipc::subscriber(&svc.state, names::MONITOR_BUFFER, s::STATE)?,
            state_listen: ipc::listener(&svc.state_event, s::STATE_EVENT)?,
            status: ipc::subscriber(&svc.status_plant, 64, s::STATUS_PLANT)?,
            _node: node,
            seen: Seen::default(),
            ready: (0, 0),
            cmd_seq: 0,
        };
        // READY, then watch the beats for 200 ms
        let give_up = now_ns() + a.connect_timeout_ms * 1_000_000;
        let mut last_ready = 0u64;
        let mut watch_until = None;
        loop {
            p.hb.beat(phase::READY);
            while let Some(st) = ipc::receive(&p.status) {
                p.seen.note(st, now_ns());
                if st.phase == phase::READY {
                    if last_ready > 0 {
                        p.ready.1 = p.ready.1.max(st.t_ns.saturating_sub(last_ready));
                    }
                    last_ready = st.t_ns;
                    p.ready.0 += 1;
                    watch_until.get_or_insert(now_ns() + 200_000_000);
                }
            }
            if watch_until.is_some_and(|t| now_ns() >= t) && svc.state.dynamic_config_publishers() {
                return Ok(p);
            }
            if now_ns() > give_up {
                anyhow::bail!("no plant announced READY on run `{}` within {} ms", a.run_id, a.connect_timeout_ms);
            }
            sleep_until_ns(now_ns() + 1_000_000);
        }
    }

    fn command(&mut self, kind: u32, t0_ns: u64, ticks: u64) {
        self.cmd_seq += 1;
        let c = Command { seq: self.cmd_seq, kind, t0_ns, ticks, ..Default::default() };
        for _ in 0..=timing::COMMAND_SEND_RETRIES {
            if ipc::send(&self.cmd, c).is_ok() {
                ipc::notify(&self.cmd_notify);
                return;
            }
            sleep_until_ns(now_ns() + 1_000_000);
        }
    }

    fn ready_rules(&self, rules: &mut Vec<Rule>) {
        let st = self.seen.status.unwrap_or_default();
        rule(
            rules,
            "status: role and version",
            st.role == role::PLANT && st.contract_version == contract::CONTRACT_VERSION,
            format!("role {} v{}", role::name(st.role), st.contract_version),
            format!("plant v{}", contract::CONTRACT_VERSION),
        );
        rule(rules, "READY announced", self.ready.0 >= 2, format!("{} beats in 200 ms", self.ready.0), "≥ 2 beats");
        timing_rule(
            rules,
            "READY beat period",
            self.ready.1 <= timing::READY_PERIOD_MAX_NS,
            format!("longest gap {:.1} ms", self.ready.1 as f64 / 1e6),
            format!("≤ {} ms", timing::READY_PERIOD_MAX_NS / 1_000_000),
        );
    }
}

trait Publishers {
    fn dynamic_config_publishers(&self) -> bool;
}
impl Publishers for ipc::PubSub<State> {
    fn dynamic_config_publishers(&self) -> bool {
        use iceoryx2::service::port_factory::PortFactory;
        self.dynamic_config().number_of_publishers() >= 1
    }
}

#[path = "conform_play.rs"]
mod play;
