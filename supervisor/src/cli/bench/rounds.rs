//! The rounds of `bench`: what each round runs (the floor loop and the rig, cyclictest and the
//! ping-pong, the lockstep pair, each `--rates` rate), what the rounds sum up, and the report
//! made of the sums. Every side of a round runs in the same machine weather as the others.

use super::floor::{cyclictest, hist, run_floor};
use super::pingpong::Placement;
use super::{machine, Ratios, RigSide, Side};
use super::{pct, rig_args, rig_hists, share_above, Args, BenchReport, FloorPlacement, Lockstep, PingPong};
use super::{RateAcc, RateResult};
use crate::exit::{self, Failure, WithCode};
use anyhow::{anyhow, Context};
use common::scenario::{RtConfig, Scenario};
use hdrhistogram::Histogram;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// What every ping-pong of a bench shares: this executable, the folder, the rounds (and the
/// warm-up) per ping-pong, the real-time profile.
#[derive(Clone, Copy)]
pub struct PairPlan<'a> {
    pub exe: &'a std::path::Path,
    pub dir: &'a std::path::Path,
    pub ticks: u64,
    pub warmup: u64,
    pub rt_on: bool,
    pub cfg: &'a RtConfig,
}

/// What every round shares: the scenario's timing, the folder, this executable.
pub struct Plan {
    pub scn: Scenario,
    pub out: PathBuf,
    exe: PathBuf,
    h_ns: u64,
    d_ns: u64,
    per_round_s: f64,
    ticks: u64,
    warmup: u64,
    cfg: RtConfig,
}

/// What the rounds add up.
pub struct Acc {
    pub floor_h: Histogram<u64>,
    pub rig_late: Histogram<u64>,
    pub rig_loop: Histogram<u64>,
    pub cyc_h: Option<Histogram<u64>>,
    pp_h: Histogram<u64>,
    compare: Option<super::compare::Compare>,
    rate_acc: Vec<RateAcc>,
    cyc_note: String,
    cycles: u64,
    misses: u64,
    /// Back-to-back ping-pong rounds and their wall time [ns]: as the profile places the two
    /// sides, and (that CPU,) both on one CPU ([`Plan::one_cpu`]); the rig's lockstep ticks and theirs.
    floor_placed: Option<(u64, u64)>,
    floor_one_cpu: Option<(usize, u64, u64)>,
    rig_ticks: (u64, u64),
    pub intervals: Vec<(&'static str, u32, Histogram<u64>)>,
}

fn add(into: &mut Histogram<u64>, h: &Histogram<u64>) -> Result<(), Failure> {
    into.add(h).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)
}

impl Plan {
    pub fn new(a: &Args) -> Result<Plan, Failure> {
        let scn = Scenario::load(&a.scenario).code(exit::CONFIG)?;
        if !(a.seconds > 0.0 && a.rounds >= 1) {
            return Err(anyhow!("--seconds must be > 0 and --rounds >= 1")).code(exit::CONFIG);
        }
        if a.rates.contains(&0) || a.rates.iter().any(|&hz| hz > 1_000_000) {
            return Err(anyhow!("--rates: each rate must be 1..=1000000 Hz")).code(exit::CONFIG);
        }
        let out =
            a.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("bench-{}", crate::run::utc_stamp())));
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display())).code(exit::INTERNAL)?;
        let h_ns = (scn.sim.step_s * 1e9).round() as u64;
        let per_round_s = a.seconds / f64::from(a.rounds);
        Ok(Plan {
            exe: std::env::current_exe().context("locating the supervisor").code(exit::INTERNAL)?,
            out,
            h_ns,
            d_ns: scn.deadline_ns(),
            per_round_s,
            ticks: (per_round_s * 1e9 / h_ns as f64).round() as u64,
            warmup: ((scn.rig.warmup_s * 1e9) / h_ns as f64).round() as u64,
            cfg: scn.rig.rt,
            scn,
        })
    }

    fn loop_cpu(&self, a: &Args) -> Option<usize> {
        if a.rt {
            self.cfg.plant_cpu
        } else {
            None
        }
    }

    /// `--load`: one burner on the core the loops are not pinned to (or CPU 0), for the whole
    /// bench.
    pub fn burner(&self, a: &Args) -> Result<Option<crate::run::ChildProc>, Failure> {
        if !a.load {
            return Ok(None);
        }
        let other = match self.loop_cpu(a) {
            Some(1) | None => 0,
            Some(_) => 1,
        };
        let rounds = f64::from(a.rounds);
        let total = 3.0 * a.seconds
            + 40.0 * rounds
            + a.rates.len() as f64 * (2.0 * a.rate_seconds.unwrap_or(a.seconds) + 10.0 * rounds);
        let child = Command::new(&self.exe)
            .args(["burn", "--cpu", &other.to_string(), "--seconds", &total.to_string()])
            .stdout(Stdio::null())
            .spawn()
            .context("starting the CPU burner")
            .code(exit::INTERNAL)?;
        Ok(Some(crate::run::ChildProc { name: "burn", child, exit: None }))
    }

    /// The arguments of every rig run of the bench, then `extra`.
    fn rig_run_args(&self, a: &Args, extra: &[String]) -> Vec<String> {
        let mut v = vec![
            "--scenario".to_string(),
            a.scenario.display().to_string(),
            "--miss-policy".into(),
            "warn".into(),
            // a measurement, not a pass/fail: no safe-stop, whatever the machine does
            "--plant-watchdog-ticks".into(),
            "1000000000".into(),
            "--no-plots".into(),
        ];
        if a.rt {
            v.push("--rt".into());
        }
        if let Some(c) = &a.controller {
            v.push("--controller".into());
            v.push(c.clone());
        }
        v.extend_from_slice(extra);
        v
    }

    /// (a) the floor, as its own process; (b) the rig for as long plus its warm-up (and the
    /// other controller's, in turn first).
    pub fn floor_and_rig(&self, a: &Args, r: u32, acc: &mut Acc) -> Result<(), Failure> {
        let h = run_floor(
            &self.exe,
            &self.out,
            &r.to_string(),
            self.ticks,
            self.h_ns,
            self.warmup,
            a.rt,
            self.cfg.plant_priority,
            self.loop_cpu(a),
        )
        .code(exit::INTERNAL)?;
        add(&mut acc.floor_h, &h)?;
        acc.intervals.push(("floor_lateness", r, h));
        let dur = self.per_round_s + self.scn.rig.warmup_s;
        let sides: &[bool] = match (&acc.compare, r % 2) {
            (None, _) => &[false],
            (Some(_), 0) => &[false, true],
            (Some(_), _) => &[true, false],
        };
        for &other in sides {
            let folder = self.out.join(format!("rig-{}round-{r}", if other { "other-" } else { "" }));
            let mut extra = vec!["--duration".into(), dur.to_string(), "--out".into(), folder.display().to_string()];
            if let (true, Some(c)) = (other, &acc.compare) {
                extra.extend(["--controller-bin".into(), c.bin.display().to_string()]);
            }
            let (_, an, _) = crate::run::execute(&rig_args(&self.rig_run_args(a, &extra))?)?;
            let (hl, hp, n, m) = rig_hists(&an);
            if let (true, Some(c)) = (other, acc.compare.as_mut()) {
                c.add(&hl, &hp, n, m)?;
                continue;
            }
            acc.cycles += n;
            acc.misses += m;
            add(&mut acc.rig_late, &hl)?;
            add(&mut acc.rig_loop, &hp)?;
            acc.intervals.push(("rig_lateness", r, hl));
            acc.intervals.push(("rig_loop_latency", r, hp));
        }
        Ok(())
    }

    /// (c) cyclictest, if it is there; (d) the IPC floor: the ping-pong with the plant's and the
    /// controller's settings.
    pub fn cyclictest_and_pingpong(&self, a: &Args, r: u32, acc: &mut Acc) -> Result<(), Failure> {
        match cyclictest(self.ticks, self.h_ns / 1000, self.cfg.plant_priority, self.loop_cpu(a), a.rt) {
            Some(h) => {
                add(acc.cyc_h.get_or_insert_with(hist), &h)?;
                acc.intervals.push(("cyclictest", r, h));
            }
            None => {
                acc.cyc_note =
                    "cyclictest not found: install it with `apt-get install rt-tests` for a third column".into()
            }
        }
        let (h, _) = super::pingpong::round(&self.pair(a), r, self.h_ns, Placement::Profile).code(exit::INTERNAL)?;
        add(&mut acc.pp_h, &h)?;
        acc.intervals.push(("pingpong_one_way", r, h));
        Ok(())
    }

    /// What every ping-pong of this bench shares.
    fn pair(&self, a: &Args) -> PairPlan<'_> {
        PairPlan { exe: &self.exe, dir: &self.out, ticks: self.ticks, warmup: self.warmup, rt_on: a.rt, cfg: &self.cfg }
    }

    /// The second placement of the lockstep floor: both sides on one CPU (the plant's CPU of
    /// `[rig.rt]` if this process may use it, else the last it may), unless the real-time
    /// profile already puts both loops on one CPU or there is one CPU only.
    fn one_cpu(&self, a: &Args) -> Option<usize> {
        if a.rt && self.cfg.plant_cpu.is_some() && self.cfg.plant_cpu == self.cfg.controller_cpu {
            return None;
        }
        let allowed = super::floor::allowed_cpus();
        if allowed.len() < 2 {
            return None;
        }
        self.cfg.plant_cpu.filter(|c| allowed.contains(c)).or(allowed.last().copied())
    }

    /// (e) the lockstep pair: the ping-pong back to back for as many rounds as the rig's
    /// lockstep run has ticks, in each placement (the order alternating from round to round),
    /// then that run (its recording on, as every run's).
    pub fn lockstep(&self, a: &Args, r: u32, acc: &mut Acc) -> Result<(), Failure> {
        let mut placements = vec![Placement::Profile];
        if let Some(c) = self.one_cpu(a) {
            placements.push(Placement::OneCpu(c));
            if r % 2 == 1 {
                placements.reverse();
            }
        }
        for placement in placements {
            let (_, b2b) = super::pingpong::round(&self.pair(a), r, 0, placement).code(exit::INTERNAL)?;
            let (n, ns) = b2b.ok_or_else(|| anyhow!("the back-to-back ping-pong gave no rate")).code(exit::INTERNAL)?;
            match placement {
                Placement::Profile => {
                    let sum = acc.floor_placed.get_or_insert((0, 0));
                    (sum.0, sum.1) = (sum.0 + n, sum.1 + ns);
                }
                Placement::OneCpu(c) => {
                    let sum = acc.floor_one_cpu.get_or_insert((c, 0, 0));
                    (sum.1, sum.2) = (sum.1 + n, sum.2 + ns);
                }
            }
        }
        let folder = self.out.join(format!("rig-lockstep-round-{r}"));
        let dur = self.per_round_s + self.scn.rig.warmup_s;
        let extra =
            ["--lockstep".into(), "--duration".into(), dur.to_string(), "--out".into(), folder.display().to_string()];
        let (rep, _, _) = crate::run::execute(&rig_args(&self.rig_run_args(a, &extra))?)?;
        acc.rig_ticks.0 += rep.timing.cycles;
        acc.rig_ticks.1 += (rep.timing.wall_s * 1e9).round() as u64;
        Ok(())
    }

    /// (f) `--rates` rate `i`: the floor, then the rig, at that rate.
    pub fn rate(&self, a: &Args, r: u32, i: usize, acc: &mut Acc) -> Result<(), Failure> {
        let hz = a.rates[i];
        let step_ns = 1_000_000_000 / u64::from(hz);
        let w = ((self.scn.rig.warmup_s * 1e9) / step_ns as f64).round() as u64;
        let rate_secs = a.rate_seconds.unwrap_or(a.seconds);
        let n = ((rate_secs / f64::from(a.rounds)) * 1e9 / step_ns as f64).round() as u64;
        let tag = format!("{hz}-{r}");
        let fh = run_floor(&self.exe, &self.out, &tag, n, step_ns, w, a.rt, self.cfg.plant_priority, self.loop_cpu(a))
            .code(exit::INTERNAL)?;
        let ra = rig_args(&self.rig_run_args(
            a,
            &[
                "--duration".into(),
                (n as f64 * step_ns as f64 / 1e9 + self.scn.rig.warmup_s).to_string(),
                "--step-us".into(),
                (step_ns / 1000).to_string(),
                "--out".into(),
                self.out.join(format!("rig-rate-{hz}-round-{r}")).display().to_string(),
            ],
        ))?;
        let (rep, an, _) = crate::run::execute(&ra)?;
        let (hl, hp, nc, m) = rig_hists(&an);
        let acc = &mut acc.rate_acc[i];
        acc.deadline_ns = (rep.timing.deadline_us * 1000.0).round() as u64;
        acc.cycles += nc;
        acc.misses += m;
        add(&mut acc.late, &hl)?;
        add(&mut acc.lp, &hp)?;
        add(&mut acc.floor, &fh)
    }
}

fn ratios(x: &super::Pct, y: &super::Pct) -> Ratios {
    let r = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
    Ratios {
        p50: r(x.p50, y.p50),
        p99: r(x.p99, y.p99),
        p999: r(x.p999, y.p999),
        p9999: r(x.p9999, y.p9999),
        max: r(x.max, y.max),
    }
}

fn per_s(n: u64, ns: u64) -> f64 {
    if ns > 0 {
        n as f64 / (ns as f64 / 1e9)
    } else {
        f64::NAN
    }
}

impl Acc {
    pub fn new(a: &Args) -> Acc {
        Acc {
            floor_h: hist(),
            rig_late: hist(),
            rig_loop: hist(),
            cyc_h: None,
            pp_h: hist(),
            compare: a.compare_controller_bin.clone().map(super::compare::Compare::new),
            rate_acc: a.rates.iter().map(|_| RateAcc::default()).collect(),
            cyc_note: String::new(),
            cycles: 0,
            misses: 0,
            floor_placed: None,
            floor_one_cpu: None,
            rig_ticks: (0, 0),
            intervals: Vec::new(),
        }
    }

    fn rates(&self, a: &Args) -> Vec<RateResult> {
        a.rates
            .iter()
            .zip(&self.rate_acc)
            .map(|(&hz, acc)| {
                let miss_rate = if acc.cycles > 0 { acc.misses as f64 / acc.cycles as f64 } else { f64::NAN };
                let floor_share = share_above(&acc.floor, acc.deadline_ns);
                RateResult {
                    rate_hz: hz,
                    deadline_us: acc.deadline_ns as f64 / 1000.0,
                    cycles: acc.cycles,
                    deadline_misses: acc.misses,
                    miss_rate,
                    wake_lateness_us: pct(&acc.late),
                    loop_latency_us: pct(&acc.lp),
                    floor_late_over_deadline_share: floor_share,
                    floor_wake_lateness_us: pct(&acc.floor),
                    ratio_rig_to_floor: if floor_share > 0.0 { miss_rate / floor_share } else { f64::NAN },
                }
            })
            .collect()
    }

    /// The lockstep floor is the faster of its placements: the most rounds two processes make
    /// here (on a VM whose idle vCPUs halt, a hop that wakes the other CPU costs far more than
    /// the hop itself, so the scheduler's placement can be several times slower than one CPU).
    fn lockstep_result(&self, a: &Args) -> Lockstep {
        let placed = self.floor_placed.map(|(n, ns)| FloorPlacement {
            placement: if a.rt { "as the real-time profile places the loops" } else { "as the scheduler places them" }
                .to_string(),
            cpu: None,
            rounds: n,
            rounds_per_s: per_s(n, ns),
        });
        let one_cpu = self.floor_one_cpu.map(|(c, n, ns)| FloorPlacement {
            placement: format!("both on CPU {c}"),
            cpu: Some(c),
            rounds: n,
            rounds_per_s: per_s(n, ns),
        });
        let placements: Vec<FloorPlacement> = placed.into_iter().chain(one_cpu).collect();
        let best = placements.iter().max_by(|x, y| x.rounds_per_s.total_cmp(&y.rounds_per_s));
        let (floor_rounds, floor_per_s) = best.map_or((0, f64::NAN), |b| (b.rounds, b.rounds_per_s));
        let rig_per_s = per_s(self.rig_ticks.0, self.rig_ticks.1);
        Lockstep {
            floor_rounds,
            floor_rounds_per_s: floor_per_s,
            floor_placement: best.map_or_else(String::new, |b| b.placement.clone()),
            placements,
            rig_ticks: self.rig_ticks.0,
            rig_ticks_per_s: rig_per_s,
            ratio_rig_to_floor: if floor_per_s > 0.0 { rig_per_s / floor_per_s } else { f64::NAN },
        }
    }

    pub fn report(&self, a: &Args, p: &Plan) -> BenchReport {
        let rates = self.rates(a);
        let (fl, rl, pp, lp) = (pct(&self.floor_h), pct(&self.rig_late), pct(&self.pp_h), pct(&self.rig_loop));
        let d_ns = p.d_ns;
        BenchReport {
            machine: machine(),
            seconds_per_side: a.seconds,
            rounds: a.rounds,
            rt: a.rt,
            load: a.load,
            period_us: p.h_ns as f64 / 1000.0,
            deadline_us: d_ns as f64 / 1000.0,
            floor: Side { wake_lateness_us: fl, late_over_deadline_share: share_above(&self.floor_h, d_ns) },
            rig: RigSide {
                side: Side { wake_lateness_us: rl, late_over_deadline_share: share_above(&self.rig_late, d_ns) },
                loop_latency_us: lp,
                cycles: self.cycles,
                deadline_misses: self.misses,
                miss_rate: if self.cycles > 0 { self.misses as f64 / self.cycles as f64 } else { f64::NAN },
            },
            cyclictest: self
                .cyc_h
                .as_ref()
                .map(|h| Side { wake_lateness_us: pct(h), late_over_deadline_share: share_above(h, d_ns) }),
            cyclictest_note: self.cyc_note.clone(),
            ratio_rig_to_floor: ratios(&rl, &fl),
            pingpong: PingPong { one_way_latency_us: pp, ratio_rig_loop_to_one_way: ratios(&lp, &pp) },
            highest_rate_below_1e4_misses: rates.iter().filter(|r| r.miss_rate < 1e-4).map(|r| r.rate_hz).max(),
            rates,
            compare: self.compare.as_ref().map(|c| c.result(&pp, &lp)),
            lockstep: self.lockstep_result(a),
        }
    }
}
