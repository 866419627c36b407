//! `supervisor replay RUN_DIR`: the recorded state stream of a run (its `run.mcap`) fed through a
//! controller in-process, and its torques compared with the recorded ones, tick by tick.
//!
//! The controller steps on exactly the states it stepped on in the run: those answered by a
//! recorded torque, and those whose answer a scheduled drop fault swallowed. States it never
//! saw (a missed tick whose state was overwritten before the controller ran) are skipped, as
//! they were. The scenario's controller faults (corrupt, drop) are replayed with the same
//! schedule. Same controller and gains: identical, bit for bit. Another controller (`--controller`)
//! or other gains (`--set controller.fpp_nftsmc.beta1=40`): the differences.

use crate::exit::{self, Outcome, WithCode};
use crate::scenario::parse_kind;
use anyhow::{anyhow, Context};
use common::control::{Controller, ControllerKind, Measurement};
use common::inject::ControllerFaults;
use common::scenario::Scenario;
use common::sim::build_controller;
use nalgebra::Vector2;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A run folder (with run.mcap, report.json and scenario.resolved.toml).
    pub run_dir: PathBuf,
    /// Replay through this controller instead of the run's.
    #[arg(long, value_parser = parse_kind)]
    pub controller: Option<ControllerKind>,
    /// Change a scenario value before replaying, e.g. controller.fpp_nftsmc.beta1=40 (repeatable).
    #[arg(long = "set")]
    pub set: Vec<String>,
    #[arg(long)]
    pub json: bool,
    /// Do not draw replay-torques.png and replay-delta.png.
    #[arg(long)]
    pub no_plots: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    pub run_dir: String,
    pub recorded_controller: ControllerKind,
    pub replayed_controller: ControllerKind,
    pub overrides: Vec<String>,
    pub states: u64,
    pub ticks_compared: u64,
    pub identical_ticks: u64,
    /// Every compared torque equal to the bit.
    pub identical: bool,
    /// The first tick whose replayed torque differs (None: none).
    pub first_divergent_tick: Option<u64>,
    /// max over the compared ticks of max(|Δτ_L|, |Δτ_R|), finite pairs only [N·m].
    pub max_abs_delta_nm: f64,
    pub max_abs_delta_tick: Option<u64>,
    /// States the controller never stepped on in the run (no torque, no drop): skipped.
    pub states_skipped: u64,
    /// States without a torque that a scheduled drop could have swallowed: replayed as
    /// dropped. If the run's controller also missed a state inside a drop window (a stall), the
    /// recording cannot tell the two apart and the replay may diverge from that tick on.
    pub states_assumed_dropped: u64,
    /// Torques whose state is not in the recording.
    pub torques_without_state: u64,
    /// Why the replay differs, when it does: what the recording lacks, what the replay had to
    /// assume, or, with a whole recording and the same controller, that the controller itself
    /// is not deterministic.
    pub why: Vec<String>,
    /// replay.csv: k, t_s, recorded and replayed wheel torques.
    pub csv: String,
    /// replay-torques.png and replay-delta.png (None with --no-plots).
    pub plots: Option<String>,
}

/// The reasons a replay differs, most specific first.
fn why(r: &ReplayReport, rep: &serde_json::Value, no_overrides: bool) -> Vec<String> {
    let mut w = Vec::new();
    if r.replayed_controller != r.recorded_controller || !no_overrides {
        w.push("another controller or other gains than the run's (the difference is the change)".into());
        return w;
    }
    if let Some(n) = rep["recording"]["dropped"].as_u64().filter(|n| *n > 0) {
        w.push(format!("the recording lacks {n} records the run used (report.json recording.dropped)"));
    }
    if r.torques_without_state > 0 {
        w.push(format!(
            "{} recorded torques join no recorded state: the controller's steps on those ticks are unknown to the replay",
            r.torques_without_state
        ));
    }
    if r.states_assumed_dropped > 0 {
        w.push(format!(
            "{} states without a torque inside a scheduled drop were replayed as answered-and-dropped; a state the run's controller never saw looks the same in the recording",
            r.states_assumed_dropped
        ));
    }
    if r.states_skipped > 0 {
        w.push(format!("{} states without a torque were replayed as never seen by the controller", r.states_skipped));
    }
    if w.is_empty() {
        w.push("the recording is whole and nothing was assumed: the controller is not deterministic".into());
    }
    w
}

/// The run's scenario with `--set KEY=VALUE` applied (a bad key or value names itself).
fn scenario_with(dir: &Path, set: &[String]) -> Result<Scenario, crate::exit::Failure> {
    let file = dir.join("scenario.resolved.toml");
    let text =
        std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display())).code(exit::CONFIG)?;
    let mut v: toml::Value = toml::from_str(&text).with_context(|| format!("{}", file.display())).code(exit::CONFIG)?;
    for kv in set {
        let (key, val) =
            kv.split_once('=').ok_or_else(|| anyhow!("--set `{kv}`: expected KEY=VALUE")).code(exit::CONFIG)?;
        let new: toml::Value = toml::from_str::<toml::Table>(&format!("v = {val}"))
            .map(|t| t["v"].clone())
            .or_else(|_| Ok::<_, toml::de::Error>(toml::Value::String(val.to_string())))
            .code(exit::CONFIG)?;
        let mut cur = &mut v;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, p) in parts.iter().enumerate() {
            let t = cur
                .as_table_mut()
                .ok_or_else(|| anyhow!("--set {key}: `{p}` is not inside a table"))
                .code(exit::CONFIG)?;
            if i + 1 == parts.len() {
                if !t.contains_key(*p) {
                    return Err(anyhow!("--set {key}: no key `{p}` in the run's scenario")).code(exit::CONFIG);
                }
                t.insert(p.to_string(), new.clone());
                break;
            }
            cur = t.get_mut(*p).ok_or_else(|| anyhow!("--set {key}: no table `{p}`")).code(exit::CONFIG)?;
        }
    }
    let text = toml::to_string(&v).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
    Scenario::from_toml(&text, "--set").code(exit::CONFIG)
}

pub fn run(a: Args) -> Outcome {
    crate::runfile::recover::ensure_report(&a.run_dir).code(exit::CONFIG)?;
    let scn = scenario_with(&a.run_dir, &a.set)?;
    let rep_path = a.run_dir.join("report.json");
    let rep = report_json(&rep_path)?;
    let recorded = rep["controller"]
        .as_str()
        .and_then(|s| parse_kind(s).ok())
        .ok_or_else(|| anyhow!("{}: no controller named", rep_path.display()))
        .code(exit::CONFIG)?;
    let kind = a.controller.unwrap_or(recorded);
    let traj = scn.trajectory.build();
    let mut ctrl = build_controller(&scn, kind);
    let mut faults = ControllerFaults::of(&scn.inject);
    let ticks = scn.ticks();
    let csv_path = a.run_dir.join("replay.csv");
    let file = std::fs::File::create(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))
        .code(exit::INTERNAL)?;
    let mut csv = std::io::BufWriter::new(file);
    let mut r = ReplayReport::new(&a, recorded, kind, &csv_path);
    // the plots' series: every compared tick up to PLOT_POINTS, then one in `stride` (bounded)
    let stride = ticks.div_ceil(crate::run::analyse::PLOT_POINTS).max(1);
    let mut rows: Vec<(f64, [f64; 4])> = Vec::new();
    let mut io: std::io::Result<()> =
        writeln!(csv, "k,t_s,tau_l_recorded_nm,tau_r_recorded_nm,tau_l_replayed_nm,tau_r_replayed_nm");
    // streamed: tick by tick in order, as the run's own join saw them
    let counts = crate::runfile::mcap::each_tick(&a.run_dir.join("run.mcap"), true, ticks, |j| {
        let Some(s) = j.state else {
            r.torques_without_state += u64::from(j.torque.is_some());
            return;
        };
        if s.seq >= ticks {
            return;
        }
        let recorded_tau = j.torque.map(|t| [t.tau_l_nm, t.tau_r_nm]);
        // the run's controller stepped on this state if it answered it or a drop swallowed it;
        // the fault schedule advances only on states the controller took, as it did
        let dropped = recorded_tau.is_none() && faults.would_drop(s.t_s);
        r.states_assumed_dropped += u64::from(dropped);
        let fx = (recorded_tau.is_some() || dropped).then(|| faults.effects(s.t_s));
        let Some(fx) = fx else {
            r.states_skipped += 1;
            return;
        };
        let m = Measurement {
            pos: Vector2::new(s.x_m, s.y_m),
            vel: Vector2::new(s.xdot_mps, s.ydot_mps),
            theta: s.theta_rad,
        };
        let out = ctrl.step(s.t_s, &m, &traj.eval(s.t_s));
        let mut w = out.wheel_torques_nm();
        if let Some(v) = fx.corrupt {
            w = [v, v];
        }
        let Some(rec) = recorded_tau else { return };
        r.compare(s.seq, rec, w);
        if s.seq.is_multiple_of(stride) {
            rows.push((s.t_s, [rec[0], rec[1], w[0], w[1]]));
        }
        if io.is_ok() {
            io = writeln!(csv, "{},{},{},{},{},{}", s.seq, s.t_s, rec[0], rec[1], w[0], w[1]);
        }
    })
    .code(exit::CONFIG)?;
    r.states = counts.states;
    if !a.no_plots && !rows.is_empty() {
        let title = format!(
            "{}{}",
            kind.name(),
            if a.set.is_empty() { String::new() } else { format!(" with {}", a.set.join(" ")) }
        );
        crate::output::plots::replay_plots(&a.run_dir, &rows, &title).code(exit::INTERNAL)?;
        r.plots = Some(a.run_dir.join("replay-torques.png").display().to_string());
    }
    r.torques_without_state += counts.torques_unjoined;
    if !r.identical {
        r.why = why(&r, &rep, a.set.is_empty());
        for w in &r.why {
            eprintln!("replay: differs from tick {}: {w}", r.first_divergent_tick.unwrap_or(0));
        }
    }
    io.and_then(|_| csv.flush()).with_context(|| format!("writing {}", csv_path.display())).code(exit::INTERNAL)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r).code(exit::INTERNAL)?);
    } else {
        print_text(&r, &a.set);
    }
    Ok(if r.identical { exit::OK } else { exit::REPLAY_DIFFERS })
}

fn report_json(rep_path: &std::path::Path) -> Result<serde_json::Value, crate::exit::Failure> {
    let text = std::fs::read_to_string(rep_path)
        .with_context(|| format!("reading {}", rep_path.display()))
        .code(exit::CONFIG)?;
    serde_json::from_str(&text).with_context(|| format!("{}", rep_path.display())).code(exit::CONFIG)
}

/// The replay's verdict for a person: what was compared and where it first differed.
fn print_text(r: &ReplayReport, set: &[String]) {
    println!(
        "replay of {} ({} recorded) through {}{}: {} ticks compared, {} identical{}",
        r.run_dir,
        r.recorded_controller.name(),
        r.replayed_controller.name(),
        if set.is_empty() { String::new() } else { format!(" with {}", set.join(" ")) },
        r.ticks_compared,
        r.identical_ticks,
        match r.first_divergent_tick {
            None => " (bit for bit)".to_string(),
            Some(k) => format!(
                "; first divergent tick {k}, max |Δτ| {:.3e} N·m at tick {}",
                r.max_abs_delta_nm,
                r.max_abs_delta_tick.unwrap_or(0)
            ),
        }
    );
    println!("per tick: {}", r.csv);
    if let Some(p) = &r.plots {
        println!("plots: {p}, replay-delta.png");
    }
}

impl ReplayReport {
    fn new(a: &Args, recorded: ControllerKind, kind: ControllerKind, csv_path: &std::path::Path) -> ReplayReport {
        ReplayReport {
            run_dir: a.run_dir.display().to_string(),
            recorded_controller: recorded,
            replayed_controller: kind,
            overrides: a.set.clone(),
            states: 0,
            ticks_compared: 0,
            identical_ticks: 0,
            identical: true,
            first_divergent_tick: None,
            max_abs_delta_nm: 0.0,
            max_abs_delta_tick: None,
            states_skipped: 0,
            states_assumed_dropped: 0,
            torques_without_state: 0,
            why: Vec::new(),
            csv: csv_path.display().to_string(),
            plots: None,
        }
    }

    /// One compared tick: the recorded torques against the replayed, bit for bit, and the
    /// largest difference.
    fn compare(&mut self, seq: u64, rec: [f64; 2], w: [f64; 2]) {
        self.ticks_compared += 1;
        let same = w[0].to_bits() == rec[0].to_bits() && w[1].to_bits() == rec[1].to_bits();
        if same {
            self.identical_ticks += 1;
        } else {
            self.identical = false;
            self.first_divergent_tick.get_or_insert(seq);
        }
        // over finite pairs (a corrupt NaN torque differs in bits, not in size)
        let d = (w[0] - rec[0]).abs().max((w[1] - rec[1]).abs());
        if d > self.max_abs_delta_nm {
            self.max_abs_delta_nm = d;
            self.max_abs_delta_tick = Some(seq);
        }
    }
}
