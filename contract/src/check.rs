//! The contract's rules for messages, as checks any reader applies to what a peer sent: the
//! supervisor to states, torques and statuses, the plant endpoint to torques and commands.
//!
//! Every byte a peer sends is untrusted. These checks read fixed-size copies, index nothing,
//! size nothing and allocate nothing; a message that breaks a rule is not used, and each broken
//! rule is counted in a [`ViolationLog`] with its first tick and a copy of the first offending
//! message as the example.

use crate::payload::{phase, role, state_flags, torque_flags, Command, State, Status, Torque};
use crate::telemetry::DriveSample;
use crate::timing::FUTURE_SLACK_NS;

macro_rules! violations {
    ($($v:ident = $name:literal: $what:literal),+ $(,)?) => {
        /// One class of contract violation.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[repr(u8)]
        pub enum Violation { $($v),+ }

        impl Violation {
            /// Every class, in a fixed order (the report's order).
            pub const ALL: &'static [Violation] = &[$(Violation::$v),+];
            /// Stable name (report key).
            pub fn name(self) -> &'static str {
                match self { $(Violation::$v => $name),+ }
            }
            /// The rule it breaks, in words.
            pub fn rule(self) -> &'static str {
                match self { $(Violation::$v => $what),+ }
            }
        }
    };
}

violations! {
    StateSeqOutOfRange = "state_seq_out_of_range": "a state's seq lies outside [0, N]",
    StateSeqBackwards = "state_seq_backwards": "a state's seq is lower than the previous state's",
    StateSeqDuplicate = "state_seq_duplicate": "a state's seq repeats the previous state's",
    StateSeqGap = "state_seq_gap": "a state's seq skips ticks (every tick k is published once, in order)",
    StateAfterFinal = "state_after_final": "a state arrived after the FINAL state",
    FinalWrongTick = "final_wrong_tick": "FINAL at a tick other than N (or the tick after STOP), or seq N without FINAL",
    StateNonFinite = "state_nonfinite": "a state field is NaN or infinite",
    StateAbsurd = "state_absurd": "a state value is out of any physical range (|pos| > 1e6 m, |speed| > 1e3 m/s, |yaw rate| > 1e4 rad/s, applied torque above rig.max_torque_nm)",
    StateTimeMismatch = "state_time_mismatch": "t_s is not k·h, or t_nominal_ns is not t_0 + k·h",
    StateTimestampBackwards = "state_timestamp_backwards": "t_publish_ns goes backwards, or t_wake_ns is after t_publish_ns",
    StateTimestampFuture = "state_timestamp_future": "a state's timestamp lies ahead of the reader's clock",
    StateUnknownFlags = "state_unknown_flags": "a state sets a flag bit this contract version does not define",
    StateReservedNonzero = "state_reserved_nonzero": "a state's reserved field `_pad` is not 0",
    StateCountersBackwards = "state_counters_backwards": "a running total (misses, rejected, late, saturated) decreased",
    TorqueSeqOutOfRange = "torque_seq_out_of_range": "a torque's seq lies outside [0, N)",
    TorqueSeqBackwards = "torque_seq_backwards": "a torque's seq is lower than the previous torque's",
    TorqueSeqDuplicate = "torque_seq_duplicate": "two torques answer the same state",
    TorqueSeqAhead = "torque_seq_ahead": "a torque answers a state that was not published yet",
    TorqueTimestampBackwards = "torque_timestamp_backwards": "a torque's t_send_ns is before its t_receive_ns",
    TorqueTimestampFuture = "torque_timestamp_future": "a torque's timestamp lies ahead of the reader's clock",
    TorqueUnknownFlags = "torque_unknown_flags": "a torque sets a flag bit this contract version does not define",
    StatusWrongRole = "status_wrong_role": "a status on a role's service names another role",
    StatusWrongVersion = "status_wrong_version": "a status names another contract version during the run",
    StatusUnknownPhase = "status_unknown_phase": "a status names a phase this contract does not define",
    StatusBeatBackwards = "status_beat_backwards": "a status heartbeat counter went backwards",
    StatusTimestampFuture = "status_timestamp_future": "a status timestamp lies ahead of the reader's clock",
    StatusUnknownRtFlags = "status_unknown_rt_flags": "a status sets an rt_flags bit this contract does not define",
    StatusPidChanged = "status_pid_changed": "a role's pid changed during the run",
    CommandUnknownKind = "command_unknown_kind": "a command of a kind this contract does not define",
    CommandBadStart = "command_bad_start": "a START with t_0 too far from now, N = 0, or a second START",
    CommandBadInject = "command_bad_inject": "an INJECT whose arguments are not an injection (kind, duration, ramp, values)",
    DriveSampleBadAxis = "drive_sample_bad_axis": "a drive sample names an axis ≥ 16 or a drive protocol this contract does not define",
    DriveSampleUnknownFields = "drive_sample_unknown_fields": "a drive sample sets a field bit this contract does not define, or its reserved `_pad` is not 0",
    DriveSampleNonFinite = "drive_sample_nonfinite": "a value a drive sample says is present is NaN or infinite",
    DriveSampleAbsurd = "drive_sample_absurd": "a drive sample value is out of any physical range (|torque| > 1e4 N·m, bus voltage outside [0, 1e4] V, |current| > 1e4 A, temperature outside [−273.15, 1e4] °C)",
    DriveSampleTimestampFuture = "drive_sample_timestamp_future": "a drive sample's timestamp lies ahead of the reader's clock",
}

/// The set of classes one message broke (a bit per [`Violation`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Broken(u64);

const _: () = assert!(Violation::ALL.len() <= 64);

impl Broken {
    pub fn only(v: Violation) -> Broken {
        Broken(1 << v as u8)
    }
    pub fn add(&mut self, v: Violation) {
        self.0 |= 1 << v as u8;
    }
    pub fn remove(&mut self, v: Violation) {
        self.0 &= !(1 << v as u8);
    }
    pub fn has(self, v: Violation) -> bool {
        self.0 & (1 << v as u8) != 0
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    pub fn iter(self) -> impl Iterator<Item = Violation> {
        Violation::ALL.iter().copied().filter(move |v| self.has(*v))
    }
}

/// A copy of the message that first broke a rule.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum Example {
    #[default]
    None,
    State(State),
    Torque(Torque),
    Status(Status),
    Command(Command),
    Drive(DriveSample),
}

/// How often one class was broken, first where and by what.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Entry {
    pub count: u64,
    /// The tick the first offending message named (its seq), if it names one.
    pub first_tick: Option<u64>,
    /// When the reader saw it [ns].
    pub first_ns: u64,
    pub example: Example,
}

/// Counts per class. Fixed size: recording never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViolationLog {
    entries: [Entry; 64],
    /// Messages that broke at least one rule.
    pub messages: u64,
}

impl Default for ViolationLog {
    fn default() -> Self {
        ViolationLog { entries: [Entry::default(); 64], messages: 0 }
    }
}

impl ViolationLog {
    /// Records every class in `broken` for one message; returns true if there was any.
    pub fn record(&mut self, broken: Broken, tick: Option<u64>, now_ns: u64, example: Example) -> bool {
        if broken.is_empty() {
            return false;
        }
        self.messages += 1;
        for v in broken.iter() {
            let e = &mut self.entries[v as usize];
            if e.count == 0 {
                (e.first_tick, e.first_ns, e.example) = (tick, now_ns, example);
            }
            e.count = e.count.saturating_add(1);
        }
        true
    }
    pub fn count(&self, v: Violation) -> u64 {
        self.entries[v as usize].count
    }
    pub fn entry(&self, v: Violation) -> &Entry {
        &self.entries[v as usize]
    }
    /// Classes broken at least once, with their entries, in report order.
    pub fn iter(&self) -> impl Iterator<Item = (Violation, &Entry)> {
        Violation::ALL.iter().map(|&v| (v, &self.entries[v as usize])).filter(|(_, e)| e.count > 0)
    }
    pub fn is_empty(&self) -> bool {
        self.messages == 0
    }
    /// The class seen first (earliest `first_ns`).
    pub fn first(&self) -> Option<(Violation, &Entry)> {
        self.iter().min_by_key(|(_, e)| e.first_ns)
    }
}

/// What a state checker knows of the run.
#[derive(Debug, Clone, Copy)]
pub struct RunShape {
    /// N: the run has ticks 0…N−1, and state N is the final one.
    pub ticks: u64,
    pub h_ns: u64,
    /// t_0 of START; `None` in lockstep (t_nominal_ns is 0 there).
    pub t0_ns: Option<u64>,
    /// Largest torque a plant may apply (rig.max_torque_nm).
    pub max_torque_nm: f64,
}

fn finite(xs: &[f64]) -> bool {
    xs.iter().all(|x| x.is_finite())
}

/// The physical ranges outside which a value is absurd: one definition for the supervisor's
/// state check ([`Violation::StateAbsurd`]) and the plant endpoint's judgement of what a drive
/// read ([`crate::endpoint::judge_feedback`]), so a plant never publishes what a reader refuses.
pub mod limits {
    /// |x|, |y| of the tracking point [m].
    pub const POSITION_M: f64 = 1e6;
    /// |ẋ|, |ẏ|, |u| [m/s].
    pub const SPEED_MPS: f64 = 1e3;
    /// |r| [rad/s].
    pub const YAW_RATE_RADPS: f64 = 1e4;
    /// |θ| [rad] (unwrapped heading).
    pub const HEADING_RAD: f64 = 1e9;
    /// |disturbance| of any component.
    pub const DISTURBANCE: f64 = 1e9;
}

/// Checks the stream of states of one run, in arrival order.
#[derive(Debug, Clone, Copy)]
pub struct StateChecker {
    pub shape: RunShape,
    last: Option<State>,
    /// The seq of the newest state whose seq broke no ordering rule, used or not: the next
    /// state is expected right after it, so one refused state (a NaN, say) is one violation and
    /// not also a gap at the next, valid state.
    last_seq: Option<u64>,
    final_seen: bool,
}

impl StateChecker {
    pub fn new(shape: RunShape) -> Self {
        StateChecker { shape, last: None, last_seq: None, final_seen: false }
    }

    /// The rules `s` breaks. A state that breaks none is accepted and becomes the reference for
    /// the next one; a broken one is not used.
    pub fn check(&mut self, s: &State, now_ns: u64) -> Broken {
        use Violation::*;
        let mut b = Broken::default();
        let n = self.shape.ticks;
        if self.final_seen {
            b.add(StateAfterFinal);
        }
        if s.seq > n {
            b.add(StateSeqOutOfRange);
        }
        let expected = self.last_seq.map_or(0, |l| l.saturating_add(1));
        match self.last_seq {
            Some(l) if s.seq == l => b.add(StateSeqDuplicate),
            Some(l) if s.seq < l => b.add(StateSeqBackwards),
            _ if s.seq > expected => b.add(StateSeqGap),
            _ => {}
        }
        if s.seq <= n && !b.has(StateSeqDuplicate) && !b.has(StateSeqBackwards) {
            // in order (a gap is reported once and the stream resynchronises on the new seq)
            self.last_seq = Some(s.seq);
        }
        let is_final = s.flags & state_flags::FINAL != 0;
        let stopped = s.flags & state_flags::STOPPED != 0;
        if (is_final && !(s.seq == n || (stopped && s.seq < n))) || (s.seq == n && !is_final) {
            b.add(FinalWrongTick);
        }
        let reals = [s.t_s, s.x_m, s.y_m, s.xdot_mps, s.ydot_mps, s.theta_rad, s.u_mps, s.r_radps];
        if !finite(&reals) || !finite(&s.disturbance) || !finite(&s.prev_applied_wheel_nm) {
            b.add(StateNonFinite);
        } else {
            let max_tau = self.shape.max_torque_nm * (1.0 + 1e-9);
            let absurd = s.x_m.abs() > limits::POSITION_M
                || s.y_m.abs() > limits::POSITION_M
                || s.xdot_mps.abs() > limits::SPEED_MPS
                || s.ydot_mps.abs() > limits::SPEED_MPS
                || s.u_mps.abs() > limits::SPEED_MPS
                || s.r_radps.abs() > limits::YAW_RATE_RADPS
                || s.theta_rad.abs() > limits::HEADING_RAD
                || s.disturbance.iter().any(|d| d.abs() > limits::DISTURBANCE)
                || s.prev_applied_wheel_nm.iter().any(|t| t.abs() > max_tau);
            if absurd {
                b.add(StateAbsurd);
            }
            // t_s = k·h, to a microsecond (any way of computing k·h in f64 is far closer)
            let t_k = s.seq as f64 * self.shape.h_ns as f64 * 1e-9;
            if (s.t_s - t_k).abs() > 1e-6 {
                b.add(StateTimeMismatch);
            }
        }
        if let Some(t0) = self.shape.t0_ns {
            let nominal = (s.seq as u128 * self.shape.h_ns as u128).saturating_add(t0 as u128);
            if (s.t_nominal_ns as u128).abs_diff(nominal) > 1_000 {
                b.add(StateTimeMismatch);
            }
        }
        if s.t_wake_ns > s.t_publish_ns || self.last.is_some_and(|l| s.t_publish_ns < l.t_publish_ns) {
            b.add(StateTimestampBackwards);
        }
        let limit = now_ns.saturating_add(FUTURE_SLACK_NS);
        if s.t_publish_ns > limit || s.t_wake_ns > limit {
            b.add(StateTimestampFuture);
        }
        if s.flags & !state_flags::KNOWN != 0 {
            b.add(StateUnknownFlags);
        }
        if s._pad != 0 {
            b.add(StateReservedNonzero);
        }
        if let Some(l) = self.last {
            if s.misses_total < l.misses_total
                || s.rejected_total < l.rejected_total
                || s.late_total < l.late_total
                || s.saturated_total < l.saturated_total
            {
                b.add(StateCountersBackwards);
            }
        }
        if b.is_empty() {
            self.last = Some(*s);
            self.final_seen = is_final;
        } else if b == Broken::only(StateSeqGap) {
            // a skipped tick is reported once: the stream resynchronises on the new seq (the
            // state itself is still not used)
            self.last = Some(*s);
        }
        b
    }

    /// The newest accepted state.
    pub fn last(&self) -> Option<&State> {
        self.last.as_ref()
    }
}

/// Checks the stream of torques of one run, in arrival order.
#[derive(Debug, Clone, Copy)]
pub struct TorqueChecker {
    pub ticks: u64,
    last_seq: Option<u64>,
}

impl TorqueChecker {
    pub fn new(ticks: u64) -> Self {
        TorqueChecker { ticks, last_seq: None }
    }

    /// The rules `t` breaks. `published` is the newest state seq the reader knows was published
    /// (the plant knows it exactly; a monitor that reads states and torques in separate drains
    /// passes `None`, since a torque may overtake its state between the drains). Non-finite or
    /// out-of-range torque *values* are not violations: the contract defines them as rejected
    /// torques (a deadline miss with the miss policy).
    pub fn check(&mut self, t: &Torque, published: Option<u64>, now_ns: u64) -> Broken {
        use Violation::*;
        let mut b = Broken::default();
        if t.seq >= self.ticks {
            b.add(TorqueSeqOutOfRange);
        }
        match self.last_seq {
            Some(l) if t.seq == l => b.add(TorqueSeqDuplicate),
            Some(l) if t.seq < l => b.add(TorqueSeqBackwards),
            _ => {}
        }
        if published.is_some_and(|p| t.seq > p) {
            b.add(TorqueSeqAhead);
        }
        if t.t_send_ns < t.t_receive_ns {
            b.add(TorqueTimestampBackwards);
        }
        let limit = now_ns.saturating_add(FUTURE_SLACK_NS);
        if t.t_send_ns > limit || t.t_receive_ns > limit {
            b.add(TorqueTimestampFuture);
        }
        if t.flags & !torque_flags::KNOWN != 0 {
            b.add(TorqueUnknownFlags);
        }
        if b.is_empty() {
            self.last_seq = Some(t.seq);
        }
        b
    }
}

/// Checks the status stream of one role.
#[derive(Debug, Clone, Copy)]
pub struct StatusChecker {
    pub role: u32,
    pub version: u32,
    last: Option<Status>,
}

impl StatusChecker {
    pub fn new(role: u32, version: u32) -> Self {
        StatusChecker { role, version, last: None }
    }

    /// The rules `s` breaks. A repeat of the last status (same beat: iceoryx2's history gives a
    /// new subscriber the last sample again) is neither used nor a violation: `None`.
    pub fn check(&mut self, s: &Status, now_ns: u64) -> Option<Broken> {
        use Violation::*;
        if self.last.is_some_and(|l| l.beat == s.beat && l == *s) {
            return None;
        }
        let mut b = Broken::default();
        if s.role != self.role {
            b.add(StatusWrongRole);
        }
        if s.contract_version != self.version {
            b.add(StatusWrongVersion);
        }
        if !matches!(s.phase, phase::READY | phase::RUNNING | phase::DONE | phase::SAFE_STOP | phase::FAILED) {
            b.add(StatusUnknownPhase);
        }
        if let Some(l) = self.last {
            if s.beat <= l.beat {
                b.add(StatusBeatBackwards);
            }
            if s.pid != l.pid {
                b.add(StatusPidChanged);
            }
        }
        if s.t_ns > now_ns.saturating_add(FUTURE_SLACK_NS) {
            b.add(StatusTimestampFuture);
        }
        if s.rt_flags & !crate::payload::rt_flags::KNOWN != 0 {
            b.add(StatusUnknownRtFlags);
        }
        if b.is_empty() {
            self.last = Some(*s);
        }
        Some(b)
    }

    pub fn last(&self) -> Option<&Status> {
        self.last.as_ref()
    }
}

/// The role a status service belongs to, for [`StatusChecker::new`].
pub fn role_of_service(service: &str) -> u32 {
    match service {
        crate::names::service::STATUS_PLANT => role::PLANT,
        crate::names::service::STATUS_CONTROLLER => role::CONTROLLER,
        _ => role::SUPERVISOR,
    }
}

/// The supervisor's check of drive samples.
#[derive(Debug, Default, Clone, Copy)]
pub struct DriveSampleChecker;

impl DriveSampleChecker {
    /// The rules a sample broke (empty: it may be used).
    pub fn check(&self, d: &DriveSample, now_ns: u64) -> Broken {
        use crate::telemetry::drive_limits::*;
        use crate::telemetry::{fields, protocol, MAX_AXES};
        let mut b = Broken::default();
        if d.axis >= MAX_AXES || !matches!(d.protocol, protocol::ODRIVE_0_5_6 | protocol::ODRIVE_0_6) {
            b.add(Violation::DriveSampleBadAxis);
        }
        if d.fields & !fields::KNOWN != 0 || d._pad != 0 {
            b.add(Violation::DriveSampleUnknownFields);
        }
        if d.t_ns > now_ns + FUTURE_SLACK_NS {
            b.add(Violation::DriveSampleTimestampFuture);
        }
        let has = |f: u32| d.fields & f != 0;
        let mut values: [(f32, f32, f32); 7] = [(0.0, 0.0, 0.0); 7];
        let mut n = 0;
        let mut push = |present: bool, v: f32, lo: f32, hi: f32| {
            if present {
                values[n] = (v, lo, hi);
                n += 1;
            }
        };
        push(has(fields::COMMANDED), d.torque_commanded_nm, -TORQUE_NM, TORQUE_NM);
        push(has(fields::TORQUES), d.torque_target_nm, -TORQUE_NM, TORQUE_NM);
        push(has(fields::TORQUES), d.torque_estimate_nm, -TORQUE_NM, TORQUE_NM);
        push(has(fields::BUS), d.bus_voltage_v, 0.0, BUS_VOLTAGE_V);
        push(has(fields::BUS), d.bus_current_a, -BUS_CURRENT_A, BUS_CURRENT_A);
        push(has(fields::TEMPERATURE), d.fet_temp_c, TEMP_MIN_C, TEMP_MAX_C);
        push(has(fields::TEMPERATURE), d.motor_temp_c, TEMP_MIN_C, TEMP_MAX_C);
        for &(v, lo, hi) in &values[..n] {
            if !v.is_finite() {
                b.add(Violation::DriveSampleNonFinite);
            } else if v < lo || v > hi {
                b.add(Violation::DriveSampleAbsurd);
            }
        }
        b
    }
}

#[cfg(test)]
#[path = "check_tests.rs"]
mod tests;
