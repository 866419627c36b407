//! The machine's own floors for `bench`: the bare periodic loop (our cyclictest, with the
//! plant's real-time settings), `cyclictest` itself when installed, and a CPU burner for
//! `--load`. Each runs as its own process so it sees the machine as a rig process does.

use crate::exit::{self, Outcome, WithCode};
use anyhow::{anyhow, Context};
use contract::rt::{self, now_ns, sleep_until_ns};
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use hdrhistogram::Histogram;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The settings every periodic floor process takes (the floor loop, each side of the ping-pong).
#[derive(clap::Args)]
pub struct LoopArgs {
    #[arg(long)]
    pub ticks: u64,
    #[arg(long)]
    pub period_ns: u64,
    #[arg(long)]
    pub warmup_ticks: u64,
    #[arg(long)]
    pub rt: bool,
    #[arg(long)]
    pub priority: u8,
    #[arg(long)]
    pub cpu: Option<usize>,
}

impl LoopArgs {
    /// The real-time set-up of this process (warnings printed as `who: warning: ...`).
    pub fn apply_rt(&self, who: &str) -> rt::RtApplied {
        let cfg = rt::RtProfile { enabled: self.rt, ..rt::RtProfile::default() };
        let applied = rt::apply(&cfg, self.priority, self.cpu);
        for w in &applied.warnings {
            eprintln!("{who}: warning: {w}");
        }
        rt::prefault_stack(128 * 1024);
        applied
    }
}

/// Hidden: the bare periodic loop (the floor).
#[derive(clap::Args)]
pub struct FloorArgs {
    #[command(flatten)]
    pub l: LoopArgs,
    /// Where to write the lateness histogram (V2 serialised).
    #[arg(long)]
    pub out: PathBuf,
    /// Also print, as one JSON line, the periods woken later than this [ns], in all and per
    /// minute (`scripts/soak.sh` sets it to the rig's D).
    #[arg(long)]
    pub deadline_ns: Option<u64>,
}

/// Hidden: burn one CPU.
#[derive(clap::Args)]
pub struct BurnArgs {
    #[arg(long)]
    pub cpu: usize,
    #[arg(long)]
    pub seconds: f64,
}

/// Pins the calling thread (and what it starts after) to `cpu` by affinity alone, no priority.
pub fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput));
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET is given an index below its size.
    let set = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        set
    };
    // SAFETY: plain sched_setaffinity on ourselves with a set of the right size.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The CPUs this process may run on (its affinity mask), in order; empty when it cannot be read.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set for sched_getaffinity to fill.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: plain sched_getaffinity on ourselves with a set of the right size.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0 {
        return Vec::new();
    }
    // SAFETY: CPU_ISSET reads the set below its size.
    (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
}

pub fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("bounds")
}

/// The floor loop: wake at t_0 + k·h on the absolute clock, record how late, nothing else.
pub fn floor(a: FloorArgs) -> Outcome {
    let _rt = a.l.apply_rt("floor");
    let a_out = &a.out;
    let a_deadline = a.deadline_ns;
    let a = &a.l;
    let mut h = hist();
    let deadline = a_deadline.unwrap_or(u64::MAX);
    // sized before the loop: one counter per minute of the run
    let per_min_ticks = (60_000_000_000 / a.period_ns.max(1)).max(1);
    let mut late_per_minute = vec![0u64; (a.ticks / per_min_ticks + 1) as usize];
    let t0 = now_ns() + 2_000_000;
    for k in 0..a.ticks {
        let t = t0 + k * a.period_ns;
        sleep_until_ns(t);
        let late = now_ns().saturating_sub(t);
        if k >= a.warmup_ticks {
            h.saturating_record(late.max(1));
            if late > deadline {
                if let Some(c) = late_per_minute.get_mut((k / per_min_ticks) as usize) {
                    *c += 1;
                }
            }
        }
    }
    if a_deadline.is_some() {
        let late: u64 = late_per_minute.iter().sum();
        let n = a.ticks.saturating_sub(a.warmup_ticks).max(1);
        println!(
            "{}",
            serde_json::json!({
                "ticks": n,
                "late_over_deadline": late,
                "share": late as f64 / n as f64,
                "late_per_minute": late_per_minute,
            })
        );
    }
    let mut buf = Vec::new();
    V2Serializer::new().serialize(&h, &mut buf).map_err(|e| anyhow!("{e}")).code(exit::INTERNAL)?;
    std::fs::write(a_out, buf).with_context(|| format!("writing {}", a_out.display())).code(exit::INTERNAL)?;
    Ok(exit::OK)
}

pub fn burn(a: BurnArgs) -> Outcome {
    let cfg = rt::RtProfile { enabled: true, dma_latency_zero: false, ..rt::RtProfile::default() };
    // affinity only: a burner at SCHED_FIFO would be throttled and distort the measurement
    let _ = rt::apply(&rt::RtProfile { enabled: false, ..cfg }, 0, None);
    if let Err(e) = pin_to_cpu(a.cpu) {
        eprintln!("burn: warning: CPU affinity to CPU {} refused ({e})", a.cpu);
    }
    let until = now_ns() + (a.seconds * 1e9) as u64;
    let mut x = 1u64;
    while now_ns() < until {
        for _ in 0..10_000 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        std::hint::black_box(x);
    }
    Ok(exit::OK)
}

/// cyclictest with the floor's period, priority and CPU; its `-h` histogram (1 µs buckets)
/// becomes an HdrHistogram. None when it is not installed.
pub fn cyclictest(loops: u64, period_us: u64, prio: u8, cpu: Option<usize>, rt_on: bool) -> Option<Histogram<u64>> {
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-q", "-m", "-i", &period_us.to_string(), "-l", &loops.to_string(), "-h", "20000"]);
    if rt_on {
        cmd.args(["-p", &prio.to_string()]);
    }
    if let Some(c) = cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let out = cmd.stdin(Stdio::null()).stderr(Stdio::null()).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut h = hist();
    let mut max_us = 0u64;
    for l in text.lines() {
        if let Some(rest) = l.strip_prefix("# Max Latencies:") {
            max_us = rest.split_whitespace().filter_map(|x| x.parse().ok()).max().unwrap_or(0);
        } else if let Some(rest) = l.strip_prefix("# Histogram Overflows:") {
            let n: u64 = rest.split_whitespace().filter_map(|x| x.parse::<u64>().ok()).sum();
            if n > 0 {
                let _ = h.record_n(20_000_000, n);
            }
        } else if !l.starts_with('#') {
            let mut it = l.split_whitespace();
            if let (Some(b), Some(c)) = (it.next(), it.next()) {
                if let (Ok(b), Ok(c)) = (b.parse::<u64>(), c.parse::<u64>()) {
                    if c > 0 {
                        let _ = h.record_n((b * 1000).max(1), c);
                    }
                }
            }
        }
    }
    if max_us > 0 {
        let _ = h.record(max_us * 1000);
    }
    Some(h)
}

/// Runs `exe floor` with these settings and returns its lateness histogram.
#[allow(clippy::too_many_arguments)]
pub fn run_floor(
    exe: &Path,
    dir: &Path,
    tag: &str,
    ticks: u64,
    period_ns: u64,
    warmup: u64,
    rt_on: bool,
    priority: u8,
    cpu: Option<usize>,
) -> anyhow::Result<Histogram<u64>> {
    let f = dir.join(format!("floor-{tag}.hist"));
    let mut fc = Command::new(exe);
    fc.args(["floor", "--ticks", &(ticks + warmup).to_string(), "--period-ns", &period_ns.to_string()]);
    fc.args(["--warmup-ticks", &warmup.to_string(), "--priority", &priority.to_string(), "--out"]).arg(&f);
    if rt_on {
        fc.arg("--rt");
        if let Some(c) = cpu {
            fc.args(["--cpu", &c.to_string()]);
        }
    }
    let st = fc.status().context("running the floor loop")?;
    if !st.success() {
        return Err(anyhow!("floor loop failed: {st}"));
    }
    read_hist(&f)
}

/// Reads (and removes) a V2-serialised histogram a child wrote.
pub fn read_hist(f: &Path) -> anyhow::Result<Histogram<u64>> {
    let bytes = std::fs::read(f).with_context(|| format!("reading {}", f.display()))?;
    let h: Histogram<u64> = Deserializer::new().deserialize(&mut bytes.as_slice()).map_err(|e| anyhow!("{e}"))?;
    let _ = std::fs::remove_file(f);
    Ok(h)
}
