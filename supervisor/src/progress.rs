//! Live progress of a run on a terminal (indicatif): elapsed, ticks, misses, live p99 of the
//! wake-up lateness. Nothing at all when stderr is not a terminal.

use crate::collect::Collected;
use hdrhistogram::Histogram;
use indicatif::{ProgressBar, ProgressStyle};
use std::cell::RefCell;
use std::io::IsTerminal;

pub struct Progress {
    bar: Option<ProgressBar>,
    lateness: RefCell<(Histogram<u64>, usize)>,
}

impl Progress {
    pub fn new(ticks: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(ticks);
            b.set_style(
                ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} ticks  {msg}")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            b
        });
        Progress {
            bar,
            lateness: RefCell::new((Histogram::new_with_bounds(1, 100_000_000_000, 2).expect("bounds"), 0)),
        }
    }

    /// Called every monitor period; redraws at most every 100 ticks.
    pub fn update(&self, col: &Collected) {
        let Some(bar) = &self.bar else { return };
        let Some(last) = col.last_state else { return };
        let mut l = self.lateness.borrow_mut();
        let (h, seen) = &mut *l;
        let upto = (last.seq as usize).min(col.states.len());
        for s in col.states.get(*seen..upto).unwrap_or_default().iter().flatten() {
            if s.t_nominal_ns > 0 {
                let _ = h.record(s.t_wake_ns.saturating_sub(s.t_nominal_ns).max(1));
            }
        }
        *seen = upto;
        if last.seq % 100 == 0 {
            bar.set_position(last.seq);
            bar.set_message(format!(
                "misses {}  lateness p99 {:.0} µs",
                last.misses_total,
                h.value_at_quantile(0.99) as f64 / 1000.0
            ));
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
