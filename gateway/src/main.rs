//! `wmr-gateway`: the contract's services carried between two machines over Zenoh.
//!
//! One gateway runs on each host, with the run's id:
//! - `--side plant` (beside the plant and the supervisor) sends state, command and the plant's
//!   and supervisor's status, and delivers torque and the controller's status;
//! - `--side controller` (beside controller-proc) does the opposite.
//!
//! Each message goes as one Zenoh sample (key `wmr/<run id>/<kind>`, express, priority
//! real-time, dropped rather than queued when the link is congested) in the envelope of
//! [`wire`]: `seq` and the timestamps as sent, plus the gateway's own sequence number and send
//! time. The receiving gateway checks every sample (length, magic, version, kind, order), delivers
//! it into iceoryx2 and notifies the event the peer waits on; on the plant side it restamps the
//! controller's timestamps onto the plant's clock ([`retime`]). Nothing is ever reordered.
//!
//! Threads: the main thread waits on the local iceoryx2 event (state on the plant side, torque on
//! the controller side, 1 ms at most) and puts what its subscribers hold; Zenoh's callback copies
//! each sample into a bounded channel (full: dropped and counted); the delivery thread takes them
//! from there. Each thread owns its iceoryx2 node. The gateway exits on SIGINT/SIGTERM, or a
//! moment (`--linger-ms`) after the run's FINAL state passed through it or (controller side) the
//! local controller reported DONE.

mod retime;
mod wire;

use anyhow::{anyhow, Context, Result};
use clap::Parser;
use contract::{ipc, rt, service as s, state_flags, Command, State, Status, Torque};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;
use wire::{Envelope, Kind, Msg};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Locality;
use zenoh::Wait;

#[derive(Parser, Debug)]
#[command(name = "wmr-gateway", about = "Carry a wmr-hil run's contract services to another host over Zenoh")]
struct Args {
    #[arg(long)]
    run_id: String,
    /// plant: the plant and supervisor are here; controller: controller-proc is here.
    #[arg(long, value_parser = ["plant", "controller"])]
    side: String,
    /// Zenoh endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint(s) of the other gateway to connect to, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// How long to keep going after the FINAL state passed [ms] (the controller's DONE follows it).
    #[arg(long, default_value_t = 500)]
    linger_ms: u64,
    /// Accepted for the supervisor's common child arguments; the gateway reads no scenario.
    #[arg(long)]
    scenario: Option<String>,
    /// Started by the supervisor: exit when it does.
    #[arg(long)]
    supervised: bool,
    /// Run every thread of the gateway (Zenoh's included: they inherit it) at SCHED_FIFO with
    /// this priority, memory locked; refused by the OS: a warning, and it runs as it is.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=99))]
    rt_priority: Option<u8>,
}

/// What a gateway did, printed as one JSON line on stderr when it ends.
#[derive(Debug, Default, serde::Serialize)]
struct Summary {
    side: String,
    sent: BTreeMap<&'static str, u64>,
    delivered: BTreeMap<&'static str, retime::Order>,
    /// Samples that failed the wire checks, by reason.
    refused: BTreeMap<String, u64>,
    /// Samples of a kind this side sends, not receives (a misconfigured or rogue peer).
    wrong_direction: u64,
    /// Samples dropped because the delivery thread was behind (channel full).
    dropped_full: u64,
    put_failures: u64,
    publish_failures: u64,
}

/// A sample as copied out of Zenoh's callback (no allocation of ours per sample).
#[derive(Clone, Copy)]
struct Frame {
    len: u16,
    arrived_ns: u64,
    buf: [u8; 256],
}

fn kinds(side_plant: bool) -> (&'static [Kind], &'static [Kind]) {
    // (sent from this side, delivered on this side)
    if side_plant {
        (
            &[Kind::State, Kind::Command, Kind::StatusPlant, Kind::StatusSupervisor],
            &[Kind::Torque, Kind::StatusController],
        )
    } else {
        (
            &[Kind::Torque, Kind::StatusController],
            &[Kind::State, Kind::Command, Kind::StatusPlant, Kind::StatusSupervisor],
        )
    }
}

fn zenoh_config(a: &Args) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| serde_json::to_string(v).expect("strings");
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k} = {v}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"")?;
    // two named hosts, no discovery: nothing but the given endpoints is ever contacted
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "listen/endpoints", &list(&a.listen))?;
    set(&mut c, "connect/endpoints", &list(&a.connect))?;
    Ok(c)
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wmr-gateway: error: {e:#}");
            std::process::ExitCode::from(5)
        }
    }
}

fn run() -> Result<()> {
    let a = Args::parse();
    contract::names::validate_run_id(&a.run_id).map_err(|e| anyhow!("--run-id: {e}"))?;
    if a.listen.is_empty() && a.connect.is_empty() {
        return Err(anyhow!("give --listen ENDPOINT or --connect ENDPOINT (e.g. tcp/10.0.0.1:7447)"));
    }
    if a.supervised && !rt::die_with_parent() {
        return Ok(());
    }
    let plant_side = a.side == "plant";
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    ctrlc::set_handler(move || s2.store(true, Ordering::Relaxed)).context("installing the signal handler")?;

    // before Zenoh starts its runtime, so its threads are created at this policy
    // (held for the whole run: it owns what the profile keeps open)
    let _rt = a.rt_priority.map(|p| {
        let applied = rt::apply(&rt::RtProfile { enabled: true, ..Default::default() }, p, None);
        for w in &applied.warnings {
            eprintln!("wmr-gateway: warning: {w}");
        }
        applied
    });
    let session = zenoh::open(zenoh_config(&a)?).wait().map_err(|e| anyhow!("opening the zenoh session: {e}"))?;
    let (send_kinds, recv_kinds) = kinds(plant_side);
    let key = |k: Kind| format!("wmr/{}/{}", a.run_id, k.name());
    let mut publishers = BTreeMap::new();
    for &k in send_kinds {
        let p = session
            .declare_publisher(key(k))
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| anyhow!("declaring the zenoh publisher {}: {e}", key(k)))?;
        publishers.insert(k, p);
    }
    let (tx, rx) = sync_channel::<Frame>(4096);
    let dropped_full = Arc::new(AtomicU64::new(0));
    // one subscriber per kind this side delivers, for the far side's samples only (our own
    // publications would otherwise come back through the session)
    let mut subs = Vec::new();
    for &k in recv_kinds {
        let (tx, d2) = (tx.clone(), dropped_full.clone());
        let sub = session
            .declare_subscriber(key(k))
            .allowed_origin(Locality::Remote)
            .callback(move |sample| {
                let b = sample.payload().to_bytes();
                let mut f = Frame { len: 0, arrived_ns: rt::now_ns(), buf: [0; 256] };
                // a sample too long for any message is refused by length on the other side of the
                // channel: truncating keeps its length wrong
                let n = b.len().min(f.buf.len());
                f.buf[..n].copy_from_slice(&b[..n]);
                f.len = if b.len() > f.buf.len() { u16::MAX } else { n as u16 };
                if tx.try_send(f).is_err() {
                    d2.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow!("declaring the zenoh subscriber {}: {e}", key(k)))?;
        subs.push(sub);
    }
    drop(tx);

    let final_at = Arc::new(AtomicU64::new(0));
    let deliver = {
        let (run_id, stop, final_at) = (a.run_id.clone(), stop.clone(), final_at.clone());
        std::thread::Builder::new()
            .name("deliver".into())
            .spawn(move || deliver(&run_id, plant_side, recv_kinds, rx, &stop, &final_at))
            .context("starting the delivery thread")?
    };

    let mut summary = Summary { side: a.side.clone(), ..Default::default() };
    let r = forward(&a, plant_side, &publishers, &stop, &final_at, &mut summary);
    stop.store(true, Ordering::Relaxed);
    let d = deliver.join().map_err(|_| anyhow!("the delivery thread panicked"))?;
    let (delivered, refused, wrong, publish_failures) = d?;
    summary.delivered = delivered;
    summary.refused = refused;
    summary.wrong_direction = wrong;
    summary.publish_failures = publish_failures;
    summary.dropped_full = dropped_full.load(Ordering::Relaxed);
    eprintln!("wmr-gateway: {}", serde_json::to_string(&summary).unwrap_or_default());
    drop(publishers);
    let _ = session.close().wait();
    r
}

/// Local iceoryx2 → Zenoh, until stopped or `linger_ms` after FINAL.
fn forward(
    a: &Args,
    plant_side: bool,
    publishers: &BTreeMap<Kind, zenoh::pubsub::Publisher<'_>>,
    stop: &AtomicBool,
    final_at: &AtomicU64,
    summary: &mut Summary,
) -> Result<()> {
    let node = ipc::node(&a.run_id, "gateway-out")?;
    let svc = ipc::Services::open(&node, "wmr-gateway")?;
    let deep = contract::names::MONITOR_BUFFER;
    let (state, torque, cmd, sp, sc, ss) = (
        plant_side.then(|| ipc::subscriber(&svc.state, deep, s::STATE)).transpose()?,
        (!plant_side).then(|| ipc::subscriber(&svc.torque, deep, s::TORQUE)).transpose()?,
        plant_side.then(|| ipc::subscriber(&svc.command, 16, s::COMMAND)).transpose()?,
        plant_side.then(|| ipc::subscriber(&svc.status_plant, 16, s::STATUS_PLANT)).transpose()?,
        (!plant_side).then(|| ipc::subscriber(&svc.status_controller, 16, s::STATUS_CONTROLLER)).transpose()?,
        plant_side.then(|| ipc::subscriber(&svc.status_supervisor, 16, s::STATUS_SUPERVISOR)).transpose()?,
    );
    let wake = if plant_side {
        ipc::listener(&svc.state_event, s::STATE_EVENT)?
    } else {
        ipc::listener(&svc.torque_event, s::TORQUE_EVENT)?
    };
    let mut seqs: BTreeMap<Kind, u64> = BTreeMap::new();
    let mut buf = Vec::with_capacity(wire::HEADER + 256);
    let mut put = |m: Msg, summary: &mut Summary| {
        let k = m.kind();
        let seq = seqs.entry(k).or_insert(0);
        wire::encode(&m, Envelope { gw_seq: *seq, gw_send_ns: rt::now_ns() }, &mut buf);
        *seq += 1;
        match publishers.get(&k).map(|p| p.put(buf.as_slice()).wait()) {
            Some(Ok(())) => *summary.sent.entry(k.name()).or_insert(0) += 1,
            _ => summary.put_failures += 1,
        }
    };
    loop {
        // the peer's event, or 1 ms: statuses and commands ride on the next wake
        ipc::wait(&wake, Duration::from_millis(1));
        if let Some(sub) = &cmd {
            while let Some(c) = ipc::receive::<Command>(sub) {
                put(Msg::Command(c), summary);
            }
        }
        if let Some(sub) = &state {
            while let Some(st) = ipc::receive::<State>(sub) {
                put(Msg::State(st), summary);
                if st.flags & state_flags::FINAL != 0 {
                    final_at.store(rt::now_ns(), Ordering::Relaxed);
                }
            }
        }
        if let Some(sub) = &torque {
            while let Some(t) = ipc::receive::<Torque>(sub) {
                put(Msg::Torque(t), summary);
            }
        }
        for (sub, k) in [(&sp, Kind::StatusPlant), (&sc, Kind::StatusController), (&ss, Kind::StatusSupervisor)] {
            if let Some(sub) = sub {
                while let Some(st) = ipc::receive::<Status>(sub) {
                    put(Msg::Status(k, st), summary);
                    // the local controller is done (it saw FINAL or STOP, or gave up): so is its
                    // link, even if the run's FINAL never crossed (a cut link)
                    if k == Kind::StatusController && st.phase == contract::phase::DONE {
                        final_at.store(rt::now_ns(), Ordering::Relaxed);
                    }
                }
            }
        }
        let f = final_at.load(Ordering::Relaxed);
        if stop.load(Ordering::Relaxed) || (f > 0 && rt::now_ns() > f + a.linger_ms * 1_000_000) {
            return Ok(());
        }
    }
}

type Delivered = (BTreeMap<&'static str, retime::Order>, BTreeMap<String, u64>, u64, u64);

/// Zenoh → local iceoryx2: every sample checked, in order, restamped on the plant side.
fn deliver(
    run_id: &str,
    plant_side: bool,
    recv_kinds: &[Kind],
    rx: Receiver<Frame>,
    stop: &AtomicBool,
    final_at: &AtomicU64,
) -> Result<Delivered> {
    let node = ipc::node(run_id, "gateway-in")?;
    let svc = ipc::Services::open(&node, "wmr-gateway")?;
    let torque_pub = plant_side.then(|| ipc::publisher(&svc.torque, s::TORQUE)).transpose()?;
    let torque_ev = plant_side.then(|| ipc::notifier(&svc.torque_event, s::TORQUE_EVENT)).transpose()?;
    let sc_pub = plant_side.then(|| ipc::publisher(&svc.status_controller, s::STATUS_CONTROLLER)).transpose()?;
    let state_pub = (!plant_side).then(|| ipc::publisher(&svc.state, s::STATE)).transpose()?;
    let state_ev = (!plant_side).then(|| ipc::notifier(&svc.state_event, s::STATE_EVENT)).transpose()?;
    let cmd_pub = (!plant_side).then(|| ipc::publisher(&svc.command, s::COMMAND)).transpose()?;
    let cmd_ev = (!plant_side).then(|| ipc::notifier(&svc.command_event, s::COMMAND_EVENT)).transpose()?;
    let sp_pub = (!plant_side).then(|| ipc::publisher(&svc.status_plant, s::STATUS_PLANT)).transpose()?;
    let ss_pub = (!plant_side).then(|| ipc::publisher(&svc.status_supervisor, s::STATUS_SUPERVISOR)).transpose()?;
    let mut order: BTreeMap<&'static str, retime::Order> = BTreeMap::new();
    let mut refused: BTreeMap<String, u64> = BTreeMap::new();
    let (mut wrong, mut failures) = (0u64, 0u64);
    let mut ok = |r: Result<(), ipc::SendFailure>| failures += u64::from(r.is_err());
    while !stop.load(Ordering::Relaxed) {
        let f = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(f) => f,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let bytes = f.buf.get(..usize::from(f.len)).unwrap_or(&[]);
        let (env, m) = match wire::decode(bytes) {
            Ok(x) => x,
            Err(e) => {
                let why = if f.len == u16::MAX { "longer than any message".to_string() } else { e.to_string() };
                *refused.entry(why).or_insert(0) += 1;
                continue;
            }
        };
        if !recv_kinds.contains(&m.kind()) {
            wrong += 1;
            continue;
        }
        if !order.entry(m.kind().name()).or_default().admit(env.gw_seq) {
            continue;
        }
        match m {
            Msg::Torque(t) => {
                if let (Some(p), Some(n)) = (&torque_pub, &torque_ev) {
                    ok(ipc::send(p, retime::torque_here(&t, f.arrived_ns)));
                    ipc::notify(n);
                }
            }
            Msg::Status(Kind::StatusController, st) => {
                if let Some(p) = &sc_pub {
                    ok(ipc::send(p, retime::status_here(&st, f.arrived_ns)));
                }
            }
            Msg::State(st) => {
                if let (Some(p), Some(n)) = (&state_pub, &state_ev) {
                    ok(ipc::send(p, st));
                    ipc::notify(n);
                }
                if st.flags & state_flags::FINAL != 0 {
                    final_at.store(rt::now_ns(), Ordering::Relaxed);
                }
            }
            Msg::Command(c) => {
                if let (Some(p), Some(n)) = (&cmd_pub, &cmd_ev) {
                    ok(ipc::send(p, c));
                    ipc::notify(n);
                }
            }
            Msg::Status(Kind::StatusPlant, st) => {
                if let Some(p) = &sp_pub {
                    ok(ipc::send(p, st));
                }
            }
            Msg::Status(_, st) => {
                if let Some(p) = &ss_pub {
                    ok(ipc::send(p, st));
                }
            }
        }
    }
    Ok((order, refused, wrong, failures))
}
