//! `supervisor simulate`: the control core in-process, one or all controllers, with a §9-style
//! table, JSON, and optionally the trace as CSV plus PNG plots.

use crate::exit::{self, Outcome, WithCode};
use crate::output::{table, ControlResult};
use anyhow::Context;
use common::control::ControllerKind;
use common::inject::Inject;
use common::scenario::Scenario;
use common::sim::{simulate, SimRun};
use common::trace::Sample;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Which controllers to run: one, or `all`.
#[derive(Debug, Clone, Copy)]
pub enum Selection {
    One(ControllerKind),
    All,
}

impl Selection {
    pub fn kinds(self) -> Vec<ControllerKind> {
        match self {
            Selection::One(k) => vec![k],
            Selection::All => ControllerKind::ALL.to_vec(),
        }
    }
}

pub fn parse_selection(s: &str) -> Result<Selection, String> {
    if s == "all" {
        Ok(Selection::All)
    } else {
        s.parse().map(Selection::One)
    }
}

pub fn parse_kind(s: &str) -> Result<ControllerKind, String> {
    s.parse()
}

/// `X,Y,THETA` in metres and radians.
pub fn parse_pose(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> =
        s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}`: {e}"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, th] if v.iter().all(|x| x.is_finite()) => Ok([*x, *y, *th]),
        _ => Err(format!("expected X,Y,THETA (three finite numbers), got `{s}`")),
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/u-shape.toml (with --injections-from: default the
    /// run's scenario.resolved.toml).
    #[arg(long, required_unless_present = "injections_from")]
    pub scenario: Option<PathBuf>,
    /// A run folder: add the live injections it applied (report.json `live_injections`), each at
    /// the tick it hit, so the run is reproduced.
    #[arg(long)]
    pub injections_from: Option<PathBuf>,
    /// fpp-nftsmc, smc, nftsmc, ft-nftsmc or all.
    #[arg(long, default_value = "fpp-nftsmc", value_parser = parse_selection)]
    pub controller: Selection,
    /// Initial pose X,Y,THETA of T [m, m, rad], overriding the scenario's `[initial] pose`.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub initial: Option<[f64; 3]>,
    /// Run length [s], overriding the scenario's `[sim] duration_s`.
    #[arg(long)]
    pub duration: Option<f64>,
    /// A scheduled disturbance, e.g. "at=5s kind=force px=20 for=0.5s" (repeatable); added to
    /// the scenario's [[inject]] entries.
    #[arg(long = "inject")]
    pub inject: Vec<String>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the trace (CSV) and plots (PNG) per controller to this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The live injections a run applied, each at the time of the tick it hit, in the order the
/// plant took them (its disturbance sums them in that order).
pub fn live_injections_of(dir: &Path) -> Result<Vec<Inject>, exit::Failure> {
    let p = dir.join("report.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display())).code(exit::CONFIG)?;
    #[derive(serde::Deserialize)]
    struct R {
        live_injections: Vec<crate::live::LiveInjection>,
    }
    let r: R = serde_json::from_str(&text)
        .with_context(|| format!("{}: no live_injections list (a run of an older version?)", p.display()))
        .code(exit::CONFIG)?;
    Ok(r.live_injections.into_iter().filter(|l| l.applied_tick.is_some()).filter_map(|l| l.spec).collect())
}

/// Loads a scenario and applies `--initial`, `--duration` and `--inject` overrides, validating
/// the result; the returned scenario is the resolved one (its `initial.pose` is the pose used).
pub fn load_scenario(
    path: &Path,
    initial: Option<[f64; 3]>,
    duration: Option<f64>,
    inject: &[String],
) -> Result<(Scenario, [f64; 3]), exit::Failure> {
    let mut scn = Scenario::load(path).code(exit::CONFIG)?;
    if let Some(d) = duration {
        scn.sim.duration_s = d;
    }
    for s in inject {
        let i = Inject::parse(s).map_err(|e| anyhow::anyhow!("--inject \"{s}\": {e}")).code(exit::CONFIG)?;
        scn.inject.push(i);
    }
    let pose = initial.unwrap_or(scn.initial.pose);
    scn.check_initial_pose("--initial", pose).code(exit::CONFIG)?;
    scn.initial.pose = pose;
    scn.validate(&path.display().to_string()).code(exit::CONFIG)?;
    Ok((scn, pose))
}

pub fn result_of(scn: &Scenario, run: &SimRun) -> ControlResult {
    ControlResult {
        controller: run.controller.name().to_string(),
        scenario: scn.name.clone(),
        initial: run.initial,
        metrics: run.metrics(),
        nonfinite_events: run.counters.nonfinite_events,
        final_state: run.final_state,
        trace_sha256: Some(run.trace_sha256()),
    }
}

pub fn run(a: Args) -> Outcome {
    let path = match (&a.scenario, &a.injections_from) {
        (Some(p), _) => p.clone(),
        (None, Some(dir)) => dir.join("scenario.resolved.toml"),
        (None, None) => return Err(anyhow::anyhow!("--scenario is required")).code(exit::CONFIG),
    };
    let (mut scn, pose) = load_scenario(&path, a.initial, a.duration, &a.inject)?;
    if let Some(dir) = &a.injections_from {
        scn.inject.extend(live_injections_of(dir)?);
        scn.validate(&path.display().to_string()).code(exit::CONFIG)?;
    }
    if let Some(f) = scn.inject.iter().find(|i| i.kind.is_fault()) {
        return Err(anyhow::anyhow!(
            "injection {:?} at {} s is a fault of the rig; simulate has no rig (use `supervisor run`)",
            f.kind,
            f.at_s
        ))
        .code(exit::CONFIG);
    }
    let kinds = a.controller.kinds();
    let runs: Vec<SimRun> = kinds.iter().map(|&k| simulate(&scn, k, pose)).collect();
    let results: Vec<ControlResult> = runs.iter().map(|r| result_of(&scn, r)).collect();
    if let Some(dir) = &a.out {
        write_outputs(dir, &scn, &runs).code(exit::INTERNAL)?;
    }
    let mut out = std::io::stdout().lock();
    if a.json {
        let text = if matches!(a.controller, Selection::All) {
            serde_json::to_string_pretty(&results)
        } else {
            serde_json::to_string_pretty(&results[0])
        }
        .code(exit::INTERNAL)?;
        writeln!(out, "{text}").code(exit::INTERNAL)?;
    } else {
        write!(out, "{}", table(&results)).code(exit::INTERNAL)?;
        if let Some(dir) = &a.out {
            writeln!(out, "trace and plots written to {}", dir.display()).code(exit::INTERNAL)?;
        }
    }
    Ok(exit::OK)
}

/// The CSV columns of a trace (the control-core issue's list).
pub const CSV_HEADER: &str = "t,x_d,y_d,X,Y,theta,u,r,e_X,e_Y,tau_L,tau_R,tau_u,tau_r,sigma_X,sigma_Y,P";

pub fn write_csv(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "{CSV_HEADER}")?;
    for s in samples {
        csv_row(&mut w, s)?;
    }
    w.flush()?;
    Ok(())
}

/// One row of a trace CSV.
pub fn csv_row(w: &mut impl Write, s: &Sample) -> std::io::Result<()> {
    {
        let e = s.error_m();
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t_s,
            s.xd_m[0],
            s.xd_m[1],
            s.z[0],
            s.z[1],
            s.z[2],
            s.z[3],
            s.z[4],
            e[0],
            e[1],
            s.tau_wheel_nm[0],
            s.tau_wheel_nm[1],
            s.tau_body_nm[0],
            s.tau_body_nm[1],
            s.sigma[0],
            s.sigma[1],
            s.p_m
        )
    }
}

fn write_outputs(dir: &Path, scn: &Scenario, runs: &[SimRun]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for r in runs {
        let name = r.controller.name();
        write_csv(&dir.join(format!("trace-{name}.csv")), &r.samples)?;
        crate::plots::controller_plots(dir, name, &r.samples)?;
    }
    if runs.len() > 1 {
        let named: Vec<(&str, &[Sample])> = runs.iter().map(|r| (r.controller.name(), r.samples.as_slice())).collect();
        crate::plots::overlay_plots(dir, &scn.name, &named)?;
    }
    Ok(())
}
