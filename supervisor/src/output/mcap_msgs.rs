//! The messages of `run.mcap`'s own channels (protobuf schemas derived by the `foxglove` SDK
//! from these structs): the contract's fields with their names and units. Each message is made
//! from its payload by an `of` that takes the payload apart field by field, with no `..`: a
//! field added to a payload does not compile here until the record says what becomes of it.

use contract::payload::{State, Status, Torque};
use contract::telemetry::DriveSample;

/// The run's own messages, with the contract's field names and units.
#[derive(foxglove::Encode)]
pub struct StateMsg {
    pub seq: u64,
    pub t_nominal_ns: u64,
    pub t_wake_ns: u64,
    pub t_publish_ns: u64,
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub xdot_mps: f64,
    pub ydot_mps: f64,
    pub theta_rad: f64,
    pub u_mps: f64,
    pub r_radps: f64,
    pub skid_vs_mps: f64,
    pub skid_dvs_mps2: f64,
    pub slip_dul_mps2: f64,
    pub slip_dur_mps2: f64,
    pub px_n: f64,
    pub py_n: f64,
    pub md_nm: f64,
    pub prev_applied_left_nm: f64,
    pub prev_applied_right_nm: f64,
    pub prev_step_ns: u64,
    pub flags: u32,
    pub misses_total: u64,
    pub rejected_total: u64,
    pub late_total: u64,
    pub saturated_total: u64,
    /// When the supervisor received it [ns, CLOCK_MONOTONIC].
    pub received_ns: u64,
}

#[derive(foxglove::Encode)]
pub struct TorqueMsg {
    pub seq: u64,
    pub tau_l_nm: f64,
    pub tau_r_nm: f64,
    pub t_receive_ns: u64,
    pub t_send_ns: u64,
    pub sigma_x: f64,
    pub sigma_y: f64,
    pub flags: u32,
    pub controller_id: u32,
    pub received_ns: u64,
}

#[derive(foxglove::Encode)]
pub struct StatusMsg {
    pub role: u32,
    pub phase: u32,
    pub pid: u32,
    pub contract_version: u32,
    pub beat: u64,
    pub t_ns: u64,
    pub last_seq: u64,
    pub loop_allocations: u64,
    pub loop_allocations_ipc: u64,
    pub rt_flags: u32,
    pub detail: u32,
}

/// Tick k: from state k, torque k and state k+1 (as the report's timing.csv).
#[derive(foxglove::Encode)]
pub struct TimingMsg {
    pub seq: u64,
    pub t_s: f64,
    pub wake_lateness_us: Option<f64>,
    pub loop_latency_us: Option<f64>,
    pub controller_compute_us: Option<f64>,
    pub plant_step_us: Option<f64>,
    pub missed: bool,
    pub rejected: bool,
    pub safe_stop: bool,
    pub clamp: bool,
    pub nonfinite: bool,
}

/// The tracking error of T against the reference, inside the funnel ±P(t).
#[derive(foxglove::Encode)]
pub struct TrackingMsg {
    pub seq: u64,
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub xd_m: f64,
    pub yd_m: f64,
    pub e_x_m: f64,
    pub e_y_m: f64,
    pub e_norm_m: f64,
    pub p_m: f64,
    pub minus_p_m: f64,
    /// max(|e_x|, |e_y|) / P(t): below 1 inside the funnel.
    pub e_to_p: f64,
}

/// One axis's drive sample (`wmr/drive`), as the bridge sent it.
#[derive(foxglove::Encode)]
pub struct DriveMsg {
    pub seq: u64,
    pub t_ns: u64,
    pub axis: u32,
    pub protocol: u32,
    pub fields: u32,
    pub torque_commanded_nm: f32,
    pub torque_target_nm: f32,
    pub torque_estimate_nm: f32,
    pub bus_voltage_v: f32,
    pub bus_current_a: f32,
    pub fet_temp_c: f32,
    pub motor_temp_c: f32,
    pub active_errors: u32,
    pub disarm_reason: u32,
    pub axis_state: u32,
    /// When the supervisor received it [ns, CLOCK_MONOTONIC].
    pub received_ns: u64,
}

impl DriveMsg {
    pub fn of(d: &DriveSample, received_ns: u64) -> DriveMsg {
        let DriveSample {
            seq,
            t_ns,
            axis,
            protocol,
            fields,
            _pad: _,
            torque_commanded_nm,
            torque_target_nm,
            torque_estimate_nm,
            bus_voltage_v,
            bus_current_a,
            fet_temp_c,
            motor_temp_c,
            active_errors,
            disarm_reason,
            axis_state,
        } = *d;
        DriveMsg {
            seq,
            t_ns,
            axis,
            protocol,
            fields,
            torque_commanded_nm,
            torque_target_nm,
            torque_estimate_nm,
            bus_voltage_v,
            bus_current_a,
            fet_temp_c,
            motor_temp_c,
            active_errors,
            disarm_reason,
            axis_state,
            received_ns,
        }
    }
}

impl StateMsg {
    pub fn of(s: &State, received_ns: u64) -> StateMsg {
        let State {
            seq,
            t_nominal_ns,
            t_wake_ns,
            t_publish_ns,
            t_s,
            x_m,
            y_m,
            xdot_mps,
            ydot_mps,
            theta_rad,
            u_mps,
            r_radps,
            disturbance: d,
            prev_applied_wheel_nm: [prev_applied_left_nm, prev_applied_right_nm],
            prev_step_ns,
            flags,
            _pad: _,
            misses_total,
            rejected_total,
            late_total,
            saturated_total,
        } = *s;
        StateMsg {
            seq,
            t_nominal_ns,
            t_wake_ns,
            t_publish_ns,
            t_s,
            x_m,
            y_m,
            xdot_mps,
            ydot_mps,
            theta_rad,
            u_mps,
            r_radps,
            skid_vs_mps: d[0],
            skid_dvs_mps2: d[1],
            slip_dul_mps2: d[2],
            slip_dur_mps2: d[3],
            px_n: d[4],
            py_n: d[5],
            md_nm: d[6],
            prev_applied_left_nm,
            prev_applied_right_nm,
            prev_step_ns,
            flags,
            misses_total,
            rejected_total,
            late_total,
            saturated_total,
            received_ns,
        }
    }
}

impl TorqueMsg {
    pub fn of(t: &Torque, received_ns: u64) -> TorqueMsg {
        let Torque {
            seq,
            tau_l_nm,
            tau_r_nm,
            t_receive_ns,
            t_send_ns,
            sigma: [sigma_x, sigma_y],
            flags,
            controller_id,
        } = *t;
        TorqueMsg {
            seq,
            tau_l_nm,
            tau_r_nm,
            t_receive_ns,
            t_send_ns,
            sigma_x,
            sigma_y,
            flags,
            controller_id,
            received_ns,
        }
    }
}

impl StatusMsg {
    pub fn of(s: &Status) -> StatusMsg {
        let Status {
            role,
            phase,
            pid,
            contract_version,
            beat,
            t_ns,
            last_seq,
            loop_allocations,
            loop_allocations_ipc,
            rt_flags,
            detail,
            // what a peer runs is compared before START and kept in report.json's `settings`;
            // it does not change during a run, so the per-beat record leaves it out
            settings: _,
        } = *s;
        StatusMsg {
            role,
            phase,
            pid,
            contract_version,
            beat,
            t_ns,
            last_seq,
            loop_allocations,
            loop_allocations_ipc,
            rt_flags,
            detail,
        }
    }
}
