//! drive-sim: an emulated SLCAN adapter with ODrive axes behind it, one pseudo-terminal per
//! `[[bus]]` of a bridge config, driving the WMR plant of `common` (slip, skid and the
//! scenario's disturbances included). Each bus's pseudo-terminal is linked at the `device`
//! path of the config, so the bridge opens it as it would a CANable.
//!
//!     drive-sim --scenario FILE --config BRIDGE.toml [--firmware 0.5.6|0.6] [--truth truth.csv]
//!               [--fault SPEC]...
//!
//! It emulates the firmware the config names (or `--firmware`, to put a drive of the other line
//! on the bus), paces its frames at the bus bitrate (a frame over the per-tick bit budget waits
//! for the next tick, as on a bus; one that finds 64 waiting is dropped), sends encoder estimates and heartbeats at the config's rates, and on 0.6 the
//! cyclic Get_Torques, Get_Bus_Voltage_Current and Get_Temperature at theirs; it answers remote
//! requests (0.6: Get_Version with `--fw-version`, Get_Error) and implements the axis states,
//! Clear_Errors, Estop and the watchdog ([`axis`]). Fault modes: [`fault`]. The truth (pose
//! of T, u, r) goes to `--truth` at every tick, beside what the encoders report, so odometry
//! can be compared with it. Plant time starts at the first non-zero torque command. Prints
//! `drive-sim: ready` once every bus is linked, and one line per axis event.

mod axis;
mod fault;
mod pty;
mod trace;

use anyhow::{Context, Result};
use axis::SimAxis;
use clap::Parser;
use common::inject::WithInjections;
use common::plant::Plant;
use common::scenario::Scenario;
use contract::rt::{now_ns, sleep_until_ns};
use drive_bridge::cansimple::{self, decode, frame_bits, Firmware, Frame, Version};
use drive_bridge::config::{BridgeConfig, Side};
use drive_bridge::slcan::{self, Line, Splitter};
use fault::Fault;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use trace::Trace;

#[derive(Parser)]
#[command(
    name = "drive-sim",
    version,
    about = "Emulated SLCAN adapter + ODrive axes on pseudo-terminals, driving the WMR plant"
)]
struct Args {
    #[arg(long)]
    scenario: PathBuf,
    #[arg(long)]
    config: PathBuf,
    /// The firmware the emulated drives run (default: the config's `[drive] firmware`).
    #[arg(long, value_parser = parse_firmware)]
    firmware: Option<Firmware>,
    /// What a 0.6 drive answers to Get_Version (major.minor.revision).
    #[arg(long, default_value = "0.6.10")]
    fw_version: String,
    /// The motors' torque limit [N·m, motor side] (default: none beyond the bridge's clamp).
    #[arg(long)]
    motor_limit_nm: Option<f32>,
    /// CSV of the true robot state at every tick.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// The axes' watchdog timeout [ms] (ODrive `axis.config.watchdog_timeout`); 0 disables it.
    #[arg(long, default_value_t = 50)]
    watchdog_ms: u64,
    /// Print the frames the bus carries for N ms from the host's first one, both ways, as SLCAN
    /// text with the time since it (what a bus analyser would show of the bridge's start-up;
    /// the drives' encoder estimates, one per axis and ms, are left out).
    #[arg(long, default_value_t = 0)]
    trace_ms: u64,
    /// Fault modes (repeatable), words separated by spaces: `at=2s axis=1 error=0x200` (an axis
    /// error → IDLE), `at=2s axis=2 silent` (the axis stops sending), `axis=1 refuse` (never
    /// reaches closed loop), `at=1.5s axis=1 encoder=nan|inf|absurd` (its encoder estimates),
    /// `at=2s axis=1 bel` (the adapter of its bus refuses every host frame), on 0.6 `at=2s
    /// axis=2 undervoltage|overtemp` (a disarm with its reason), `drop-every=N` and
    /// `corrupt-every=N` (outgoing frames).
    #[arg(long = "fault")]
    fault: Vec<String>,
    /// Run the emulator's loop at SCHED_FIFO 85 with mlockall on CPU 0 (the drives' own MCUs
    /// are real-time; the rig's loops sit on CPU 1 with --rt).
    #[arg(long)]
    rt: bool,
    /// Print `drive-sim: mark: t = … s, u = … m/s, r = … rad/s` once, at the first tick of the
    /// robot's time (from its first torque) at or after SECONDS: a moment a test can act on
    /// (a Ctrl-C while the robot moves) without a sleep.
    #[arg(long, value_name = "SECONDS")]
    mark_at: Option<f64>,
    /// Write every frame the host puts on the buses to FILE, one line each, in bus order as
    /// they arrive (`bus B node N cmd 0xCC WORDS`), written out after every read: what a bus
    /// analyser on the host's side would log (the crash-path tests read the frames after an
    /// Estop).
    #[arg(long, value_name = "FILE")]
    host_log: Option<PathBuf>,
}

fn parse_firmware(s: &str) -> Result<Firmware, String> {
    match s {
        "0.5.6" => Ok(Firmware::V0_5_6),
        "0.6" => Ok(Firmware::V0_6),
        _ => Err(format!("`{s}`: one of 0.5.6, 0.6")),
    }
}

fn parse_version(s: &str) -> Result<Version> {
    let p: Vec<u8> = s.split('.').map(|x| x.parse::<u8>()).collect::<Result<_, _>>().context("--fw-version")?;
    let [a, b, c] = p[..] else { anyhow::bail!("--fw-version {s}: major.minor.revision") };
    // hardware 4.4.58 is arbitrary: the bridge reads only the firmware
    Ok(Version { protocol: 2, hw: [4, 4, 58], fw: [a, b, c], fw_unreleased: 0 })
}

/// The emulated buses: their pseudo-terminals and line splitters.
struct Buses {
    ptys: Vec<pty::Pty>,
    splitters: Vec<Splitter>,
    trace: Trace,
    /// Frames waiting for the bus, per bus, oldest first.
    backlog: Vec<std::collections::VecDeque<Frame>>,
    /// Per bus: the adapter refuses every host frame (fault `bel`).
    refusing: Vec<bool>,
    /// Per bus: the adapter holds the frames for the host (fault `backlog`).
    held: Vec<Option<Held>>,
    /// The adapters drop the host's frames queued with a `C` (fault `close-drops`).
    close_drops: bool,
    /// `--host-log`: every host frame on the bus.
    host_log: Option<std::io::BufWriter<std::fs::File>>,
    /// Fault `bel-cmd`: (bus, node, command, refusals left; None: every one).
    refuse_cmd: Vec<(usize, u8, u8, Option<u32>)>,
}

/// A backlog in an adapter: the bytes for the host, handed over every `every_ticks`.
struct Held {
    every_ticks: u64,
    bytes: Vec<u8>,
}

impl Buses {
    /// Bytes for the host on bus `bi`: written now, or held by an adapter with a backlog.
    fn host_bytes(&mut self, bi: usize, b: &[u8]) {
        match self.held[bi].as_mut() {
            Some(h) => h.bytes.extend_from_slice(b),
            None => {
                let _ = self.ptys[bi].write(b);
            }
        }
    }

    /// An adapter with a backlog hands over what it held, at its period.
    fn release(&mut self, tick: u64) {
        for (bi, h) in self.held.iter_mut().enumerate() {
            if let Some(h) = h.as_mut().filter(|h| tick.is_multiple_of(h.every_ticks)) {
                let _ = self.ptys[bi].write(&h.bytes);
                h.bytes.clear();
            }
        }
    }
}

impl Buses {
    fn new(
        ptys: Vec<pty::Pty>,
        faults: &[Fault],
        trace: Trace,
        host_log: Option<std::io::BufWriter<std::fs::File>>,
    ) -> Buses {
        Buses {
            splitters: ptys.iter().map(|_| Splitter::default()).collect(),
            backlog: ptys.iter().map(|_| Default::default()).collect(),
            refusing: vec![false; ptys.len()],
            held: ptys.iter().map(|_| None).collect(),
            close_drops: faults.iter().any(|f| f.close_drops),
            trace,
            host_log,
            refuse_cmd: Vec::new(),
            ptys,
        }
    }

    /// Host → drives: every frame waiting on every bus, handed to its axes. Returns the bits
    /// the host used on each bus. A change of an axis's state is printed with the truth at that
    /// moment (`truth`: t [s], u [m/s], r [rad/s]), so a test reads how fast the robot went when
    /// the host let go of it.
    fn receive(&mut self, fw: Firmware, axes: &mut [SimAxis], now: u64, truth: [f64; 3]) -> Vec<u64> {
        let mut buf = [0u8; 4096];
        let mut host_bits = vec![0u64; self.ptys.len()];
        for (bi, p) in self.ptys.iter().enumerate() {
            loop {
                let n = p.read(&mut buf);
                if n == 0 {
                    break;
                }
                let mut lines = Vec::new();
                self.splitters[bi].feed(&buf[..n], |l| lines.push(l));
                // fault `close-drops`: a `C` in this read closes the channel with the frames
                // that came with it still queued: they never reach the bus
                let closes = buf[..n].split(|b| *b == b'\r').any(|l| l == b"C");
                if self.close_drops && closes {
                    let dropped = lines.iter().filter(|l| matches!(l, Line::Frame(_))).count();
                    println!("drive-sim: bus {bi} adapter closed by `C` with {dropped} host frames queued: dropped");
                    continue;
                }
                for l in lines {
                    let Line::Frame(f) = l else { continue };
                    if self.refusing[bi] {
                        // the adapter's refusal: BEL, and the frame never reaches the bus
                        let _ = p.write(b"\x07");
                        continue;
                    }
                    let kind = self
                        .refuse_cmd
                        .iter_mut()
                        .find(|(b, n, c, left)| *b == bi && *n == f.node() && *c == f.cmd() && *left != Some(0));
                    if let Some((_, _, _, left)) = kind {
                        if let Some(k) = left.as_mut() {
                            *k -= 1;
                        }
                        let _ = p.write(b"\x07");
                        println!("drive-sim: bus {bi} adapter refused node {} cmd 0x{:02X} (BEL)", f.node(), f.cmd());
                        continue;
                    }
                    self.trace.frame(bi, "host→drive", &f, now);
                    host_bits[bi] += u64::from(frame_bits(if f.rtr { 0 } else { f.len }));
                    let m = decode(fw, &f);
                    if let Some(w) = self.host_log.as_mut() {
                        let _ = writeln!(w, "bus {bi} node {} cmd 0x{:02X} {}", f.node(), f.cmd(), m.words(fw));
                    }
                    for x in axes.iter_mut().filter(|x| x.bus == bi && x.node == f.node()) {
                        if let Some(line) = x.handle(&m, now) {
                            let [t, u, r] = truth;
                            println!("drive-sim: {line} [truth t = {t:.3} s, u = {u:+.4} m/s, r = {r:+.4} rad/s]");
                        }
                    }
                }
                if let Some(w) = self.host_log.as_mut() {
                    let _ = w.flush();
                }
            }
        }
        host_bits
    }
}

/// The per-tick frame schedule of an axis (in ticks; 0 = never).
#[derive(Clone, Copy)]
struct Rates {
    encoder: u64,
    heartbeat: u64,
    torques: u64,
    bus: u64,
    temperature: u64,
}

/// What an axis sends at tick `tick`: the replies it owes, then its cyclic frames.
fn frames_of(x: &mut SimAxis, tick: u64, r: Rates) -> Vec<Frame> {
    let due = |every: u64| every > 0 && tick.is_multiple_of(every);
    let mut out: Vec<Frame> = x.replies.iter_mut().filter_map(Option::take).collect();
    if due(r.encoder) {
        let mut live = (x.pos_rev as f32, x.vel_revps as f32);
        if x.jitter && x.vel_revps.abs() < 1e-3 {
            // one count (1/8192 rev) of noise at standstill, and its rate over the 1 ms estimate
            x.jitter_phase = !x.jitter_phase;
            let count = 1.0 / 8192.0;
            live = if x.jitter_phase { (live.0 + count, count * 1000.0) } else { (live.0, -count * 1000.0) };
        }
        let (pos, vel) = x.bad_encoder.map(|v| (v, v)).or(x.frozen).unwrap_or(live);
        out.push(cansimple::encoder_estimates(x.node, pos, vel));
    }
    if due(r.heartbeat) {
        out.push(x.heartbeat_frame());
    }
    if x.fw == Firmware::V0_6 {
        if due(r.torques) {
            out.push(x.torques_frame());
        }
        if due(r.bus) {
            out.push(x.bus_frame());
        }
        if due(r.temperature) {
            out.push(x.temperature_frame());
        }
    }
    out
}

/// Counters of what the drives sent.
#[derive(Default)]
struct Sent {
    frames: u64,
    over_budget: u64,
}

/// Frames a bus holds back when a tick's bit budget is spent (a CAN bus delays a frame that
/// loses arbitration; it does not drop it). Beyond this the frame is dropped and counted, as a
/// drive's full transmit queue would.
const BACKLOG: usize = 64;

/// Drives → host, within each bus's bit budget for this tick: first what waited from earlier
/// ticks, then this tick's frames; what does not fit waits for the next tick.
#[allow(clippy::too_many_arguments)]
fn transmit(
    buses: &mut Buses,
    cfg: &BridgeConfig,
    axes: &mut [SimAxis],
    faults: &[Fault],
    tick: u64,
    r: Rates,
    h_s: f64,
    host_bits: &[u64],
    sent: &mut Sent,
) {
    let mut out = [0u8; 22];
    for (bi, used) in host_bits.iter().enumerate() {
        let mut budget = ((cfg.bus[bi].bitrate as f64 * h_s) as u64).saturating_sub(*used);
        let mut queue = std::mem::take(&mut buses.backlog[bi]);
        for x in axes.iter_mut().filter(|x| x.bus == bi && !x.silent) {
            queue.extend(frames_of(x, tick, r));
        }
        let mut waiting = std::collections::VecDeque::new();
        for f in queue {
            let bits = u64::from(frame_bits(f.len));
            if bits > budget || !waiting.is_empty() {
                if waiting.len() < BACKLOG {
                    waiting.push_back(f);
                } else {
                    sent.over_budget += 1;
                }
                continue;
            }
            budget -= bits;
            sent.frames += 1;
            let every =
                |pick: fn(&Fault) -> u64| faults.iter().any(|ff| pick(ff) > 0 && sent.frames.is_multiple_of(pick(ff)));
            if every(|f| f.drop_every) {
                continue;
            }
            let n = slcan::encode(&f, &mut out);
            if every(|f| f.corrupt_every) {
                out[5] = b'G'; // not a hex digit: the frame is corrupted on the line
            }
            buses.host_bytes(bi, &out[..n]);
            buses.trace.frame(bi, "drive→host", &f, now_ns());
        }
        buses.backlog[bi] = waiting;
    }
    buses.release(tick);
}

/// The timed faults due at plant time `t_s`.
fn apply_faults(faults: &mut [Fault], axes: &mut [SimAxis], buses: &mut Buses, t_s: f64, h_ns: u64) {
    let (refusing, held, refuse_cmd) = (&mut buses.refusing, &mut buses.held, &mut buses.refuse_cmd);
    for f in faults.iter_mut().filter(|f| !f.done && f.timed() && t_s >= f.at_s) {
        f.done = true;
        let Some(x) = f.axis.and_then(|i| axes.get_mut(i)) else { continue };
        if let Some(cmd) = f.bel_cmd {
            refuse_cmd.push((x.bus, x.node, cmd, (f.times > 0).then_some(f.times)));
            println!(
                "drive-sim: bus {} adapter refuses node {}'s cmd 0x{cmd:02X} frames (BEL) from t = {t_s:.3} s",
                x.bus, x.node
            );
        } else if f.bel {
            refusing[x.bus] = true;
            println!("drive-sim: bus {} adapter refuses every host frame (BEL) from t = {t_s:.3} s", x.bus);
        } else if f.freeze {
            x.frozen = Some((x.pos_rev as f32, x.vel_revps as f32));
            println!("drive-sim: node {} encoder estimates frozen from t = {t_s:.3} s", x.node);
        } else if f.backlog_ms > 0 {
            held[x.bus] = Some(Held { every_ticks: (f.backlog_ms * 1_000_000 / h_ns).max(1), bytes: Vec::new() });
            println!(
                "drive-sim: bus {} adapter holds the host's frames for {} ms at a time from t = {t_s:.3} s",
                x.bus, f.backlog_ms
            );
        } else if let Some(v) = f.encoder {
            x.bad_encoder = Some(v);
            println!("drive-sim: node {} encoder estimates {v} from t = {t_s:.3} s", x.node);
        } else if f.silent {
            x.silent = true;
            println!("drive-sim: node {} gone silent at t = {t_s:.3} s", x.node);
        } else if f.undervoltage {
            x.bus_voltage_v = 8.0;
            println!("drive-sim: node {} bus voltage 8 V at t = {t_s:.3} s", x.node);
        } else if f.overtemp {
            x.fet_temp_c = 125.0;
            println!("drive-sim: node {} FET temperature 125 °C at t = {t_s:.3} s", x.node);
        } else {
            x.fail(f.error);
            println!("drive-sim: node {} axis error 0x{:X} at t = {t_s:.3} s → IDLE", x.node, f.error);
        }
    }
}

/// The axes of the config, as the firmware `fw` answering `version`; `refuse` and `unanswered`
/// faults set.
fn sim_axes(
    cfg: &BridgeConfig,
    fw: Firmware,
    version: Version,
    (limit_nm, watchdog_ms): (Option<f32>, u64),
    faults: &mut [Fault],
) -> Vec<SimAxis> {
    let sdo_ids = (fw == Firmware::V0_6)
        .then_some(())
        .and(cfg.drive.sdo_enable_watchdog_id.zip(cfg.drive.sdo_watchdog_timeout_id));
    let mut axes: Vec<SimAxis> = cfg
        .axis
        .iter()
        .map(|x| {
            let bus = cfg.bus.iter().position(|b| b.name == x.bus).unwrap_or(0);
            let mut s = SimAxis::new(fw, version, x.node_id, bus, x.side == Side::Left, f64::from(x.direction));
            s.motor_limit_nm = limit_nm.unwrap_or(f32::INFINITY);
            s.watchdog_s = (watchdog_ms > 0).then(|| watchdog_ms as f32 / 1000.0);
            s.sdo_ids = sdo_ids;
            s
        })
        .collect();
    for f in
        faults.iter_mut().filter(|f| f.refuse || f.unanswered > 0 || f.ignore_idle > 0 || f.jitter || f.no_watchdog)
    {
        if let Some(x) = f.axis.and_then(|i| axes.get_mut(i)) {
            if f.no_watchdog {
                x.watchdog_s = None;
            }
            x.refuse_closed_loop |= f.refuse;
            x.unanswered = x.unanswered.max(f.unanswered);
            x.ignore_idle = x.ignore_idle.max(f.ignore_idle);
            x.jitter |= f.jitter;
        }
        f.done = true;
    }
    axes
}

/// The truth CSV, its header written.
fn truth_file(p: &std::path::Path) -> Result<std::io::BufWriter<std::fs::File>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?);
    writeln!(w, "t_s,x_m,y_m,theta_rad,u_mps,r_radps,moving")?;
    Ok(w)
}

/// `--rt`: SCHED_FIFO 85 and mlockall on CPU 0, held for the process's life.
fn real_time() {
    let p = contract::rt::RtProfile { enabled: true, plant_cpu: Some(0), ..Default::default() };
    let applied = contract::rt::apply(&p, 85, Some(0));
    for w in &applied.warnings {
        eprintln!("drive-sim: warning: {w}");
    }
    std::mem::forget(applied); // keeps /dev/cpu_dma_latency held for the process's life
}

/// Each side's wheel torque, summed over its axes.
fn wheel_torques(axes: &[SimAxis], gear: f64) -> [f64; 2] {
    let mut wheel = [0.0f64; 2];
    for x in axes {
        wheel[usize::from(!x.left)] += x.torque() * gear * x.direction;
    }
    wheel
}

impl Rates {
    /// The config's rates in ticks (the 0.6 telemetry off on 0.5.6).
    fn of(cfg: &BridgeConfig, v6: bool) -> Rates {
        let [torques, bus, temperature] =
            if v6 { cfg.telemetry_rates_ms().map(|ms| if ms == 0 { 0 } else { ms.max(1) }) } else { [0; 3] };
        Rates {
            encoder: cfg.drive.encoder_rate_ms.max(1),
            heartbeat: cfg.drive.heartbeat_rate_ms.max(1),
            torques,
            bus,
            temperature,
        }
    }
}

/// `--host-log FILE`, created.
fn host_log(p: &Option<PathBuf>) -> Result<Option<std::io::BufWriter<std::fs::File>>> {
    p.as_ref()
        .map(|p| {
            Ok(std::io::BufWriter::new(
                std::fs::File::create(p).with_context(|| format!("--host-log {}", p.display()))?,
            ))
        })
        .transpose()
}

fn main() -> Result<()> {
    let mut a = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))?;
    }
    let scn = Scenario::load(&a.scenario)?;
    let cfg = BridgeConfig::load(&a.config)?;
    let fw = a.firmware.unwrap_or(cfg.firmware());
    let version = parse_version(&a.fw_version)?;
    let v6 = fw == Firmware::V0_6;
    let mut faults: Vec<Fault> = a.fault.iter().map(|s| fault::parse(s, v6)).collect::<Result<_>>()?;
    let ptys: Vec<pty::Pty> = cfg.bus.iter().map(|_| pty::Pty::open()).collect::<Result<_>>()?;
    for (b, p) in cfg.bus.iter().zip(&ptys) {
        p.link(&b.device)?;
        println!("drive-sim: bus {}: {} linked at {} ({} bit/s)", b.name, p.slave_path, b.device, b.bitrate);
    }
    let mut axes = sim_axes(&cfg, fw, version, (a.motor_limit_nm, a.watchdog_ms), &mut faults);
    let injections = scn.physical_injections();
    let dist = WithInjections { base: &scn.disturbance, injections: &injections };
    let mut plant = Plant::new(scn.robot, scn.initial.pose, scn.sim.plant_substeps);
    let (h_s, gear) = (scn.sim.step_s, cfg.drive.gear_ratio);
    let h_ns = (h_s * 1e9).round() as u64;
    let (r_m, b_m) = (scn.robot.r_m, scn.robot.b_m);
    let mut truth = a.truth.as_deref().map(truth_file).transpose()?;
    if a.rt {
        real_time();
    }
    println!(
        "drive-sim: ready (firmware {}{})",
        fw.label(),
        if v6 { format!(", answers {}", version.fw_label()) } else { String::new() }
    );
    std::io::stdout().flush()?;

    let rates = Rates::of(&cfg, v6);
    let mut buses =
        Buses::new(ptys, &faults, Trace { fw, for_ns: a.trace_ms * 1_000_000, t0_ns: 0 }, host_log(&a.host_log)?);
    let mut sent = Sent::default();
    let mut t_plant: Option<u64> = None; // plant ticks since the first non-zero torque
    let mut next = now_ns();
    let mut tick = 0u64;
    while !stop.load(Ordering::Relaxed) {
        next += h_ns;
        sleep_until_ns(next);
        let now = now_ns();
        let t_s = t_plant.map_or(0.0, |k| k as f64 * h_s);
        let z = plant.state();
        let host_bits = buses.receive(fw, &mut axes, now, [t_s, z[3], z[4]]);
        if t_plant.is_some() {
            apply_faults(&mut faults, &mut axes, &mut buses, t_s, h_ns);
        }
        for x in axes.iter_mut() {
            if let Some(line) = x.protect(now, a.watchdog_ms * 1_000_000) {
                println!("drive-sim: {line}");
            }
        }
        let wheel = wheel_torques(&axes, gear);
        if t_plant.is_none() && (wheel[0] != 0.0 || wheel[1] != 0.0) {
            t_plant = Some(0);
        }
        if let Some(k) = t_plant.as_mut() {
            plant.step(*k as f64 * h_s, h_s, wheel, &dist);
            *k += 1;
        }
        let z = plant.state();
        let (u, r) = (z[3], z[4]);
        let t_robot = t_plant.map_or(0.0, |k| k as f64 * h_s);
        if let Some(m) = a.mark_at.filter(|&m| t_plant.is_some() && t_robot >= m) {
            a.mark_at = None;
            println!("drive-sim: mark: t = {t_robot:.3} s (asked {m} s), u = {u:+.4} m/s, r = {r:+.4} rad/s");
        }
        for x in axes.iter_mut() {
            x.follow(u, r, r_m, b_m, gear, h_s);
        }
        if let Some(w) = truth.as_mut() {
            let t = t_plant.map_or(0.0, |k| k as f64 * h_s);
            writeln!(w, "{t},{},{},{},{u},{r},{}", z[0], z[1], z[2], u8::from(t_plant.is_some()))?;
        }
        tick += 1;
        transmit(&mut buses, &cfg, &mut axes, &faults, tick, rates, h_s, &host_bits, &mut sent);
    }
    if let Some(mut w) = truth {
        w.flush()?;
    }
    println!(
        "drive-sim: stopped ({} frames sent, {} dropped with the bus backlog full)",
        sent.frames, sent.over_budget
    );
    Ok(())
}
