//! A run folder read back: its scenario and report ([`shape_of`]), its analysis rebuilt from the
//! recording ([`rebuild`]), its CSV files, and the live injections it applied.

use crate::exit::{self, WithCode};
use crate::run::analyse::Analysis;
use crate::run::ticks::TickTiming;
use crate::runfile::mcap::{each_tick, ReadCounts};
use anyhow::{anyhow, Context, Result};
use common::inject::Inject;
use common::scenario::Scenario;
use common::trace::Sample;
use std::path::Path;

/// What a run folder says about how its ticks are to be read.
pub struct RunShape {
    pub scn: Scenario,
    pub lockstep: bool,
    pub h_ns: u64,
    pub warmup: u64,
    pub report: serde_json::Value,
}

/// The scenario and report of a run folder (a missing or bad file names itself).
pub fn shape_of(dir: &Path) -> Result<RunShape> {
    let file = dir.join("scenario.resolved.toml");
    let text = std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
    let scn = Scenario::from_toml(&text, &file.display().to_string())?;
    let rp = dir.join("report.json");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rp).with_context(|| format!("reading {}", rp.display()))?)
            .with_context(|| format!("parsing {}", rp.display()))?;
    let lockstep = match report["timing"]["mode"].as_str() {
        Some("lockstep") => true,
        Some("real-time") => false,
        _ => return Err(anyhow!("{}: timing.mode is not \"lockstep\" or \"real-time\"", rp.display())),
    };
    let h_ns = (scn.sim.step_s * 1e9).round() as u64;
    let warmup = ((scn.rig.warmup_s * 1e9) / h_ns as f64).round() as u64;
    Ok(RunShape { scn, lockstep, h_ns, warmup, report })
}

/// The run's analysis as the recording gives it.
pub fn rebuild(dir: &Path) -> Result<(Analysis, ReadCounts)> {
    let sh = shape_of(dir)?;
    let mut an = Analysis::new(&sh.scn, sh.lockstep, sh.h_ns, sh.warmup);
    let counts = each_tick(&crate::output::mcap::path_in(dir), false, sh.scn.ticks(), |j| an.tick(j))?;
    an.finish();
    Ok((an, counts))
}

fn read_csv(path: &Path) -> Result<Vec<Vec<String>>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(text.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect())
}

fn f(v: &str) -> f64 {
    v.parse().unwrap_or(f64::NAN)
}

fn opt_ns(v: &str) -> Option<u64> {
    v.parse::<f64>().ok().map(|us| (us * 1000.0).round() as u64)
}

pub fn load_trace(path: &Path) -> Result<Vec<Sample>> {
    read_csv(path)?
        .iter()
        .map(|r| {
            if r.len() != 17 {
                return Err(anyhow!("{}: expected 17 columns, got {}", path.display(), r.len()));
            }
            Ok(Sample {
                t_s: f(&r[0]),
                xd_m: [f(&r[1]), f(&r[2])],
                z: [f(&r[3]), f(&r[4]), f(&r[5]), f(&r[6]), f(&r[7])],
                tau_wheel_nm: [f(&r[10]), f(&r[11])],
                tau_body_nm: [f(&r[12]), f(&r[13])],
                sigma: [f(&r[14]), f(&r[15])],
                p_m: f(&r[16]),
            })
        })
        .collect()
}

pub fn load_timing(path: &Path) -> Result<Vec<TickTiming>> {
    read_csv(path)?
        .iter()
        .map(|r| {
            if r.len() != 9 {
                return Err(anyhow!("{}: expected 9 columns, got {}", path.display(), r.len()));
            }
            Ok(TickTiming {
                k: r[0].parse().unwrap_or(0),
                t_s: f(&r[1]),
                lateness_ns: opt_ns(&r[2]),
                loop_ns: opt_ns(&r[3]),
                compute_ns: opt_ns(&r[4]),
                step_ns: opt_ns(&r[5]),
                missed: r[6] == "1",
                rejected: r[7] == "1",
                safe_stop: r[8] == "1",
                ..Default::default()
            })
        })
        .collect()
}

/// The live injections a run applied, each at the time of the tick it hit, in the order the
/// plant took them (its disturbance sums them in that order).
pub fn live_injections_of(dir: &Path) -> Result<Vec<Inject>, exit::Failure> {
    let p = dir.join("report.json");
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display())).code(exit::CONFIG)?;
    #[derive(serde::Deserialize)]
    struct R {
        live_injections: Vec<crate::run::live::LiveInjection>,
    }
    let r: R = serde_json::from_str(&text)
        .with_context(|| format!("{}: no live_injections list (a run of an older version?)", p.display()))
        .code(exit::CONFIG)?;
    Ok(r.live_injections.into_iter().filter(|l| l.applied_tick.is_some()).filter_map(|l| l.spec).collect())
}
