//! Control metrics of a run, computed from its trace with exactly the definitions of the
//! control-core issue (e = position error of T, τ = [τ_u, τ_r], samples at the controller period).

use crate::ppf::Ppf;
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

pub fn compute(samples: &[Sample], ppf: &Ppf, clamp_events: u64, saturation_events: u64) -> Metrics {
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
            e[0].abs().max(e[1].abs()) / ppf.eval(s.t_s).p
        })
        .fold(0.0, f64::max);
    let tv = samples
        .windows(2)
        .filter(|w| w[0].t_s >= 1.0)
        .map(|w| (w[1].tau_body_nm[0] - w[0].tau_body_nm[0]).abs() + (w[1].tau_body_nm[1] - w[0].tau_body_nm[1]).abs())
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
        clamp_events,
        saturation_events,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, ex: f64, tau: f64) -> Sample {
        Sample { t_s: t, z: [ex, 0.0, 0.0, 0.0, 0.0], tau_body_nm: [tau, 0.0], ..Default::default() }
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
        let ppf = Ppf { p0_m: 0.5, p_inf_m: 0.01, lambda_per_s: 1.5 };
        let s = [sample(0.5, 0.0, 9.0), sample(1.0, 0.0, 1.0), sample(1.5, 0.0, -1.0), sample(2.0, 0.0, 2.0)];
        let m = compute(&s, &ppf, 0, 0);
        assert_eq!(m.torque_total_variation_after_1s, 2.0 + 3.0);
        assert_eq!(m.peak_torque_nm, 9.0);
    }
}
