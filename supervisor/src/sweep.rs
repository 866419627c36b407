//! `supervisor sweep`: tests the fixed-time claim — a settling time bounded whatever the initial
//! state — by running N seeded initial poses per controller, in parallel, and reporting the
//! distribution of settling times, funnel exits and the worst pose found.

use crate::exit::{self, Outcome, WithCode};
use crate::simulate::{parse_selection, Selection};
use common::control::ControllerKind;
use common::scenario::Scenario;
use common::sim::simulate;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, Serialize)]
pub struct PoseBox {
    pub x_m: (f64, f64),
    pub y_m: (f64, f64),
    pub theta_rad: (f64, f64),
}

/// `x=A..B,y=C..D,theta=E..F`; any axis may be left out and keeps its default.
pub fn parse_box(s: &str, mut b: PoseBox) -> Result<PoseBox, String> {
    for part in s.split(',').filter(|p| !p.trim().is_empty()) {
        let (k, v) = part.split_once('=').ok_or_else(|| format!("`{part}`: expected key=A..B"))?;
        let (a, z) = v.split_once("..").ok_or_else(|| format!("`{part}`: expected A..B"))?;
        let a: f64 = a.trim().parse().map_err(|e| format!("`{part}`: {e}"))?;
        let z: f64 = z.trim().parse().map_err(|e| format!("`{part}`: {e}"))?;
        if !(a.is_finite() && z.is_finite() && a <= z) {
            return Err(format!("`{part}`: need finite A <= B"));
        }
        match k.trim() {
            "x" => b.x_m = (a, z),
            "y" => b.y_m = (a, z),
            "theta" => b.theta_rad = (a, z),
            other => return Err(format!("unknown axis `{other}`: expected x, y or theta")),
        }
    }
    Ok(b)
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub scenario: PathBuf,
    /// Number of initial poses.
    #[arg(long, default_value_t = 64)]
    pub samples: usize,
    /// Pose box `x=A..B,y=C..D,theta=E..F` [m, m, rad]; default: the scenario's start ± 0.45 m, θ ∈ [−π, π].
    #[arg(long = "box")]
    pub pose_box: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// fpp-nftsmc, smc, nftsmc, ft-nftsmc or all.
    #[arg(long, default_value = "all", value_parser = parse_selection)]
    pub controller: Selection,
    /// Run length [s] of each simulation, overriding the scenario's.
    #[arg(long)]
    pub duration: Option<f64>,
    #[arg(long)]
    pub json: bool,
}

/// SplitMix64: small, seedable, reproducible across platforms.
struct SplitMix(u64);
impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, r: (f64, f64)) -> f64 {
        r.0 + (r.1 - r.0) * self.next_f64()
    }
}

/// One simulated pose: (pose, t_s 10 mm, t_s 2 mm, clamp events).
type PoseRun = ([f64; 3], Option<f64>, Option<f64>, u64);

#[derive(Debug, Clone, Serialize)]
pub struct Distribution {
    pub min: Option<f64>,
    pub median: Option<f64>,
    pub p95: Option<f64>,
    pub max: Option<f64>,
    pub never_settled: usize,
}

fn distribution(mut v: Vec<Option<f64>>) -> Distribution {
    let never = v.iter().filter(|x| x.is_none()).count();
    let mut t: Vec<f64> = v.drain(..).flatten().collect();
    t.sort_by(f64::total_cmp);
    let q = |p: f64| (!t.is_empty()).then(|| t[((t.len() - 1) as f64 * p).round() as usize]);
    Distribution { min: t.first().copied(), median: q(0.5), p95: q(0.95), max: t.last().copied(), never_settled: never }
}

#[derive(Debug, Clone, Serialize)]
pub struct ControllerSweep {
    pub controller: ControllerKind,
    pub settling_time_s_10mm: Distribution,
    pub settling_time_s_2mm: Distribution,
    /// Runs in which the error left the funnel at least once (a clamp event).
    pub runs_with_funnel_exit: usize,
    /// The pose with the longest 2 mm settling time (a never-settling pose counts as worst).
    pub worst_pose: Option<[f64; 3]>,
    pub worst_settling_time_s_2mm: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepReport {
    pub scenario: String,
    pub seed: u64,
    pub samples: usize,
    pub pose_box: PoseBox,
    /// Poses simulated (initial error < p₀).
    pub inside_ppf_domain: usize,
    /// Poses whose initial error is ≥ p₀: outside the PPF's domain, not simulated.
    pub outside_ppf_domain: Vec<[f64; 3]>,
    pub controllers: Vec<ControllerSweep>,
}

pub fn run(a: Args) -> Outcome {
    let mut scn = Scenario::load(&a.scenario).code(exit::CONFIG)?;
    if let Some(d) = a.duration {
        scn.sim.duration_s = d;
        scn.validate("--duration").code(exit::CONFIG)?;
    }
    let start = scn.trajectory.start_m;
    let default_box = PoseBox {
        x_m: (start[0] - 0.45, start[0] + 0.45),
        y_m: (start[1] - 0.45, start[1] + 0.45),
        theta_rad: (-std::f64::consts::PI, std::f64::consts::PI),
    };
    let pose_box = match &a.pose_box {
        Some(s) => parse_box(s, default_box).map_err(|e| anyhow::anyhow!("--box: {e}")).code(exit::CONFIG)?,
        None => default_box,
    };
    let report = sweep(&scn, a.samples, pose_box, a.seed, &a.controller.kinds());
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report).code(exit::INTERNAL)?);
    } else {
        print!("{}", text(&report));
    }
    Ok(exit::OK)
}

pub fn sweep(scn: &Scenario, n: usize, b: PoseBox, seed: u64, kinds: &[ControllerKind]) -> SweepReport {
    let mut rng = SplitMix(seed);
    let poses: Vec<[f64; 3]> =
        (0..n).map(|_| [rng.uniform(b.x_m), rng.uniform(b.y_m), rng.uniform(b.theta_rad)]).collect();
    let p0 = scn.controller.fpp_nftsmc.p0_m;
    let (inside, outside): (Vec<[f64; 3]>, Vec<[f64; 3]>) = poses.into_iter().partition(|p| scn.initial_error(*p) < p0);
    let controllers = kinds
        .iter()
        .map(|&k| {
            let runs: Vec<PoseRun> = inside
                .par_iter()
                .map(|&p| {
                    let r = simulate(scn, k, p);
                    let m = r.metrics(scn);
                    (p, m.settling_time_s_10mm, m.settling_time_s_2mm, m.clamp_events)
                })
                .collect();
            let worst =
                runs.iter().max_by(|a, b| a.2.unwrap_or(f64::INFINITY).total_cmp(&b.2.unwrap_or(f64::INFINITY)));
            ControllerSweep {
                controller: k,
                settling_time_s_10mm: distribution(runs.iter().map(|r| r.1).collect()),
                settling_time_s_2mm: distribution(runs.iter().map(|r| r.2).collect()),
                runs_with_funnel_exit: runs.iter().filter(|r| r.3 > 0).count(),
                worst_pose: worst.map(|w| w.0),
                worst_settling_time_s_2mm: worst.and_then(|w| w.2),
            }
        })
        .collect();
    SweepReport {
        scenario: scn.name.clone(),
        seed,
        samples: n,
        pose_box: b,
        inside_ppf_domain: inside.len(),
        outside_ppf_domain: outside,
        controllers,
    }
}

fn text(r: &SweepReport) -> String {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |t| format!("{t:.3}"));
    let mut s = format!(
        "sweep of {} over x={:?} y={:?} theta={:?}, seed {}: {} poses, {} inside the PPF domain, {} outside (not simulated)\n",
        r.scenario,
        r.pose_box.x_m,
        r.pose_box.y_m,
        r.pose_box.theta_rad,
        r.seed,
        r.samples,
        r.samples - r.outside_ppf_domain.len(),
        r.outside_ppf_domain.len()
    );
    s += &format!(
        "{:<11} {:>31} {:>31} {:>7} {}\n",
        "ctrl", "t_s 10mm min/med/p95/max", "t_s 2mm min/med/p95/max", "exits", "never(2mm)  worst pose"
    );
    for c in &r.controllers {
        let d = |d: &super::sweep::Distribution| format!("{}/{}/{}/{}", f(d.min), f(d.median), f(d.p95), f(d.max));
        s += &format!(
            "{:<11} {:>31} {:>31} {:>7} {:>5}  {:?} ({} s)\n",
            c.controller.name(),
            d(&c.settling_time_s_10mm),
            d(&c.settling_time_s_2mm),
            c.runs_with_funnel_exit,
            c.settling_time_s_2mm.never_settled,
            c.worst_pose.map(|p| [(p[0] * 1e3).round() / 1e3, (p[1] * 1e3).round() / 1e3, (p[2] * 1e3).round() / 1e3]),
            f(c.worst_settling_time_s_2mm)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_parsing() {
        let d = PoseBox { x_m: (0.0, 1.0), y_m: (0.0, 1.0), theta_rad: (0.0, 0.0) };
        let b = parse_box("x=1..2,theta=-1..1", d).unwrap();
        assert_eq!(b.x_m, (1.0, 2.0));
        assert_eq!(b.y_m, (0.0, 1.0));
        assert_eq!(b.theta_rad, (-1.0, 1.0));
        assert!(parse_box("z=1..2", d).unwrap_err().contains("z"));
        assert!(parse_box("x=2..1", d).is_err());
    }

    #[test]
    fn distribution_quantiles() {
        let d = distribution(vec![Some(3.0), None, Some(1.0), Some(2.0)]);
        assert_eq!((d.min, d.median, d.max, d.never_settled), (Some(1.0), Some(2.0), Some(3.0), 1));
    }
}
