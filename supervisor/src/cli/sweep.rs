//! `supervisor sweep`: tests the fixed-time claim — a settling time bounded whatever the initial
//! state — by running N seeded initial poses per controller, in parallel, and reporting the
//! distribution of settling times, funnel exits and the worst pose found.

use crate::exit::{self, Outcome, WithCode};
use crate::scenario::{parse_selection, Selection};
use anyhow::Context;
use common::control::ControllerKind;
use common::inject::WithInjections;
use common::scenario::Scenario;
use common::sim::simulate_metrics;
use common::tabulate::Table;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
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
    /// Run only shard I of N (poses with index ≡ I mod N) and print its per-pose results as
    /// JSON, for `sweep-merge` (split a sweep across machines with any batch runner).
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<Shard>,
    #[arg(long)]
    pub json: bool,
}

pub use crate::shard::{parse_shard, Shard};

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

/// One controller on one pose: settling times and clamp events.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRun {
    pub settling_time_s_10mm: Option<f64>,
    pub settling_time_s_2mm: Option<f64>,
    pub clamp_events: u64,
}

/// One pose of the sweep: outside the PPF domain (not simulated), or one run per controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseResult {
    pub index: usize,
    pub pose: [f64; 3],
    pub outside_ppf_domain: bool,
    /// In the order of `controllers`.
    pub runs: Vec<PoseRun>,
}

/// What a sweep (or one shard of it) computed, pose by pose.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardResults {
    pub format: String,
    pub scenario: String,
    /// The scenario file's resolved contents, so shards of different scenarios never merge.
    pub scenario_sha256: String,
    pub seed: u64,
    pub samples: usize,
    pub pose_box: PoseBox,
    pub controllers: Vec<ControllerKind>,
    pub shard: Shard,
    pub poses: Vec<PoseResult>,
}

pub const SHARD_FORMAT: &str = "wmr-sweep-shard/1";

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

/// The scenario as the sweep runs it (duration override applied) and its fingerprint.
fn resolve(a: &Args) -> Result<(Scenario, String), crate::exit::Failure> {
    let mut scn = Scenario::load(&a.scenario).code(exit::CONFIG)?;
    if let Some(d) = a.duration {
        scn.sim.duration_s = d;
        scn.validate("--duration").code(exit::CONFIG)?;
    }
    let text = scn.to_toml().map_err(|e| anyhow::anyhow!("serialising the scenario: {e}")).code(exit::INTERNAL)?;
    let sha: String = Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect();
    Ok((scn, sha))
}

pub fn run(a: Args) -> Outcome {
    let (scn, sha) = resolve(&a)?;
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
    let shard = a.shard.unwrap_or(Shard { index: 0, count: 1 });
    let results = sweep_shard(&scn, &sha, a.samples, pose_box, a.seed, &a.controller.kinds(), shard);
    if a.shard.is_some() {
        println!("{}", serde_json::to_string(&results).code(exit::INTERNAL)?);
        return Ok(exit::OK);
    }
    let report = table(&[results]).map_err(|e| anyhow::anyhow!("sweep: {e}")).code(exit::INTERNAL)?;
    print_report(&report, a.json)
}

fn print_report(report: &SweepReport, json: bool) -> Outcome {
    if json {
        println!("{}", serde_json::to_string_pretty(report).code(exit::INTERNAL)?);
    } else {
        print!("{}", text(report));
    }
    Ok(exit::OK)
}

/// The poses of a sweep: the same list for every shard.
fn poses(n: usize, b: PoseBox, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = SplitMix(seed);
    (0..n).map(|_| [rng.uniform(b.x_m), rng.uniform(b.y_m), rng.uniform(b.theta_rad)]).collect()
}

/// Simulates this shard's poses with every controller, in parallel over (pose, controller).
/// The disturbance is tabulated once: every simulation asks it the same questions.
pub fn sweep_shard(
    scn: &Scenario,
    scenario_sha256: &str,
    n: usize,
    b: PoseBox,
    seed: u64,
    kinds: &[ControllerKind],
    shard: Shard,
) -> ShardResults {
    let p0 = scn.controller.fpp_nftsmc.p0_m;
    let mine: Vec<(usize, [f64; 3])> =
        poses(n, b, seed).into_iter().enumerate().filter(|(i, _)| i % shard.count == shard.index).collect();
    let injections = scn.physical_injections();
    let dist = WithInjections { base: &scn.disturbance, injections: &injections };
    let tab = Table::record(scn, &dist);
    let jobs: Vec<(usize, ControllerKind)> = mine
        .iter()
        .enumerate()
        .filter(|(_, (_, p))| scn.initial_error(*p) < p0)
        .flat_map(|(j, _)| kinds.iter().map(move |&k| (j, k)))
        .collect();
    let runs: Vec<PoseRun> = jobs
        .par_iter()
        .map(|&(j, k)| {
            let (m, _) = simulate_metrics(scn, k, mine[j].1, &tab, &dist, &injections);
            PoseRun {
                settling_time_s_10mm: m.settling_time_s_10mm,
                settling_time_s_2mm: m.settling_time_s_2mm,
                clamp_events: m.clamp_events,
            }
        })
        .collect();
    let mut runs = runs.into_iter();
    let poses = mine
        .iter()
        .map(|&(index, pose)| {
            let outside = scn.initial_error(pose) >= p0;
            let runs = if outside { Vec::new() } else { runs.by_ref().take(kinds.len()).collect() };
            PoseResult { index, pose, outside_ppf_domain: outside, runs }
        })
        .collect();
    ShardResults {
        format: SHARD_FORMAT.to_string(),
        scenario: scn.name.clone(),
        scenario_sha256: scenario_sha256.to_string(),
        seed,
        samples: n,
        pose_box: b,
        controllers: kinds.to_vec(),
        shard,
        poses,
    }
}

/// The sweep table of a complete set of shards (one shard 0/1 for a single run). Shards must
/// be of the same sweep and cover every shard index once.
pub fn table(shards: &[ShardResults]) -> Result<SweepReport, String> {
    let first = shards.first().ok_or("no shard")?;
    let count = first.shard.count;
    let mut seen = vec![false; count];
    for s in shards {
        let same = s.format == SHARD_FORMAT
            && s.scenario_sha256 == first.scenario_sha256
            && s.seed == first.seed
            && s.samples == first.samples
            && s.controllers == first.controllers
            && s.shard.count == count
            && format!("{:?}", s.pose_box) == format!("{:?}", first.pose_box);
        if !same {
            return Err(format!(
                "shard {}/{} is not of the same sweep as shard {}/{} (format, scenario, seed, samples, box, controllers and N must match)",
                s.shard.index, s.shard.count, first.shard.index, count
            ));
        }
        match seen.get_mut(s.shard.index) {
            Some(v) if !*v => *v = true,
            Some(_) => return Err(format!("shard {}/{count} given twice", s.shard.index)),
            None => return Err(format!("shard {}/{} out of range", s.shard.index, s.shard.count)),
        }
    }
    if let Some(missing) = seen.iter().position(|v| !v) {
        return Err(format!("shard {missing}/{count} is missing"));
    }
    let mut all: Vec<&PoseResult> = shards.iter().flat_map(|s| s.poses.iter()).collect();
    all.sort_by_key(|p| p.index);
    let ok_indices = all.len() == first.samples && all.iter().enumerate().all(|(i, p)| p.index == i);
    let ok_runs = all.iter().all(|p| p.outside_ppf_domain || p.runs.len() == first.controllers.len());
    if !ok_indices || !ok_runs {
        return Err(format!(
            "the shards do not hold poses 0..{} exactly once, each with one run per controller",
            first.samples
        ));
    }
    let inside: Vec<&PoseResult> = all.iter().copied().filter(|p| !p.outside_ppf_domain).collect();
    let controllers = first
        .controllers
        .iter()
        .enumerate()
        .map(|(c, &k)| {
            let runs: Vec<([f64; 3], PoseRun)> = inside.iter().map(|p| (p.pose, p.runs[c])).collect();
            let key = |r: &PoseRun| r.settling_time_s_2mm.unwrap_or(f64::INFINITY);
            let worst = runs.iter().max_by(|a, b| key(&a.1).total_cmp(&key(&b.1)));
            ControllerSweep {
                controller: k,
                settling_time_s_10mm: distribution(runs.iter().map(|r| r.1.settling_time_s_10mm).collect()),
                settling_time_s_2mm: distribution(runs.iter().map(|r| r.1.settling_time_s_2mm).collect()),
                runs_with_funnel_exit: runs.iter().filter(|r| r.1.clamp_events > 0).count(),
                worst_pose: worst.map(|w| w.0),
                worst_settling_time_s_2mm: worst.and_then(|w| w.1.settling_time_s_2mm),
            }
        })
        .collect();
    Ok(SweepReport {
        scenario: first.scenario.clone(),
        seed: first.seed,
        samples: first.samples,
        pose_box: first.pose_box,
        inside_ppf_domain: inside.len(),
        outside_ppf_domain: all.iter().filter(|p| p.outside_ppf_domain).map(|p| p.pose).collect(),
        controllers,
    })
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The shards' JSON files (the output of `sweep --shard I/N`), all N of them.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// `supervisor sweep-merge SHARD.json...`: the table a single run gives.
pub fn merge(a: MergeArgs) -> Outcome {
    let mut shards = Vec::new();
    for p in &a.shards {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display())).code(exit::CONFIG)?;
        let s: ShardResults = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a sweep shard ({SHARD_FORMAT} JSON)", p.display()))
            .code(exit::CONFIG)?;
        shards.push(s);
    }
    let report = table(&shards).map_err(|e| anyhow::anyhow!("sweep-merge: {e}")).code(exit::CONFIG)?;
    print_report(&report, a.json)
}

fn text(r: &SweepReport) -> String {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |t| format!("{t:.3}"));
    let mut s = format!(
        "sweep of {} over x=[{}, {}] y=[{}, {}] theta=[{:.3}, {:.3}], seed {}: {} poses, {} inside the PPF domain, {} outside (not simulated)\n",
        r.scenario,
        r.pose_box.x_m.0,
        r.pose_box.x_m.1,
        r.pose_box.y_m.0,
        r.pose_box.y_m.1,
        r.pose_box.theta_rad.0,
        r.pose_box.theta_rad.1,
        r.seed,
        r.samples,
        r.inside_ppf_domain,
        r.outside_ppf_domain.len()
    );
    s += &format!(
        "{:<11} {:>31} {:>31} {:>7} {}\n",
        "ctrl",
        "t_s 10mm min/med/p95/max",
        "t_s 2mm min/med/p95/max",
        "exits",
        "never(2mm)  worst pose [X_m, Y_m, theta_rad]"
    );
    for c in &r.controllers {
        let d = |d: &Distribution| format!("{}/{}/{}/{}", f(d.min), f(d.median), f(d.p95), f(d.max));
        let worst = c.worst_pose.map_or("-".to_string(), |p| format!("[{:.3}, {:.3}, {:.3}]", p[0], p[1], p[2]));
        s += &format!(
            "{:<11} {:>31} {:>31} {:>7} {:>5}  {} ({} s)\n",
            c.controller.name(),
            d(&c.settling_time_s_10mm),
            d(&c.settling_time_s_2mm),
            c.runs_with_funnel_exit,
            c.settling_time_s_2mm.never_settled,
            worst,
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
    fn shard_parsing() {
        assert_eq!(parse_shard("1/4"), Ok(Shard { index: 1, count: 4 }));
        assert!(parse_shard("4/4").is_err());
        assert!(parse_shard("0/0").is_err());
        assert!(parse_shard("1").is_err());
    }

    #[test]
    fn distribution_quantiles() {
        let d = distribution(vec![Some(3.0), None, Some(1.0), Some(2.0)]);
        assert_eq!((d.min, d.median, d.max, d.never_settled), (Some(1.0), Some(2.0), Some(3.0), 1));
    }
}
