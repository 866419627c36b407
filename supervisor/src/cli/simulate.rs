//! `supervisor simulate`: the control core in-process, one or all controllers, with a §9-style
//! table, JSON, and optionally the trace as CSV plus PNG plots.

use crate::exit::{self, Outcome, WithCode};
use crate::output::results::{result_of, write_csv};
use crate::output::results::{table, ControlResult};
use crate::runfile::folder::live_injections_of;
use crate::scenario::{load_scenario, parse_pose, parse_selection, Selection};
use anyhow::Context;
use common::scenario::Scenario;
use common::sim::{simulate, SimRun};
use common::trace::Sample;
use std::io::Write;
use std::path::{Path, PathBuf};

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

fn write_outputs(dir: &Path, scn: &Scenario, runs: &[SimRun]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for r in runs {
        let name = r.controller.name();
        write_csv(&dir.join(format!("trace-{name}.csv")), &r.samples)?;
        crate::output::plots::controller_plots(dir, name, &r.samples)?;
    }
    if runs.len() > 1 {
        let named: Vec<(&str, &[Sample])> = runs.iter().map(|r| (r.controller.name(), r.samples.as_slice())).collect();
        crate::output::plots::overlay_plots(dir, &scn.name, &named)?;
    }
    Ok(())
}
