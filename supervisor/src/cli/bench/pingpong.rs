//! The IPC floor of `bench`: a bare iceoryx2 ping-pong between two processes with the rig's
//! real-time settings and its wait mechanism (publish, notify, the peer blocked in
//! `ipc::wait`: ppoll on the listener, then a drain), and nothing else: no controller, no plant, no checks. The pinger
//! runs the plant's absolute 1/h clock and priority/CPU; the ponger the controller's. What the
//! rig's loop latency (state published → torque sent) adds over this one-way latency is the
//! rig's own cost.
//!
//! With `--period-ns 0` the two go back to back (the lockstep floor): each ping is sent the
//! moment the pong of the one before arrives, with no clock at all, so its rounds per second
//! are the most state→torque exchanges two processes can make on this machine with this wait
//! mechanism; the rig's lockstep ticks per second are measured against it (`bench`).

use crate::exit::{self, Outcome, WithCode};
use anyhow::{anyhow, Context};
use contract::ipc;
use contract::rt::{now_ns, sleep_until_ns};
use hdrhistogram::serialization::{Serializer, V2Serializer};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The bytes of a ping beyond its three stamps: a ping is as large as the rig's state.
const PAD: usize = std::mem::size_of::<contract::payload::State>() - 24;

/// One ping or pong: when it was sent, and (pong) when the ping arrived; padded to the size of
/// a state (what the rig's plant sends each tick).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("wmr::bench::Ping.v2")]
pub struct Ping {
    pub seq: u64,
    pub t_send_ns: u64,
    pub t_recv_ns: u64,
    pub pad: [u8; PAD],
}

impl Ping {
    fn new(seq: u64, t_send_ns: u64, t_recv_ns: u64) -> Ping {
        Ping { seq, t_send_ns, t_recv_ns, pad: [0; PAD] }
    }
}

/// Hidden: one side of the ping-pong.
#[derive(clap::Args)]
pub struct PingPongArgs {
    #[arg(long, value_parser = ["ping", "pong"])]
    pub role: String,
    #[arg(long)]
    pub run_id: String,
    #[command(flatten)]
    pub l: crate::cli::bench::floor::LoopArgs,
    /// Ping: after each ping sleep to half the period (as the plant sleeps to its deadline)
    /// instead of blocking on the pong's event.
    #[arg(long)]
    pub sleep_to_deadline: bool,
    /// Ping: where to write the one-way latency histogram (V2 serialised).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pin this side to this CPU by affinity alone (without `--rt`): the lockstep floor's
    /// "one CPU" placement, where neither hop wakes the other CPU.
    #[arg(long)]
    pub pin_cpu: Option<usize>,
}

struct Ports {
    tx_svc: ipc::PubSub<Ping>,
    tx: ipc::Pub<Ping>,
    tx_event: ipc::Notifier,
    rx: ipc::Sub<Ping>,
    rx_event: ipc::Listener,
}

fn ports(node: &ipc::IpcNode, ping: bool) -> anyhow::Result<Ports> {
    let pubsub = |name: &'static str| -> anyhow::Result<ipc::PubSub<Ping>> {
        node.service_builder(&name.try_into().map_err(|e| anyhow!("{name}: {e}"))?)
            .publish_subscribe::<Ping>()
            .history_size(0)
            .subscriber_max_buffer_size(1)
            .enable_safe_overflow(true)
            .max_publishers(1)
            .max_subscribers(1)
            .open_or_create()
            .map_err(|e| anyhow!("iceoryx2: opening {name}: {e}"))
    };
    let event = |name: &'static str| -> anyhow::Result<ipc::Event> {
        node.service_builder(&name.try_into().map_err(|e| anyhow!("{name}: {e}"))?)
            .event()
            .open_or_create()
            .map_err(|e| anyhow!("iceoryx2: opening {name}: {e}"))
    };
    let (out, back) = if ping { ("wmr/bench/ping", "wmr/bench/pong") } else { ("wmr/bench/pong", "wmr/bench/ping") };
    let (out_e, back_e) =
        if ping { ("wmr/bench/ping_evt", "wmr/bench/pong_evt") } else { ("wmr/bench/pong_evt", "wmr/bench/ping_evt") };
    let (tx_svc, rx_svc) = (pubsub(out)?, pubsub(back)?);
    let (tx_ev, rx_ev) = (event(out_e)?, event(back_e)?);
    Ok(Ports {
        tx: ipc::publisher(&tx_svc, out)?,
        tx_event: ipc::notifier(&tx_ev, out_e)?,
        rx: ipc::subscriber(&rx_svc, 1, back)?,
        rx_event: ipc::listener(&rx_ev, back_e)?,
        tx_svc,
    })
}

pub fn run(a: PingPongArgs) -> Outcome {
    let ping = a.role == "ping";
    let node = ipc::node(&a.run_id, if ping { "ping" } else { "pong" }).code(exit::INTERNAL)?;
    let p = ports(&node, ping).code(exit::INTERNAL)?;
    if let Some(c) = a.pin_cpu {
        if let Err(e) = crate::cli::bench::floor::pin_to_cpu(c) {
            eprintln!("pingpong: warning: CPU affinity to CPU {c} refused ({e})");
        }
    }
    let _rt = a.l.apply_rt("pingpong");
    if !ping {
        // answer every ping until the last one (or until the pinger is gone for 2 s)
        let mut last_seen = now_ns();
        loop {
            ipc::wait(&p.rx_event, Duration::from_millis(50));
            if let Some(m) = ipc::receive(&p.rx) {
                let t = now_ns();
                last_seen = t;
                let _ = ipc::send(&p.tx, Ping::new(m.seq, now_ns(), t));
                ipc::notify(&p.tx_event);
                if m.seq + 1 >= a.l.ticks {
                    return Ok(exit::OK);
                }
            } else if now_ns() > last_seen + 2_000_000_000 {
                return Err(anyhow!("pong: no ping for 2 s")).code(exit::INTERNAL);
            }
        }
    }
    // ping: wait for the ponger's subscriber, then one ping per period on the absolute clock
    let give_up = now_ns() + 10_000_000_000;
    while p.tx_svc.dynamic_config().number_of_subscribers() < 1 {
        if now_ns() > give_up {
            return Err(anyhow!("ping: no pong process within 10 s")).code(exit::INTERNAL);
        }
        sleep_until_ns(now_ns() + 1_000_000);
    }
    let mut one_way = Histogram::<u64>::new_with_bounds(1, 100_000_000_000, 3).expect("bounds");
    let out = a.out.clone().ok_or_else(|| anyhow!("ping needs --out")).code(exit::CONFIG)?;
    if a.l.period_ns == 0 {
        let (rounds, wall_ns) = back_to_back(&p, &a.l, &mut one_way)?;
        let rate = out.with_extension("rate");
        std::fs::write(&rate, format!("{rounds} {wall_ns}\n"))
            .with_context(|| format!("writing {}", rate.display()))
            .code(exit::INTERNAL)?;
        return write_hist(&one_way, &out);
    }
    let t0 = now_ns() + 20_000_000;
    for k in 0..a.l.ticks {
        sleep_until_ns(t0 + k * a.l.period_ns);
        let t_send = now_ns();
        let _ = ipc::send(&p.tx, Ping::new(k, t_send, 0));
        ipc::notify(&p.tx_event);
        // the pong of this ping, within one period (a late one is counted at its own seq)
        let until = t0 + (k + 1) * a.l.period_ns;
        if a.sleep_to_deadline {
            sleep_until_ns(t0 + k * a.l.period_ns + a.l.period_ns / 2);
        }
        loop {
            if let Some(m) = ipc::receive(&p.rx) {
                if m.seq == k {
                    if k >= a.l.warmup_ticks {
                        one_way.saturating_record(m.t_recv_ns.saturating_sub(t_send).max(1));
                    }
                    break;
                }
            }
            let now = now_ns();
            if now >= until {
                break;
            }
            ipc::wait(&p.rx_event, Duration::from_nanos(until - now));
        }
    }
    print_one_way(&one_way);
    write_hist(&one_way, &out)
}

/// Back-to-back rounds and their wall time [ns].
pub type Rounds = (u64, u64);

/// How long the pinger waits for one pong back to back before it gives up [ns].
const PONG_WAIT_NS: u64 = 1_000_000_000;

/// Back to back: each ping as soon as the pong before it is in. Returns the rounds after the
/// warm-up and their wall time [ns].
fn back_to_back(
    p: &Ports,
    l: &crate::cli::bench::floor::LoopArgs,
    one_way: &mut Histogram<u64>,
) -> Result<(u64, u64), crate::exit::Failure> {
    let mut t_start = now_ns();
    for k in 0..l.ticks {
        if k == l.warmup_ticks {
            t_start = now_ns();
        }
        let t_send = now_ns();
        let _ = ipc::send(&p.tx, Ping::new(k, t_send, 0));
        ipc::notify(&p.tx_event);
        let give_up = t_send + PONG_WAIT_NS;
        loop {
            if let Some(m) = ipc::receive(&p.rx) {
                if m.seq == k {
                    if k >= l.warmup_ticks {
                        one_way.saturating_record(m.t_recv_ns.saturating_sub(t_send).max(1));
                    }
                    break;
                }
            }
            let now = now_ns();
            if now >= give_up {
                return Err(anyhow!("ping: no pong of round {k} within 1 s")).code(exit::INTERNAL);
            }
            ipc::wait(&p.rx_event, Duration::from_nanos(give_up - now));
        }
    }
    Ok((l.ticks.saturating_sub(l.warmup_ticks), now_ns().saturating_sub(t_start)))
}

fn print_one_way(one_way: &Histogram<u64>) {
    eprintln!(
        "pingpong: {} pongs, one-way p50 {:.1} µs p99 {:.1} µs p99.9 {:.1} µs",
        one_way.len(),
        one_way.value_at_quantile(0.5) as f64 / 1e3,
        one_way.value_at_quantile(0.99) as f64 / 1e3,
        one_way.value_at_quantile(0.999) as f64 / 1e3
    );
}

fn write_hist(one_way: &Histogram<u64>, out: &Path) -> Outcome {
    let mut buf = Vec::new();
    V2Serializer::new().serialize(one_way, &mut buf).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
    std::fs::write(out, buf).with_context(|| format!("writing {}", out.display())).code(exit::INTERNAL)?;
    Ok(exit::OK)
}

/// Where the two sides of a ping-pong run: as the real-time profile places the plant's and the
/// controller's loops (without `--rt`: wherever the scheduler puts them), or both on one CPU by
/// affinity alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    Profile,
    OneCpu(usize),
}

/// One round of the ping-pong: the ponger with the controller's settings, the pinger with the
/// plant's; returns the one-way latency histogram and, back to back (`period_ns` 0), the rounds
/// and their wall time [ns]. Its shared memory is removed after.
pub fn round(
    plan: &super::rounds::PairPlan,
    round: u32,
    period_ns: u64,
    placement: Placement,
) -> anyhow::Result<(Histogram<u64>, Option<Rounds>)> {
    let super::rounds::PairPlan { exe, dir, ticks, warmup, rt_on, cfg } = *plan;
    let tag = match placement {
        Placement::Profile => String::new(),
        Placement::OneCpu(c) => format!("-cpu{c}"),
    };
    let id = format!("benchpp-{}-{round}-{period_ns}{tag}", std::process::id());
    let f = dir.join(format!("pingpong-{round}{}{tag}.hist", if period_ns == 0 { "-b2b" } else { "" }));
    let side = |role: &str, prio: u8, cpu: Option<usize>| {
        let mut c = Command::new(exe);
        c.args(["pingpong", "--role", role, "--run-id", &id, "--ticks", &(ticks + warmup).to_string()]);
        c.args(["--period-ns", &period_ns.to_string(), "--warmup-ticks", &warmup.to_string()]);
        c.args(["--priority", &prio.to_string()]);
        if rt_on {
            c.arg("--rt");
            if let (Some(n), Placement::Profile) = (cpu, placement) {
                c.args(["--cpu", &n.to_string()]);
            }
        }
        if let Placement::OneCpu(n) = placement {
            c.args(["--pin-cpu", &n.to_string()]);
        }
        c.stdin(Stdio::null());
        c
    };
    let mut pong = crate::run::launch::ChildProc {
        name: "pong",
        child: side("pong", cfg.controller_priority, cfg.controller_cpu).spawn().context("starting the ponger")?,
        exit: None,
    };
    let st =
        side("ping", cfg.plant_priority, cfg.plant_cpu).arg("--out").arg(&f).status().context("running the pinger");
    pong.finish(3000);
    crate::run::cleanup::remove_prefix_files(&id);
    let st = st?;
    if !st.success() {
        return Err(anyhow!("ping-pong failed: {st}"));
    }
    let h = crate::cli::bench::floor::read_hist(&f)?;
    if period_ns > 0 {
        return Ok((h, None));
    }
    let rate = f.with_extension("rate");
    let text = std::fs::read_to_string(&rate).with_context(|| format!("reading {}", rate.display()))?;
    let mut w = text.split_whitespace().map(str::parse::<u64>);
    match (w.next(), w.next()) {
        (Some(Ok(n)), Some(Ok(ns))) => Ok((h, Some((n, ns)))),
        _ => Err(anyhow!("{}: not `rounds wall_ns`", rate.display())),
    }
}
