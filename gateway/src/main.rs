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
//!
//! The link is mutual TLS (over QUIC) with access control by default ([`security`], credentials from
//! `wmr-gateway certs`, [`certs`]); what Zenoh refuses and what the gateway's own checks refuse
//! are link events ([`watch`]), printed as JSON lines on stdout with the final summary.

mod certs;
mod retime;
mod security;
mod watch;

use anyhow::{anyhow, Context, Result};
use clap::Parser;
use contract::{ipc, rt, service as s, state_flags, Command, State, Status, Torque};
use gateway::{order, wire};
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
#[command(
    name = "wmr-gateway",
    about = "Carry a wmr-hil run's contract services to another host over Zenoh",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    run: Args,
}

#[derive(clap::Subcommand, Debug)]
enum Cmd {
    /// Make the bench's credentials: a CA and one certificate per role (plant side, controller
    /// side), private keys mode 0600. ca.pem + controller-side.{pem,key} go to the target computer.
    Certs {
        /// Folder to write ca.pem, ca.key, plant-side.pem/.key, controller-side.pem/.key into.
        #[arg(long)]
        out: std::path::PathBuf,
        /// Validity [days].
        #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(u32).range(1..=3650))]
        days: u32,
        /// A name or address the target computer connects to the bench PC by (repeatable): the
        /// plant side's certificate names it, and the controller side checks that on connect.
        #[arg(long = "plant-host", default_value = "localhost")]
        plant_host: Vec<String>,
    },
}

#[derive(clap::Args, Debug)]
struct Args {
    #[arg(long)]
    run_id: Option<String>,
    /// plant: the plant and supervisor are here; controller: controller-proc is here.
    #[arg(long, value_parser = ["plant", "controller"])]
    side: Option<String>,
    /// The folder of `wmr-gateway certs`: ca.pem and this side's certificate and key.
    #[arg(long)]
    certs: Option<std::path::PathBuf>,
    /// Plain TCP/UDP: no authentication, no encryption, no access control. Warns, and the
    /// report says so.
    #[arg(long)]
    insecure_plaintext: bool,
    /// Zenoh endpoint(s) to listen on, e.g. quic/10.0.0.1:7447 (an address of the bench PC's
    /// link to the target, not 0.0.0.0) (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoint(s) of the other gateway to connect to, e.g. quic/10.0.0.1:7447 (repeatable).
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
    /// Test hook: after this many torques, send one more copy of the last with a `gw_seq` a
    /// billion ahead (an authenticated peer forging the order; the far side must refuse it).
    #[arg(long, hide = true)]
    test_forge_gw_seq_jump_after: Option<u64>,
}

/// What a gateway did, printed as one JSON line (`{"summary": …}`) on stdout, and on stderr,
/// when it ends.
#[derive(Debug, Default, serde::Serialize)]
struct Summary {
    side: String,
    /// mutual_tls or insecure_plaintext.
    security: &'static str,
    /// This side's certificate: its role's name and SHA-256 fingerprint.
    certificate: Option<(String, String)>,
    /// The peers that were connected, by Zenoh id and certificate name.
    peers: Vec<watch::Peer>,
    handshakes_refused: u64,
    access_denied: u64,
    second_peers_refused: u64,
    /// Link events the bounded queue could not hold (every one is still counted).
    events_dropped: u64,
    sent: BTreeMap<&'static str, u64>,
    delivered: BTreeMap<&'static str, order::Order>,
    /// Samples that failed the wire checks, by reason.
    refused: BTreeMap<String, u64>,
    /// Samples of a kind this side sends, not receives (a misconfigured or rogue peer).
    wrong_direction: u64,
    /// Samples dropped because the delivery thread was behind (channel full).
    dropped_full: u64,
    put_failures: u64,
    publish_failures: u64,
}

impl Summary {
    /// The link watch's counts.
    fn count(&mut self, c: &watch::Counters) {
        self.handshakes_refused = c.handshakes_refused.load(Ordering::Relaxed);
        self.access_denied = c.access_denied.load(Ordering::Relaxed);
        self.second_peers_refused = c.second_peers_refused.load(Ordering::Relaxed);
        self.events_dropped = c.events_dropped.load(Ordering::Relaxed);
    }
}

/// A sample as copied out of Zenoh's callback (no allocation of ours per sample).
#[derive(Clone, Copy)]
struct Frame {
    len: u16,
    arrived_ns: u64,
    buf: [u8; 256],
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if let Some(Cmd::Certs { out, days, plant_host }) = cli.cmd {
        return match certs::make(&out, days, &plant_host) {
            Ok(m) => {
                for f in &m.files {
                    println!("{}", f.display());
                }
                for (name, fp) in &m.fingerprints {
                    println!("{name} sha256 {fp}");
                }
                println!(
                    "valid until {}; to the target computer: ca.pem, controller-side.pem, controller-side.key",
                    m.not_after
                );
                std::process::ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("wmr-gateway certs: error: {e}");
                std::process::ExitCode::from(2)
            }
        };
    }
    match run(cli.run) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wmr-gateway: error: {e:#}");
            std::process::ExitCode::from(5)
        }
    }
}

fn run(a: Args) -> Result<()> {
    let run_id = a.run_id.clone().ok_or_else(|| anyhow!("give --run-id ID"))?;
    let side = a.side.clone().ok_or_else(|| anyhow!("give --side plant or --side controller"))?;
    contract::names::validate_run_id(&run_id).map_err(|e| anyhow!("--run-id: {e}"))?;
    if a.listen.is_empty() && a.connect.is_empty() {
        return Err(anyhow!("give --listen ENDPOINT or --connect ENDPOINT (e.g. quic/10.0.0.1:7447)"));
    }
    if a.supervised && !rt::die_with_parent() {
        return Ok(());
    }
    let plant_side = side == "plant";
    let role = if plant_side { certs::Role::Plant } else { certs::Role::Controller };
    let sec = security_of(&a, role)?;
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
    // Zenoh's refusals (handshake, access control, a second peer) become link events
    let (ev_tx, ev_rx) = sync_channel::<watch::LinkEvent>(256);
    let sink = watch::Sink::new(ev_tx);
    install_watch(&sink)?;
    let config = security::zenoh_config(&run_id, role, &a.listen, &a.connect, &sec)?;
    let session = zenoh::open(config).wait().map_err(|e| anyhow!("opening the zenoh session: {e}"))?;
    let send_kinds = security::sent_by(role);
    let recv_kinds = security::sent_by(role.other());
    let publishers = declare_publishers(&session, &run_id, send_kinds)?;
    let (tx, rx) = sync_channel::<Frame>(4096);
    let dropped_full = Arc::new(AtomicU64::new(0));
    let _subs = declare_subscribers(&session, &run_id, &tx, &dropped_full)?;
    drop(tx);

    let final_at = Arc::new(AtomicU64::new(0));
    let deliver = {
        let (run_id, stop, final_at, sink) = (run_id.clone(), stop.clone(), final_at.clone(), sink.clone());
        std::thread::Builder::new()
            .name("deliver".into())
            .spawn(move || deliver(&run_id, plant_side, recv_kinds, rx, &stop, &final_at, &sink))
            .context("starting the delivery thread")?
    };
    let watcher = {
        let (session, stop) = (session.clone(), stop.clone());
        std::thread::Builder::new()
            .name("link-watch".into())
            .spawn(move || watch::run(&session, ev_rx, &stop))
            .context("starting the link watch")?
    };

    let mut summary = Summary { side: side.clone(), security: sec.name(), ..Default::default() };
    if let security::Security::MutualTls(f) = &sec {
        summary.certificate = Some((role.common_name().to_string(), certs::fingerprint_of(&f.cert)?));
    }
    let r = forward(&a, &run_id, plant_side, &publishers, &stop, &final_at, &mut summary);
    stop.store(true, Ordering::Relaxed);
    let d = deliver.join().map_err(|_| anyhow!("the delivery thread panicked"))?;
    let (delivered, refused, wrong, publish_failures) = d?;
    summary.peers = watcher.join().map_err(|_| anyhow!("the link watch panicked"))?;
    if let security::Security::MutualTls(f) = &sec {
        // the far role's certificate as the bench issued it, when its file is beside ours
        let issued = f.cert.with_file_name(format!("{}.pem", role.other().file_stem()));
        for p in summary.peers.iter_mut().filter(|p| p.certificate.as_deref() == Some(role.other().common_name())) {
            p.sha256 = certs::fingerprint_of(&issued).ok();
        }
    }
    summary.count(&sink.counters);
    summary.delivered = delivered;
    summary.refused = refused;
    summary.wrong_direction = wrong;
    summary.publish_failures = publish_failures;
    summary.dropped_full = dropped_full.load(Ordering::Relaxed);
    let text = serde_json::to_string(&summary).unwrap_or_default();
    eprintln!("wmr-gateway: {text}");
    println!("{{\"summary\":{text}}}");
    drop(publishers);
    let _ = session.close().wait();
    r
}

/// The link's security from the command line: mutual TLS with the role's files, or plaintext
/// when asked for by name (warned).
fn security_of(a: &Args, role: certs::Role) -> Result<security::Security> {
    Ok(match (&a.certs, a.insecure_plaintext) {
        (_, true) => {
            eprintln!(
                "wmr-gateway: WARNING: --insecure-plaintext: the link is neither authenticated nor encrypted, and has no \
                 access control; anyone who reaches the port can read the run and drive the motors"
            );
            security::Security::InsecurePlaintext
        }
        (Some(dir), false) => security::Security::MutualTls(
            certs::RoleFiles::open(dir, role).with_context(|| format!("--certs {}", dir.display()))?,
        ),
        (None, false) => {
            return Err(anyhow!(
                "give --certs DIR (made by `wmr-gateway certs --out DIR`) for mutual TLS, or --insecure-plaintext"
            ))
        }
    })
}

/// The tracing subscriber: the link watch's layer (Zenoh's refusal records → events) and
/// Zenoh's own warnings on stderr (more with WMR_LOG).
fn install_watch(sink: &watch::Sink) -> Result<()> {
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::Layer;
    let layer = watch::Watch(sink.clone()).with_filter(watch::targets());
    // Zenoh's own warnings (and more with WMR_LOG, e.g. WMR_LOG=zenoh_transport=debug) on stderr
    let filter = tracing_subscriber::EnvFilter::try_from_env("WMR_LOG").unwrap_or_else(|_| "warn".into());
    let log = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_filter(filter);
    tracing::subscriber::set_global_default(tracing_subscriber::registry().with(layer).with(log))
        .context("installing the link watch")
}

/// A publisher for every kind this side sends, for the far side only.
fn declare_publishers(
    session: &zenoh::Session,
    run_id: &str,
    send_kinds: &[Kind],
) -> Result<BTreeMap<Kind, zenoh::pubsub::Publisher<'static>>> {
    let key = |k: Kind| security::key(run_id, k);
    let mut publishers = BTreeMap::new();
    for &k in send_kinds {
        let p = session
            .declare_publisher(key(k))
            // for the far side only (our own subscribers refuse our samples anyway), and so
            // its matching status says whether the far side subscribes
            .allowed_destination(Locality::Remote)
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .wait()
            .map_err(|e| anyhow!("declaring the zenoh publisher {}: {e}", key(k)))?;
        publishers.insert(k, p);
    }
    Ok(publishers)
}

/// A subscriber for every kind of the run, copying each sample of the far side into a frame
/// for the delivery thread (a full channel drops and counts).
fn declare_subscribers(
    session: &zenoh::Session,
    run_id: &str,
    tx: &std::sync::mpsc::SyncSender<Frame>,
    dropped_full: &Arc<AtomicU64>,
) -> Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let key = |k: Kind| security::key(run_id, k);
    // a subscriber for every kind of the run, for the far side's samples only (our own
    // publications would otherwise come back through the session): what the far side may not
    // send is then refused where it can be seen — by access control, or as the wrong direction
    let mut subs = Vec::new();
    for k in wire::KINDS {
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
    Ok(subs)
}

/// Waits until the far side subscribes to each of `kinds` (Zenoh's matching status), or until
/// stopped (false). A sample with no route yet is dropped, and across the link the
/// controller's READY can come through before the plant → controller routes exist: the state
/// 0 and the START of a lockstep run were lost that way (the plant then waited out its
/// lockstep timeout and held τ for tick 0, so the run no longer equalled `simulate`). The
/// plant side opens the local ports that stand for the controller — which the supervisor waits
/// for before it sends START — only once these routes exist; the supervisor's connect timeout
/// bounds the wait.
fn wait_for_routes(
    publishers: &BTreeMap<Kind, zenoh::pubsub::Publisher<'_>>,
    kinds: &[Kind],
    stop: &AtomicBool,
) -> bool {
    let routed = |k: &Kind| publishers.get(k).is_some_and(|p| p.matching_status().wait().is_ok_and(|m| m.matching()));
    while !kinds.iter().all(routed) {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    true
}

/// Local iceoryx2 → Zenoh, until stopped or `linger_ms` after FINAL.
fn forward(
    a: &Args,
    run_id: &str,
    plant_side: bool,
    publishers: &BTreeMap<Kind, zenoh::pubsub::Publisher<'_>>,
    stop: &AtomicBool,
    final_at: &AtomicU64,
    summary: &mut Summary,
) -> Result<()> {
    let node = ipc::node(run_id, "gateway-out")?;
    let svc = ipc::Services::open(&node, "wmr-gateway")?;
    if plant_side && !wait_for_routes(publishers, &[Kind::State, Kind::Command], stop) {
        return Ok(());
    }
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
        if k == Kind::Torque && a.test_forge_gw_seq_jump_after == Some(*seq) {
            wire::encode(&m, Envelope { gw_seq: *seq + 1_000_000_000, gw_send_ns: rt::now_ns() }, &mut buf);
            if let Some(p) = publishers.get(&k) {
                let _ = p.put(buf.as_slice()).wait();
            }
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

type Delivered = (BTreeMap<&'static str, order::Order>, BTreeMap<String, u64>, u64, u64);

/// Zenoh → local iceoryx2: every sample checked, in order, restamped on the plant side.
fn deliver(
    run_id: &str,
    plant_side: bool,
    recv_kinds: &[Kind],
    rx: Receiver<Frame>,
    stop: &AtomicBool,
    final_at: &AtomicU64,
    sink: &watch::Sink,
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
    let mut order: BTreeMap<&'static str, order::Order> = BTreeMap::new();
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
                sink.emit(watch::EventKind::SampleRefused, why.clone());
                *refused.entry(why).or_insert(0) += 1;
                continue;
            }
        };
        if !recv_kinds.contains(&m.kind()) {
            sink.emit(watch::EventKind::SampleRefused, format!("{}: the far side does not send it", m.kind().name()));
            wrong += 1;
            continue;
        }
        let o = order.entry(m.kind().name()).or_default();
        let floor = o.last;
        match o.admit(env.gw_seq, f.arrived_ns) {
            order::Verdict::Deliver => {}
            order::Verdict::StepBack => continue,
            order::Verdict::JumpRefused => {
                let from = floor.map_or("none".to_string(), |f| f.to_string());
                let why = format!("{}: gw_seq jump {from} -> {} refused", m.kind().name(), env.gw_seq);
                sink.emit(watch::EventKind::SampleRefused, why);
                *refused.entry("gw_seq jump".to_string()).or_insert(0) += 1;
                continue;
            }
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
