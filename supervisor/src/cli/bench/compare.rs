//! `bench --compare-controller-bin PATH`: the rig run a second time each round with another
//! controller-proc (another build, e.g. the one before a change), so that both are measured in
//! one bench run on the same machine state, each against the same ping-pong floor. The two
//! alternate which goes first from round to round, so that a drift of the machine during the
//! bench falls on both.

use crate::cli::bench::{pct, Pct};
use crate::exit::{self, Failure, WithCode};
use anyhow::anyhow;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::path::PathBuf;

/// What the other controller's rig runs gave, summed over the rounds.
pub struct Compare {
    pub bin: PathBuf,
    late: Histogram<u64>,
    lp: Histogram<u64>,
    cycles: u64,
    misses: u64,
}

/// The other controller's side of the bench report.
#[derive(Debug, Clone, Serialize)]
pub struct CompareSide {
    pub controller_bin: String,
    pub wake_lateness_us: Pct,
    pub loop_latency_us: Pct,
    pub cycles: u64,
    pub deadline_misses: u64,
    /// Its loop latency over the ping-pong one-way latency, p50 and p99.
    pub ratio_loop_to_one_way_p50: f64,
    pub ratio_loop_to_one_way_p99: f64,
    /// Its loop latency over the rig's (this build's), p50 and p99.
    pub ratio_to_rig_p50: f64,
    pub ratio_to_rig_p99: f64,
}

impl Compare {
    pub fn new(bin: PathBuf) -> Compare {
        Compare {
            bin,
            late: crate::cli::bench::floor::hist(),
            lp: crate::cli::bench::floor::hist(),
            cycles: 0,
            misses: 0,
        }
    }

    /// Adds one rig run's histograms (after its warm-up).
    pub fn add(&mut self, late: &Histogram<u64>, lp: &Histogram<u64>, cycles: u64, misses: u64) -> Result<(), Failure> {
        self.late.add(late).map_err(|e| anyhow!("adding a histogram: {e}")).code(exit::INTERNAL)?;
        self.lp.add(lp).map_err(|e| anyhow!("adding a histogram: {e}")).code(exit::INTERNAL)?;
        self.cycles += cycles;
        self.misses += misses;
        Ok(())
    }

    pub fn result(&self, pingpong: &Pct, rig_loop: &Pct) -> CompareSide {
        let lp = pct(&self.lp);
        let ratio = |x: f64, y: f64| if y > 0.0 { x / y } else { f64::NAN };
        CompareSide {
            controller_bin: self.bin.display().to_string(),
            wake_lateness_us: pct(&self.late),
            loop_latency_us: lp,
            cycles: self.cycles,
            deadline_misses: self.misses,
            ratio_loop_to_one_way_p50: ratio(lp.p50, pingpong.p50),
            ratio_loop_to_one_way_p99: ratio(lp.p99, pingpong.p99),
            ratio_to_rig_p50: ratio(lp.p50, rig_loop.p50),
            ratio_to_rig_p99: ratio(lp.p99, rig_loop.p99),
        }
    }
}

/// The text lines of the comparison.
pub fn text(c: &CompareSide, rig_loop: &Pct, rig_ratio_p50: f64, rig_ratio_p99: f64) -> String {
    let l = &c.loop_latency_us;
    format!(
        "{:<18} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}   ({})\n\
         loop/one-way p50 / p99: this build {rig_ratio_p50:.2} / {rig_ratio_p99:.2}, the other {:.2} / {:.2}; \
         other/this p50 {:.3}, p99 {:.3} (this build's p50 {:.1} µs); the other: {} cycles, {} misses\n",
        "other loop latency",
        l.p50,
        l.p99,
        l.p999,
        l.p9999,
        l.max,
        c.controller_bin,
        c.ratio_loop_to_one_way_p50,
        c.ratio_loop_to_one_way_p99,
        c.ratio_to_rig_p50,
        c.ratio_to_rig_p99,
        rig_loop.p50,
        c.cycles,
        c.deadline_misses,
    )
}
