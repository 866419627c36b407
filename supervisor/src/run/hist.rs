//! Latency histograms (hdrhistogram): recorded in ns, reported in µs as p50/p90/p99/p99.9/max.

use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of one latency [µs].
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// A histogram of nanosecond latencies, 1 ns to 100 s, 3 significant digits.
pub struct Latency {
    pub h: Histogram<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        Latency::new()
    }
}

impl Latency {
    pub fn new() -> Self {
        Latency { h: Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("valid bounds") }
    }

    pub fn record_ns(&mut self, v: u64) {
        self.h.saturating_record(v.max(1));
    }

    pub fn percentiles(&self) -> Percentiles {
        let us = |ns: u64| ns as f64 / 1000.0;
        if self.h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: self.h.len(),
            p50: us(self.h.value_at_quantile(0.5)),
            p90: us(self.h.value_at_quantile(0.9)),
            p99: us(self.h.value_at_quantile(0.99)),
            p999: us(self.h.value_at_quantile(0.999)),
            max: us(self.h.max()),
        }
    }
}
