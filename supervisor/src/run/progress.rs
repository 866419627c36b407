//! Live progress of a run on a terminal (indicatif): elapsed, ticks, misses, live p99 of the
//! wake-up lateness (from the online analysis), drawn by the printer thread
//! ([`crate::run::printer`]). Nothing at all when stderr is not a terminal.

use crate::run::collect::Collected;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

pub struct Progress {
    ticks: u64,
}

impl Progress {
    pub fn new(ticks: u64) -> Self {
        Progress { ticks }
    }

    /// Called every monitor period; redraws at most every 100 ticks, on the printer thread
    /// (a paused terminal never holds up the watch loop).
    pub fn update(&self, col: &Collected) {
        let Some(last) = col.last_state else { return };
        if last.seq % 100 == 0 {
            // the analysis' whole-run lateness histogram (after the warm-up; joined ticks only)
            let h = &col.analysis.hists[0].h;
            let p99_us = if h.is_empty() { 0.0 } else { h.value_at_quantile(0.99) as f64 / 1000.0 };
            let msg = format!("misses {}  lateness p99 {p99_us:.0} µs", last.misses_total);
            crate::run::printer::bar(self.ticks, last.seq, msg);
        }
    }

    pub fn finish(&self) {
        crate::run::printer::bar_done();
    }
}

/// A bar of `len` steps named `unit`, on a terminal only.
fn terminal_bar(len: u64, unit: &str) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let b = ProgressBar::new(len);
        b.set_style(
            ProgressStyle::with_template(&format!("{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{msg}}"))
                .expect("valid template")
                .progress_chars("=> "),
        );
        b
    })
}

/// A suite's progress: a bar over its case runs on a terminal, one line per finished run
/// otherwise.
pub struct SuiteProgress {
    bar: Option<ProgressBar>,
}

impl SuiteProgress {
    pub fn new(runs: u64) -> Self {
        SuiteProgress { bar: terminal_bar(runs, "case runs") }
    }
    pub fn start(&self, what: &str) {
        if let Some(b) = &self.bar {
            b.set_message(what.to_string());
        }
    }
    pub fn done(&self, line: &str) {
        match &self.bar {
            Some(b) => {
                b.println(line);
                b.inc(1);
            }
            None => eprintln!("{line}"),
        }
    }
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
