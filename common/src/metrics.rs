//! Control metrics of a run, computed from its trace with exactly the definitions of the
//! control-core issue (e = position error of T, τ = [τ_u, τ_r], samples at the controller period).

use crate::trace::Sample;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Earliest sample time after which max(|e_X|, |e_Y|) < 0.01 m at every sample; null if none.
    pub settling_time_s_10mm: Option<f64>,
    /// The same for the 2 mm band.
    pub settling_time_s_2mm: Option<f64>,
    /// sqrt(mean ‖e‖²) over samples with t ≥ 1 s.
    pub rms_error_m_after_1s: f64,
    /// max ‖e‖ over samples with t ≥ 3 s.
    pub max_error_m_after_3s: f64,
    /// max over the run of max(|e_X|, |e_Y|)/P(t), P from the scenario's FPP-NFTSMC gains.
    pub max_error_to_bound_ratio: f64,
    /// Σ‖τ_k − τ_{k−1}‖₁ over consecutive samples both at t ≥ 1 s (the chattering measure).
    pub torque_total_variation_after_1s: f64,
    /// max over the run of max(|τ_u|, |τ_r|) [N·m].
    pub peak_torque_nm: f64,
    pub clamp_events: u64,
    pub saturation_events: u64,
}

/// Settling time for band `b`: the earliest sample time t_s with max(|e_X|, |e_Y|) < b at every
/// sample from t_s to the end; `None` if the last sample is outside the band.
pub fn settling_time(samples: &[Sample], band_m: f64) -> Option<f64> {
    let inside = |s: &Sample| {
        let e = s.error_m();
        e[0].abs().max(e[1].abs()) < band_m
    };
    let first_of_tail = samples.iter().rposition(|s| !inside(s)).map_or(0, |i| i + 1);
    samples.get(first_of_tail).map(|s| s.t_s)
}

/// Settling of one band, as a fold: the time of the first sample after the last one outside.
#[derive(Debug, Clone, Copy)]
struct Settle {
    band_m: f64,
    /// The next sample inside the band starts the candidate tail.
    after_exit: bool,
    candidate: Option<f64>,
}

impl Settle {
    fn new(band_m: f64) -> Self {
        Settle { band_m, after_exit: true, candidate: None }
    }
    #[inline]
    fn push(&mut self, t_s: f64, e_inf: f64) {
        if e_inf >= self.band_m || e_inf.is_nan() {
            self.after_exit = true;
            self.candidate = None;
        } else if self.after_exit {
            self.after_exit = false;
            self.candidate = Some(t_s);
        }
    }
}

/// The metrics as a fold over the samples in order, so a run never has to be held in memory
/// (the sweep, a streamed rig run). [`compute`] is this fold over a slice: both agree bit for
/// bit. The funnel ratio uses each sample's recorded P(t) (`p_m`).
#[derive(Debug, Clone)]
pub struct Online {
    sum2: f64,
    n1: u64,
    max3: f64,
    ratio: f64,
    tv: f64,
    peak: f64,
    prev: Option<(f64, [f64; 2])>,
    settle_10mm: Settle,
    settle_2mm: Settle,
}

impl Default for Online {
    fn default() -> Self {
        Online {
            sum2: 0.0,
            n1: 0,
            max3: 0.0,
            ratio: 0.0,
            // the neutral element `Iterator::sum` starts from, so an empty sum matches it too
            tv: -0.0,
            peak: 0.0,
            prev: None,
            settle_10mm: Settle::new(0.01),
            settle_2mm: Settle::new(0.002),
        }
    }
}

impl Online {
    pub fn new() -> Self {
        Self::default()
    }

    #[inline]
    pub fn push(&mut self, s: &Sample) {
        let e = s.error_m();
        let norm2 = e[0] * e[0] + e[1] * e[1];
        let e_inf = e[0].abs().max(e[1].abs());
        if s.t_s >= 1.0 {
            self.sum2 += norm2;
            self.n1 += 1;
        }
        if s.t_s >= 3.0 {
            self.max3 = self.max3.max(norm2.sqrt());
        }
        self.ratio = self.ratio.max(e_inf / s.p_m);
        if let Some((t_prev, tau_prev)) = self.prev {
            if t_prev >= 1.0 {
                self.tv += (s.tau_body_nm[0] - tau_prev[0]).abs() + (s.tau_body_nm[1] - tau_prev[1]).abs();
            }
        }
        self.prev = Some((s.t_s, s.tau_body_nm));
        self.peak = self.peak.max(s.tau_body_nm[0].abs().max(s.tau_body_nm[1].abs()));
        self.settle_10mm.push(s.t_s, e_inf);
        self.settle_2mm.push(s.t_s, e_inf);
    }

    pub fn finish(&self, clamp_events: u64, saturation_events: u64) -> Metrics {
        Metrics {
            settling_time_s_10mm: self.settle_10mm.candidate,
            settling_time_s_2mm: self.settle_2mm.candidate,
            rms_error_m_after_1s: if self.n1 > 0 { (self.sum2 / self.n1 as f64).sqrt() } else { f64::NAN },
            max_error_m_after_3s: self.max3,
            max_error_to_bound_ratio: self.ratio,
            torque_total_variation_after_1s: self.tv,
            peak_torque_nm: self.peak,
            clamp_events,
            saturation_events,
        }
    }
}

/// The metrics of a whole trace (the fold of [`Online`] over it).
pub fn compute(samples: &[Sample], clamp_events: u64, saturation_events: u64) -> Metrics {
    let mut m = Online::new();
    samples.iter().for_each(|s| m.push(s));
    m.finish(clamp_events, saturation_events)
}

#[cfg(test)]
mod tests {
    use super::*;

    use proptest::prelude::*;

    fn sample(t: f64, ex: f64, tau: f64) -> Sample {
        Sample { t_s: t, z: [ex, 0.0, 0.0, 0.0, 0.0], tau_body_nm: [tau, 0.0], p_m: 0.5, ..Default::default() }
    }

    /// The batch definitions, written out over the whole slice as the control-core issue states
    /// them: the reference the fold must equal bit for bit.
    fn batch(samples: &[Sample]) -> Metrics {
        let norm2 = |s: &Sample| {
            let e = s.error_m();
            e[0] * e[0] + e[1] * e[1]
        };
        let (sum2, n1) = samples.iter().filter(|s| s.t_s >= 1.0).fold((0.0, 0u64), |(a, n), s| (a + norm2(s), n + 1));
        let max3 = samples.iter().filter(|s| s.t_s >= 3.0).map(|s| norm2(s).sqrt()).fold(0.0, f64::max);
        let ratio = samples
            .iter()
            .map(|s| {
                let e = s.error_m();
                e[0].abs().max(e[1].abs()) / s.p_m
            })
            .fold(0.0, f64::max);
        let tv = samples
            .windows(2)
            .filter(|w| w[0].t_s >= 1.0)
            .map(|w| {
                (w[1].tau_body_nm[0] - w[0].tau_body_nm[0]).abs() + (w[1].tau_body_nm[1] - w[0].tau_body_nm[1]).abs()
            })
            .sum();
        let peak = samples.iter().map(|s| s.tau_body_nm[0].abs().max(s.tau_body_nm[1].abs())).fold(0.0, f64::max);
        Metrics {
            settling_time_s_10mm: settling_time(samples, 0.01),
            settling_time_s_2mm: settling_time(samples, 0.002),
            rms_error_m_after_1s: if n1 > 0 { (sum2 / n1 as f64).sqrt() } else { f64::NAN },
            max_error_m_after_3s: max3,
            max_error_to_bound_ratio: ratio,
            torque_total_variation_after_1s: tv,
            peak_torque_nm: peak,
            clamp_events: 3,
            saturation_events: 4,
        }
    }

    proptest! {
        /// Random traces (errors around both bands, NaNs included): the fold equals the batch
        /// definitions bit for bit.
        #[test]
        fn the_fold_equals_the_batch_definitions(
            rows in proptest::collection::vec((0.0f64..0.03, -0.03f64..0.03, -5.0f64..5.0, 0.01f64..0.5, 0u8..20), 0..300),
            dt in 0.001f64..0.05,
        ) {
            let samples: Vec<Sample> = rows.iter().enumerate().map(|(k, &(ex, ey, tau, p, nan))| Sample {
                t_s: k as f64 * dt,
                z: [if nan == 0 { f64::NAN } else { ex }, ey, 0.0, 0.0, 0.0],
                tau_body_nm: [tau, -0.5 * tau],
                p_m: p,
                ..Default::default()
            }).collect();
            let a = compute(&samples, 3, 4);
            let b = batch(&samples);
            // Debug text compares NaN with NaN and keeps the sign of zero
            prop_assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn settling_time_is_start_of_final_in_band_run() {
        // outside, inside, outside again, then inside to the end: settles at the last entry
        let s = [
            sample(0.0, 0.05, 0.0),
            sample(0.1, 0.001, 0.0),
            sample(0.2, 0.02, 0.0),
            sample(0.3, 0.005, 0.0),
            sample(0.4, 0.001, 0.0),
        ];
        assert_eq!(settling_time(&s, 0.01), Some(0.3));
        assert_eq!(settling_time(&s, 0.002), Some(0.4));
        assert_eq!(settling_time(&s, 0.0005), None);
        assert_eq!(settling_time(&s, 1.0), Some(0.0));
    }

    #[test]
    fn total_variation_and_peak() {
        let s = [sample(0.5, 0.0, 9.0), sample(1.0, 0.0, 1.0), sample(1.5, 0.0, -1.0), sample(2.0, 0.0, 2.0)];
        let m = compute(&s, 0, 0);
        assert_eq!(m.torque_total_variation_after_1s, 2.0 + 3.0);
        assert_eq!(m.peak_torque_nm, 9.0);
    }
}
