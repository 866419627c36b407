//! drive-sim: an emulated SLCAN adapter with ODrive axes behind it, one pseudo-terminal per
//! `[[bus]]` of a bridge config, driving the WMR plant of `common` (slip, skid and the
//! scenario's disturbances included). Each bus's pseudo-terminal is linked at the `device`
//! path of the config, so the bridge opens it as it would a CANable.
//!
//!     drive-sim --scenario FILE --config BRIDGE.toml [--truth truth.csv] [--fault SPEC]...
//!
//! It paces its frames at the bus bitrate (a frame over the per-tick bit budget is dropped),
//! sends encoder estimates and heartbeats at the config's rates, and implements the axis states,
//! Clear_Errors, Estop and the watchdog. Fault modes (`--fault`): `at=2s axis=1 error=0x200`
//! (an axis error), `at=2s axis=2 silent` (the axis stops sending), `axis=1 refuse` (never
//! reaches closed loop), `at=1.5s axis=1 encoder=nan` (its encoder estimates turn NaN; also
//! `inf` and `absurd`, a speed far beyond any motor's), `drop-every=N` / `corrupt-every=N`
//! (outgoing frames). The truth (pose
//! of T, u, r) goes to `--truth` at every tick, beside what the encoders report, so odometry
//! can be compared with it. Plant time starts at the first non-zero torque command. Prints
//! `drive-sim: ready` once every bus is linked, and one line per axis event.

mod axis;
mod pty;

use anyhow::{bail, Context, Result};
use axis::SimAxis;
use clap::Parser;
use common::inject::WithInjections;
use common::plant::Plant;
use common::scenario::Scenario;
use contract::rt::{now_ns, sleep_until_ns};
use drive_bridge::cansimple::{self, axis_state, decode, frame_bits};
use drive_bridge::config::{BridgeConfig, Side};
use drive_bridge::slcan::{self, Line, Splitter};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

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
    /// CSV of the true robot state at every tick.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// The axes' watchdog timeout [ms] (ODrive `axis.config.watchdog_timeout`); 0 disables it.
    #[arg(long, default_value_t = 50)]
    watchdog_ms: u64,
    /// Fault modes, see the crate docs (repeatable).
    #[arg(long = "fault")]
    fault: Vec<String>,
    /// Run the emulator's loop at SCHED_FIFO 85 with mlockall on CPU 0 (the drives' own MCUs
    /// are real-time; the rig's loops sit on CPU 1 with --rt).
    #[arg(long)]
    rt: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Fault {
    at_s: f64,
    axis: Option<usize>,
    error: u32,
    silent: bool,
    refuse: bool,
    /// From `at`, the axis reports this position and velocity instead of its own.
    encoder: Option<f32>,
    drop_every: u64,
    corrupt_every: u64,
    done: bool,
}

fn parse_fault(s: &str) -> Result<Fault> {
    let mut f = Fault::default();
    for w in s.split_whitespace() {
        let (k, v) = w.split_once('=').unwrap_or((w, ""));
        match k {
            "at" => f.at_s = v.trim_end_matches('s').parse().with_context(|| format!("--fault {s}: at"))?,
            "axis" => f.axis = Some(v.parse().with_context(|| format!("--fault {s}: axis"))?),
            "error" => {
                f.error = u32::from_str_radix(v.trim_start_matches("0x"), 16)
                    .with_context(|| format!("--fault {s}: error (hex)"))?
            }
            "silent" => f.silent = true,
            "encoder" => {
                f.encoder = Some(match v {
                    "nan" => f32::NAN,
                    "inf" => f32::INFINITY,
                    // 1e9 turns/s: no motor turns this fast, and no position is this far
                    "absurd" => 1e9,
                    _ => bail!("--fault {s}: encoder={v}: one of nan, inf, absurd"),
                })
            }
            "refuse" => f.refuse = true,
            "drop-every" => f.drop_every = v.parse()?,
            "corrupt-every" => f.corrupt_every = v.parse()?,
            _ => bail!(
                "--fault {s}: unknown word `{k}` (at=, axis=, error=0x…, silent, refuse, encoder=nan|inf|absurd, drop-every=, corrupt-every=)"
            ),
        }
    }
    Ok(f)
}

fn main() -> Result<()> {
    let a = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))?;
    }
    let scn = Scenario::load(&a.scenario)?;
    let cfg = BridgeConfig::load(&a.config)?;
    let mut faults: Vec<Fault> = a.fault.iter().map(|s| parse_fault(s)).collect::<Result<_>>()?;
    let ptys: Vec<pty::Pty> = cfg.bus.iter().map(|_| pty::Pty::open()).collect::<Result<_>>()?;
    for (b, p) in cfg.bus.iter().zip(&ptys) {
        p.link(&b.device)?;
        println!("drive-sim: bus {}: {} linked at {} ({} bit/s)", b.name, p.slave_path, b.device, b.bitrate);
    }
    let mut axes: Vec<SimAxis> = cfg
        .axis
        .iter()
        .map(|x| SimAxis {
            node: x.node_id,
            bus: cfg.bus.iter().position(|b| b.name == x.bus).unwrap_or(0),
            left: x.side == Side::Left,
            direction: f64::from(x.direction),
            state: axis_state::IDLE,
            error: 0,
            torque_cmd_nm: 0.0,
            control_mode: 0,
            last_fed_ns: 0,
            pos_rev: 0.0,
            vel_revps: 0.0,
            silent: false,
            refuse_closed_loop: false,
            bad_encoder: None,
        })
        .collect();
    for f in faults.iter_mut().filter(|f| f.refuse) {
        if let Some(x) = f.axis.and_then(|i| axes.get_mut(i)) {
            x.refuse_closed_loop = true;
        }
        f.done = true;
    }
    let injections = scn.physical_injections();
    let dist = WithInjections { base: &scn.disturbance, injections: &injections };
    let mut plant = Plant::new(scn.robot, scn.initial.pose, scn.sim.plant_substeps);
    let (h_s, gear) = (scn.sim.step_s, cfg.drive.gear_ratio);
    let h_ns = (h_s * 1e9).round() as u64;
    let (r_m, b_m) = (scn.robot.r_m, scn.robot.b_m);
    let mut truth = match &a.truth {
        Some(p) => {
            let mut w =
                std::io::BufWriter::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?);
            writeln!(w, "t_s,x_m,y_m,theta_rad,u_mps,r_radps,moving")?;
            Some(w)
        }
        None => None,
    };
    if a.rt {
        let p = contract::rt::RtProfile { enabled: true, plant_cpu: Some(0), ..Default::default() };
        let applied = contract::rt::apply(&p, 85, Some(0));
        for w in &applied.warnings {
            eprintln!("drive-sim: warning: {w}");
        }
        std::mem::forget(applied); // keeps /dev/cpu_dma_latency held for the process's life
    }
    println!("drive-sim: ready");
    std::io::stdout().flush()?;

    let mut splitters: Vec<Splitter> = cfg.bus.iter().map(|_| Splitter::default()).collect();
    let mut buf = [0u8; 4096];
    let mut out = [0u8; 22];
    let mut sent = 0u64;
    let mut dropped_budget = 0u64;
    let mut t_plant: Option<u64> = None; // plant ticks since the first non-zero torque
    let mut next = now_ns();
    let (enc_every, hb_every) = (cfg.drive.encoder_rate_ms.max(1), cfg.drive.heartbeat_rate_ms.max(1));
    let mut tick = 0u64;
    while !stop.load(Ordering::Relaxed) {
        next += h_ns;
        sleep_until_ns(next);
        let now = now_ns();
        // host → drives
        let mut host_bits = vec![0u64; ptys.len()];
        for (bi, p) in ptys.iter().enumerate() {
            loop {
                let n = p.read(&mut buf);
                if n == 0 {
                    break;
                }
                let mut lines = Vec::new();
                splitters[bi].feed(&buf[..n], |l| lines.push(l));
                for l in lines {
                    if let Line::Frame(f) = l {
                        host_bits[bi] += u64::from(frame_bits(f.len));
                        let m = decode(&f);
                        let node = f.node();
                        for x in axes.iter_mut().filter(|x| x.bus == bi && x.node == node) {
                            if let Some(line) = x.handle(&m, now) {
                                println!("drive-sim: {line}");
                            }
                        }
                    }
                }
            }
        }
        let t_s = t_plant.map_or(0.0, |k| k as f64 * h_s);
        for f in faults.iter_mut().filter(|f| {
            !f.done && (f.error != 0 || f.silent || f.encoder.is_some()) && t_plant.is_some() && t_s >= f.at_s
        }) {
            f.done = true;
            if let Some(x) = f.axis.and_then(|i| axes.get_mut(i)) {
                if let Some(v) = f.encoder {
                    x.bad_encoder = Some(v);
                    println!("drive-sim: node {} encoder estimates {v} from t = {t_s:.3} s", x.node);
                } else if f.silent {
                    x.silent = true;
                    println!("drive-sim: node {} gone silent at t = {t_s:.3} s", x.node);
                } else {
                    x.error |= f.error;
                    x.disarm();
                    println!("drive-sim: node {} axis error 0x{:X} at t = {t_s:.3} s → IDLE", x.node, f.error);
                }
            }
        }
        if a.watchdog_ms > 0 {
            for x in axes.iter_mut() {
                if let Some(line) = x.watchdog(now, a.watchdog_ms * 1_000_000) {
                    println!("drive-sim: {line}");
                }
            }
        }
        // the plant, with each side's wheel torque summed over its axes
        let mut wheel = [0.0f64; 2];
        for x in &axes {
            wheel[usize::from(!x.left)] += x.torque() * gear * x.direction;
        }
        if t_plant.is_none() && (wheel[0] != 0.0 || wheel[1] != 0.0) {
            t_plant = Some(0);
        }
        if let Some(k) = t_plant.as_mut() {
            plant.step(*k as f64 * h_s, h_s, wheel, &dist);
            *k += 1;
        }
        let z = plant.state();
        let (u, r) = (z[3], z[4]);
        for x in axes.iter_mut() {
            let v_wheel = if x.left { u + b_m * r } else { u - b_m * r };
            x.vel_revps = v_wheel / r_m / std::f64::consts::TAU * gear * x.direction;
            x.pos_rev += x.vel_revps * h_s;
        }
        if let Some(w) = truth.as_mut() {
            writeln!(
                w,
                "{},{},{},{},{},{},{}",
                t_plant.map_or(0.0, |k| k as f64 * h_s),
                z[0],
                z[1],
                z[2],
                u,
                r,
                u8::from(t_plant.is_some())
            )?;
        }
        // drives → host, within each bus's bit budget for this tick
        tick += 1;
        for (bi, p) in ptys.iter().enumerate() {
            let mut budget = (cfg.bus[bi].bitrate as f64 * h_s) as u64;
            budget = budget.saturating_sub(host_bits[bi]);
            for x in axes.iter().filter(|x| x.bus == bi && !x.silent) {
                let mut frames = [None, None];
                if tick.is_multiple_of(enc_every) {
                    let (pos, vel) = x.bad_encoder.map_or((x.pos_rev as f32, x.vel_revps as f32), |v| (v, v));
                    frames[0] = Some(cansimple::encoder_estimates(x.node, pos, vel));
                }
                if tick.is_multiple_of(hb_every) {
                    frames[1] = Some(cansimple::heartbeat(x.node, x.error, x.state));
                }
                for f in frames.into_iter().flatten() {
                    let bits = u64::from(frame_bits(f.len));
                    if bits > budget {
                        dropped_budget += 1;
                        continue;
                    }
                    budget -= bits;
                    sent += 1;
                    if faults.iter().any(|ff| ff.drop_every > 0 && sent.is_multiple_of(ff.drop_every)) {
                        continue;
                    }
                    let n = slcan::encode(&f, &mut out);
                    if faults.iter().any(|ff| ff.corrupt_every > 0 && sent.is_multiple_of(ff.corrupt_every)) {
                        out[5] = b'G'; // not a hex digit: the frame is corrupted on the line
                    }
                    let _ = p.write(&out[..n]);
                }
            }
        }
    }
    if let Some(mut w) = truth {
        w.flush()?;
    }
    println!("drive-sim: stopped ({sent} frames sent, {dropped_budget} over the bus budget)");
    Ok(())
}
