//! Result records shared by `simulate` and `run`: the JSON keys, the §9-style table, and the
//! trace CSV.

use anyhow::Context;
use common::metrics::Metrics;
use common::scenario::Scenario;
use common::sim::SimRun;
use common::trace::Sample;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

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

pub fn result_of(scn: &Scenario, run: &SimRun) -> ControlResult {
    ControlResult {
        controller: run.controller.name().to_string(),
        scenario: scn.name.clone(),
        initial: run.initial,
        metrics: run.metrics(),
        nonfinite_events: run.counters.nonfinite_events,
        final_state: run.final_state,
        trace_sha256: Some(run.trace_sha256()),
    }
}

/// The CSV columns of a trace (the control-core issue's list).
pub const CSV_HEADER: &str = "t,x_d,y_d,X,Y,theta,u,r,e_X,e_Y,tau_L,tau_R,tau_u,tau_r,sigma_X,sigma_Y,P";

pub fn write_csv(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "{CSV_HEADER}")?;
    for s in samples {
        csv_row(&mut w, s)?;
    }
    w.flush()?;
    Ok(())
}

/// One row of a trace CSV.
pub fn csv_row(w: &mut impl Write, s: &Sample) -> std::io::Result<()> {
    {
        let e = s.error_m();
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t_s,
            s.xd_m[0],
            s.xd_m[1],
            s.z[0],
            s.z[1],
            s.z[2],
            s.z[3],
            s.z[4],
            e[0],
            e[1],
            s.tau_wheel_nm[0],
            s.tau_wheel_nm[1],
            s.tau_body_nm[0],
            s.tau_body_nm[1],
            s.sigma[0],
            s.sigma[1],
            s.p_m
        )
    }
}
