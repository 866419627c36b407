//! Result records shared by `simulate` and `run`: the JSON keys and the §9-style table.

use common::metrics::Metrics;
use serde::Serialize;

/// One controller's result, as `--json` prints it.
#[derive(Debug, Clone, Serialize)]
pub struct ControlResult {
    /// The controller's name (`fpp-nftsmc`, …; `attached (controller_id N)` for an outside one).
    pub controller: String,
    pub scenario: String,
    pub initial: [f64; 3],
    #[serde(flatten)]
    pub metrics: Metrics,
    pub nonfinite_events: u64,
    pub final_state: [f64; 5],
    /// Null when the rig's trace is incomplete.
    pub trace_sha256: Option<String>,
}

fn opt(v: Option<f64>) -> String {
    v.map_or("never".to_string(), |t| format!("{t:.3}"))
}

/// A table like SPEC §9, one row per controller.
pub fn table(rows: &[ControlResult]) -> String {
    let mut s = format!(
        "{:<22} {:<11} {:>10} {:>10} {:>15} {:>9} {:>10} {:>9} {:>6} {:>5}\n",
        "scenario (initial)",
        "ctrl",
        "RMS e>1s",
        "max e>3s",
        "t_s 10mm/2mm",
        "max e/P",
        "TV>1s",
        "peak tau",
        "clamp",
        "sat"
    );
    for r in rows {
        s += &format!(
            "{:<22} {:<11} {:>10.2e} {:>10.2e} {:>15} {:>9.2} {:>10.0} {:>9.2} {:>6} {:>5}\n",
            format!("{} ({},{})", r.scenario, r.initial[0], r.initial[1]),
            r.controller,
            r.metrics.rms_error_m_after_1s,
            r.metrics.max_error_m_after_3s,
            format!("{} / {}", opt(r.metrics.settling_time_s_10mm), opt(r.metrics.settling_time_s_2mm)),
            r.metrics.max_error_to_bound_ratio,
            r.metrics.torque_total_variation_after_1s,
            r.metrics.peak_torque_nm,
            r.metrics.clamp_events,
            r.metrics.saturation_events,
        );
    }
    s
}
