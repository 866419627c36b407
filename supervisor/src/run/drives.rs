//! What the plant's drives measured (the `wmr/drive` samples of a drive bridge), checked and
//! summarised per axis for the report: torque estimate against what the bridge commanded and
//! against the drive's own target, bus voltage and current, temperatures, and the error words
//! that name a drive fault.
//!
//! Sized by the scenario, never by a peer: at most [`MAX_AXES`] axes, and per axis at most as
//! many torque samples as the run has ticks (more are counted, not kept).

use contract::check::{Example, ViolationLog};
use contract::telemetry::{fields, protocol, DriveSample, DriveSampleChecker, MAX_AXES};
use odrive_cansimple::{axis_state, names, Firmware};
use serde::Serialize;

/// One axis, as far as its samples went.
#[derive(Debug, Clone, Default)]
pub struct AxisDrive {
    pub samples: u64,
    pub last: DriveSample,
    /// The first non-zero error word seen: the errors of the fault itself, before the Estop the
    /// bridge answers it with adds ESTOP_REQUESTED.
    first_errors: u32,
    /// |estimate − commanded| and |estimate − target| of every sample with torques [N·m].
    err_commanded_nm: Vec<f32>,
    err_target_nm: Vec<f32>,
    pub over_cap: u64,
    min_bus_v: Option<f32>,
    max_bus_a: Option<f32>,
    max_fet_c: Option<f32>,
    max_motor_c: Option<f32>,
    max_abs_estimate_nm: Option<f32>,
}

fn max_of(o: &mut Option<f32>, v: f32) {
    *o = Some(o.map_or(v, |m| m.max(v)));
}

/// Every axis's summary.
#[derive(Debug, Clone, Default)]
pub struct Drives {
    pub axes: Vec<Option<AxisDrive>>,
    /// Per-axis torque samples kept at most (the run's ticks).
    cap: usize,
}

impl Drives {
    pub fn new(ticks: u64) -> Drives {
        Drives { axes: vec![None; MAX_AXES as usize], cap: ticks.min(10_000_000) as usize }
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
            if a.err_target_nm.len() < self.cap {
                if a.err_target_nm.capacity() == 0 {
                    a.err_target_nm.reserve(self.cap.min(1 << 16));
                }
                a.err_target_nm.push((d.torque_estimate_nm - d.torque_target_nm).abs());
                a.err_commanded_nm.push((d.torque_estimate_nm - d.torque_commanded_nm).abs());
            } else {
                a.over_cap += 1;
            }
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

fn summary(v: &[f32]) -> Option<ErrorSummary> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    let q = |p: f64| f64::from(s[((s.len() - 1) as f64 * p).round() as usize]);
    Some(ErrorSummary { p50: q(0.5), p99: q(0.99), max: q(1.0) })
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
                    torque_estimate_vs_commanded_nm: summary(&a.err_commanded_nm),
                    torque_estimate_vs_target_nm: summary(&a.err_target_nm),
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
        assert_eq!((r[0].axis, r[0].samples, r[0].torque_samples_not_kept), (2, 101, 1));
        let t = r[0].torque_estimate_vs_target_nm.unwrap();
        assert!((t.p50 - 0.1).abs() < 1e-5 && (t.max - 0.1).abs() < 1e-5, "{t:?}");
        let c = r[0].torque_estimate_vs_commanded_nm.unwrap();
        assert!((c.p99 - 0.15).abs() < 1e-5, "{c:?}");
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
}
