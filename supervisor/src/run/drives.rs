//! What the plant's drives measured (the `wmr/drive` samples of a drive bridge), checked and
//! summarised per axis for the report: torque estimate against what the bridge commanded and
//! against the drive's own target, bus voltage and current, temperatures, and the error words
//! that name a drive fault.
//!
//! Fixed memory, whatever a peer sends and however long the run: at most [`MAX_AXES`] axes, and
//! per axis two histograms of the torque errors (HdrHistogram, 3 significant digits over
//! 1 µN·m – 10 kN·m: a few tens of KB each), not the samples themselves.

use contract::check::DriveSampleChecker;
use contract::check::{Example, ViolationLog};
use contract::telemetry::{fields, protocol, DriveSample, MAX_AXES};
use hdrhistogram::Histogram;
use odrive_cansimple::{axis_state, names, Firmware};
use serde::Serialize;

/// One axis, as far as its samples went.
#[derive(Debug, Clone)]
pub struct AxisDrive {
    pub samples: u64,
    pub last: DriveSample,
    /// The first non-zero error word seen: the errors of the fault itself, before the Estop the
    /// bridge answers it with adds ESTOP_REQUESTED.
    first_errors: u32,
    /// |estimate − commanded| and |estimate − target| of every sample with torques [µN·m].
    err_commanded: Histogram<u64>,
    err_target: Histogram<u64>,
    /// Errors beyond the histograms' range (counted at its top).
    pub over_cap: u64,
    min_bus_v: Option<f32>,
    max_bus_a: Option<f32>,
    max_fet_c: Option<f32>,
    max_motor_c: Option<f32>,
    max_abs_estimate_nm: Option<f32>,
}

/// The histograms' range [µN·m]: 1 µN·m to 10 kN·m (the check bounds torques far below).
const ERR_MAX_UNM: u64 = 10_000_000_000;

fn err_hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, ERR_MAX_UNM, 3).expect("valid bounds")
}

impl Default for AxisDrive {
    fn default() -> Self {
        AxisDrive {
            samples: 0,
            last: DriveSample::default(),
            first_errors: 0,
            err_commanded: err_hist(),
            err_target: err_hist(),
            over_cap: 0,
            min_bus_v: None,
            max_bus_a: None,
            max_fet_c: None,
            max_motor_c: None,
            max_abs_estimate_nm: None,
        }
    }
}

/// Records |e| [N·m] in µN·m (0 as 1, the histogram's floor); true if beyond its range.
fn record(h: &mut Histogram<u64>, e_nm: f32) -> bool {
    let unm = (f64::from(e_nm.abs()) * 1e6).round();
    let over = unm > ERR_MAX_UNM as f64;
    h.saturating_record((unm as u64).clamp(1, ERR_MAX_UNM));
    over
}

fn max_of(o: &mut Option<f32>, v: f32) {
    *o = Some(o.map_or(v, |m| m.max(v)));
}

/// Every axis's summary.
#[derive(Debug, Clone, Default)]
pub struct Drives {
    pub axes: Vec<Option<AxisDrive>>,
}

impl Drives {
    pub fn new(_ticks: u64) -> Drives {
        Drives { axes: vec![None; MAX_AXES as usize] }
    }

    /// One sample as it arrived: checked, then used; returns whether it was used.
    pub fn ingest(&mut self, d: DriveSample, now_ns: u64, log: &mut ViolationLog) -> bool {
        let broken = DriveSampleChecker.check(&d, now_ns);
        if log.record(broken, Some(d.seq), now_ns, Example::Drive(d)) {
            return false;
        }
        // the check bounds axis to [0, MAX_AXES)
        let Some(slot) = self.axes.get_mut(d.axis as usize) else { return false };
        let a = slot.get_or_insert_with(AxisDrive::default);
        a.samples += 1;
        a.last = d;
        if a.first_errors == 0 {
            a.first_errors = d.active_errors;
        }
        let has = |f: u32| d.fields & f != 0;
        if has(fields::TORQUES) {
            let over_t = record(&mut a.err_target, d.torque_estimate_nm - d.torque_target_nm);
            let over_c = record(&mut a.err_commanded, d.torque_estimate_nm - d.torque_commanded_nm);
            a.over_cap += u64::from(over_t || over_c);
            max_of(&mut a.max_abs_estimate_nm, d.torque_estimate_nm.abs());
        }
        if has(fields::BUS) {
            a.min_bus_v = Some(a.min_bus_v.map_or(d.bus_voltage_v, |m| m.min(d.bus_voltage_v)));
            max_of(&mut a.max_bus_a, d.bus_current_a);
        }
        if has(fields::TEMPERATURE) {
            max_of(&mut a.max_fet_c, d.fet_temp_c);
            max_of(&mut a.max_motor_c, d.motor_temp_c);
        }
        true
    }

    /// Axis `i`'s fault in the drive's own words: the errors it first reported by name and, on
    /// 0.6, the disarm reason of its last sample ("DC_BUS_UNDER_VOLTAGE, disarm reason
    /// DC_BUS_UNDER_VOLTAGE").
    pub fn fault_words(&self, i: usize) -> Option<String> {
        let a = self.axes.get(i)?.as_ref()?;
        let fw = firmware(a.last.protocol)?;
        let d = &a.last;
        let disarm = (d.fields & fields::DISARM_REASON != 0).then_some(d.disarm_reason);
        (a.first_errors != 0 || disarm.is_some_and(|x| x != 0))
            .then(|| names::describe_fault(fw, a.first_errors, disarm))
    }
}

fn firmware(p: u32) -> Option<Firmware> {
    match p {
        protocol::ODRIVE_0_5_6 => Some(Firmware::V0_5_6),
        protocol::ODRIVE_0_6 => Some(Firmware::V0_6),
        _ => None,
    }
}

/// Percentiles of one error series [N·m].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ErrorSummary {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// p50, p99 and max of a histogram [µN·m] in N·m (to the histogram's 3 significant digits).
fn summary(h: &Histogram<u64>) -> Option<ErrorSummary> {
    if h.is_empty() {
        return None;
    }
    let nm = |unm: u64| if unm <= 1 { 0.0 } else { unm as f64 / 1e6 };
    Some(ErrorSummary { p50: nm(h.value_at_quantile(0.5)), p99: nm(h.value_at_quantile(0.99)), max: nm(h.max()) })
}

/// One axis in the report.
#[derive(Debug, Clone, Serialize)]
pub struct AxisReport {
    pub axis: usize,
    pub protocol: &'static str,
    pub samples: u64,
    /// |torque estimate − torque the bridge commanded| [N·m, motor side]: the transport's delay
    /// and the motor's limits together.
    pub torque_estimate_vs_commanded_nm: Option<ErrorSummary>,
    /// |torque estimate − the drive's own torque target| [N·m]: the motor's limits alone.
    pub torque_estimate_vs_target_nm: Option<ErrorSummary>,
    pub max_abs_torque_estimate_nm: Option<f32>,
    /// Torque errors beyond the histograms' range (10 kN·m), counted at its top.
    pub torque_samples_not_kept: u64,
    pub min_bus_voltage_v: Option<f32>,
    pub max_bus_current_a: Option<f32>,
    pub max_fet_temp_c: Option<f32>,
    pub max_motor_temp_c: Option<f32>,
    /// The last heartbeat's state and errors, and the disarm reason (0.6), by name.
    pub last_state: &'static str,
    pub last_errors: String,
    pub disarm_reason: Option<String>,
}

impl Drives {
    /// The report's `drives` (empty: the plant sent no drive samples).
    pub fn report(&self) -> Vec<AxisReport> {
        self.axes
            .iter()
            .enumerate()
            .filter_map(|(i, a)| Some((i, a.as_ref()?)))
            .map(|(i, a)| {
                let d = &a.last;
                let fw = firmware(d.protocol).unwrap_or(Firmware::V0_6);
                AxisReport {
                    axis: i,
                    protocol: protocol::name(d.protocol),
                    samples: a.samples,
                    torque_estimate_vs_commanded_nm: summary(&a.err_commanded),
                    torque_estimate_vs_target_nm: summary(&a.err_target),
                    max_abs_torque_estimate_nm: a.max_abs_estimate_nm,
                    torque_samples_not_kept: a.over_cap,
                    min_bus_voltage_v: a.min_bus_v,
                    max_bus_current_a: a.max_bus_a,
                    max_fet_temp_c: a.max_fet_c,
                    max_motor_temp_c: a.max_motor_c,
                    last_state: axis_state::name(d.axis_state.min(255) as u8),
                    last_errors: names::error_names(fw, d.active_errors),
                    disarm_reason: (d.fields & fields::DISARM_REASON != 0)
                        .then(|| names::error_names(fw, d.disarm_reason)),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(axis: u32, commanded: f32, target: f32, estimate: f32) -> DriveSample {
        DriveSample {
            seq: 1,
            t_ns: 1,
            axis,
            protocol: protocol::ODRIVE_0_6,
            fields: fields::COMMANDED | fields::TORQUES | fields::BUS,
            torque_commanded_nm: commanded,
            torque_target_nm: target,
            torque_estimate_nm: estimate,
            bus_voltage_v: 24.0 - commanded,
            bus_current_a: commanded,
            ..Default::default()
        }
    }

    #[test]
    fn errors_and_extremes_are_summarised_per_axis() {
        let mut d = Drives::new(100);
        let mut log = ViolationLog::default();
        // estimate 0.1 below target on every sample, and target 0.05 behind the command
        for i in 0..101 {
            let c = i as f32 * 0.01;
            assert!(d.ingest(sample(2, c, c - 0.05, c - 0.15), 10, &mut log));
        }
        let r = d.report();
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].axis, r[0].samples, r[0].torque_samples_not_kept), (2, 101, 0));
        // to the histograms' 3 significant digits
        let t = r[0].torque_estimate_vs_target_nm.unwrap();
        assert!((t.p50 - 0.1).abs() < 1e-3 * 0.1 && (t.max - 0.1).abs() < 1e-3 * 0.1, "{t:?}");
        let c = r[0].torque_estimate_vs_commanded_nm.unwrap();
        assert!((c.p99 - 0.15).abs() < 1e-3 * 0.15, "{c:?}");
        assert!((r[0].min_bus_voltage_v.unwrap() - 23.0).abs() < 1e-5, "the lowest of 24 − 0..1 V");
        assert!(log.is_empty());
    }

    #[test]
    fn a_lying_sample_is_a_violation_and_never_used() {
        let mut d = Drives::new(100);
        let mut log = ViolationLog::default();
        let mut bad = sample(MAX_AXES, 0.1, 0.1, 0.1);
        assert!(!d.ingest(bad, 10, &mut log));
        bad.axis = 1;
        bad.torque_estimate_nm = f32::NAN;
        assert!(!d.ingest(bad, 10, &mut log));
        assert!(d.report().is_empty());
        assert_eq!(log.messages, 2);
    }

    #[test]
    fn a_fault_is_named_by_its_axis_words() {
        let mut d = Drives::new(10);
        let mut log = ViolationLog::default();
        let mut s = sample(2, 0.0, 0.0, 0.0);
        s.active_errors = 0x200;
        d.ingest(s, 10, &mut log);
        // the bridge's own Estop adds ESTOP_REQUESTED; Get_Error's answer names the disarm reason
        s.active_errors = 0x200 | 0x200_0000;
        s.disarm_reason = 0x200;
        s.fields |= fields::DISARM_REASON;
        d.ingest(s, 10, &mut log);
        assert_eq!(d.fault_words(2).unwrap(), "DC_BUS_UNDER_VOLTAGE, disarm reason DC_BUS_UNDER_VOLTAGE");
        assert_eq!(d.fault_words(1), None);
    }

    /// However many samples come (an hour of a hostile bridge), an axis's summary stays the
    /// same size: two histograms, no list that grows.
    #[test]
    fn an_axis_summary_is_fixed_memory() {
        let mut d = Drives::new(100);
        let mut log = ViolationLog::default();
        assert!(d.ingest(sample(0, 0.0, 0.0, 0.0), 10, &mut log));
        let size = |d: &Drives| {
            let a = d.axes[0].as_ref().unwrap();
            (a.err_commanded.distinct_values(), a.err_target.distinct_values())
        };
        let before = size(&d);
        for i in 0..200_000u32 {
            let e = (i % 1000) as f32 * 1e-3;
            assert!(d.ingest(sample(0, 0.0, 0.0, e), 10, &mut log));
        }
        assert_eq!(size(&d), before, "the histograms never grow");
        assert_eq!(d.axes[0].as_ref().unwrap().samples, 200_001);
    }
}
