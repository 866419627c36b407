//! `supervisor inject`: a live injection from another terminal into a running rig (the request's
//! path and checks are in [`crate::run::live`]).

use crate::exit::{self, Outcome, WithCode};
use crate::run::live::parse;
use anyhow::{anyhow, Context};
use contract::{ipc, InjectRequest};

#[derive(clap::Args)]
pub struct Args {
    /// The run id of the running rig (`supervisor run --run-id ID`).
    #[arg(long)]
    pub run_id: String,
    /// The injection: the --inject syntax with at=now or an absolute run time, e.g.
    /// "at=now kind=force px=20 for=0.5s".
    pub spec: String,
}

/// `supervisor inject`: checks the request here (a bad one never leaves), hands it to the run's
/// supervisor and waits (5 s at most) for the plant's answer on the state stream. Exit 0 applied
/// (the tick is printed), 1 refused by the plant or no answer, 2 a bad request, 4 no rig with
/// that run id (or it ended first).
pub fn run(a: Args) -> Outcome {
    contract::names::validate_run_id(&a.run_id).map_err(|e| anyhow!("--run-id: {e}")).code(exit::CONFIG)?;
    parse(&a.spec).map_err(|e| anyhow!("inject \"{}\": {e}", a.spec)).code(exit::CONFIG)?;
    let req = InjectRequest::new(std::process::id().into(), &a.spec)
        .ok_or_else(|| anyhow!("inject: the spec is longer than {} bytes", contract::INJECT_TEXT_MAX))
        .code(exit::CONFIG)?;
    // look before joining: a node of our own would leave the run id's shared files behind when
    // there is no rig to own them
    let nodes = ipc::list_nodes(&a.run_id).code(exit::INTERNAL)?;
    if !nodes.iter().any(|(name, dead)| name == contract::names::node_name::SUPERVISOR && !dead) {
        return Err(anyhow!("no running rig with run id {} (no live supervisor node)", a.run_id)).code(exit::PEER_LOST);
    }
    let node = ipc::node(&a.run_id, &format!("inject-{}", std::process::id())).code(exit::INTERNAL)?;
    let svc = ipc::inject_service(&node, false)
        .with_context(|| format!("no running rig with run id {} (its supervisor owns wmr/inject)", a.run_id))
        .code(exit::PEER_LOST)?;
    // the plant's answer is a state flag: watch the states, from before the request goes out
    let rig = ipc::Services::open(&node, "supervisor inject").code(exit::INTERNAL)?;
    let states =
        ipc::subscriber(&rig.state, contract::names::MONITOR_BUFFER, contract::service::STATE).code(exit::INTERNAL)?;
    let publisher = ipc::publisher(&svc, contract::service::INJECT).code(exit::INTERNAL)?;
    let sample = publisher.loan_uninit().map_err(|e| anyhow!("inject: loan: {e}")).code(exit::INTERNAL)?;
    let delivered = sample.write_payload(req).send().map_err(|e| anyhow!("inject: send: {e}")).code(exit::INTERNAL)?;
    if delivered == 0 {
        return Err(anyhow!("no supervisor of run {} is listening for injections", a.run_id)).code(exit::PEER_LOST);
    }
    // the publisher stays until the plant answered: iceoryx2 drops a gone publisher's samples
    let until = contract::rt::now_ns() + ANSWER_WAIT_NS;
    let flags = contract::state_flags::INJECTED | contract::state_flags::INJECT_REFUSED;
    while contract::rt::now_ns() < until {
        while let Some(s) = ipc::receive(&states) {
            if s.flags & contract::state_flags::INJECTED != 0 {
                println!("run {}: {} applied from tick {} (t = {} s)", a.run_id, a.spec, s.seq, s.t_s);
                return Ok(exit::OK);
            }
            if s.flags & flags != 0 {
                eprintln!("run {}: the plant refused {} (state {} flagged INJECT_REFUSED)", a.run_id, a.spec, s.seq);
                return Ok(exit::REPLAY_DIFFERS);
            }
            if s.flags & contract::state_flags::FINAL != 0 {
                return Err(anyhow!("run {} ended before {} took effect", a.run_id, a.spec)).code(exit::PEER_LOST);
            }
        }
        contract::rt::sleep_until_ns(contract::rt::now_ns() + 500_000);
    }
    eprintln!(
        "run {}: {} was handed to the supervisor, but no state answered it within {} s (see the run's report)",
        a.run_id,
        a.spec,
        ANSWER_WAIT_NS / 1_000_000_000
    );
    Ok(exit::REPLAY_DIFFERS)
}

/// How long `supervisor inject` waits for the plant's answer.
const ANSWER_WAIT_NS: u64 = 5_000_000_000;
