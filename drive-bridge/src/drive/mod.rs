//! The ODrive drive behind the plant endpoint. `read` takes one snapshot of every axis's
//! feedback per tick, judges it (heartbeat error and state, encoder values, feedback and
//! heartbeat age, bus errors, sustained adapter refusals) and runs the odometry on it; braking
//! and `at_rest` use the same judged snapshot, so a value never judged never reaches a frame.
//! `write` splits each side's wheel torque over that side's axes, divides by the gear ratio,
//! applies the direction, clamps, and queues one Set_Input_Torque per axis; `safe_stop` brakes
//! to rest within the contract's limit and then sets IDLE, or, on a drive fault, sends Estop at
//! once on the priority lane, the torques still queued discarded.
//! No call blocks: frames go through the bus send queues, feedback comes from atomics.
//!
//! The armed state has one owner: this value. Built right after start-up armed the axes, its
//! `shutdown` (zero torque and IDLE on the priority lane, flushed) runs on every exit: from the
//! endpoint, and from Drop on an error path or an unwinding panic. An aborting panic (release
//! builds) is covered by the crash path's Estop ([`crate::bus::crash`]).
//!
//! On a fault of an axis, a 0.6 bridge asks it for Get_Error so that the disarm reason reaches
//! the record and the report ([`telemetry`]).

pub mod brake;
mod judge;
mod stop;
mod telemetry;
pub use stop::{Stop, StopReport, REST_TICKS};
pub use telemetry::TELEMETRY_EVERY;

use crate::bus::{AxisShared, Bus, Encoder, Heartbeat};
use crate::cansimple::{self, axis_state, cmd, names, Firmware};
use crate::config::{BridgeConfig, Side};
use crate::odometry::{Geometry, Odometry};
use contract::endpoint::{fault_kind, is_bus_fault, Applied, Drive, DriveFault, Feedback};
use contract::rt::now_ns;
use contract::telemetry::DriveSample;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;

/// One axis as the tick sees it: where it is (read by start-up and the probe), and the drive's
/// own snapshot of it (the drive's alone).
pub struct Axis {
    pub bus: usize,
    pub node: u8,
    pub side: Side,
    pub direction: f64,
    pub shared: Arc<AxisShared>,
    /// This tick's encoder estimate (taken once per `read`, judged before use).
    pub(crate) enc: Encoder,
    /// This tick's heartbeat.
    pub(crate) hb: Heartbeat,
    last_pos_rev: f64,
    /// The motor torque last handed to the bus for this axis [N·m].
    last_sent_nm: f32,
    /// Get_Error is to be asked of this axis (its fault), after the Estop frames.
    error_wanted: bool,
    /// Get_Error was asked of this axis (once per fault).
    error_asked: bool,
    /// When the Get_Error answer last published arrived [ns].
    error_published_ns: u64,
    /// The encoder estimate's bits as last judged, and when a value that differed from the one
    /// before it arrived [ns]: how long the values have stood still.
    enc_bits: (u32, u32),
    enc_changed_ns: u64,
    /// Its positions over the last ticks, for at-rest ([`stop`]).
    rest: stop::RestWindow,
}

/// What the run allows a stop: its period, and the wheel torque no side may exceed
/// (`rig.max_torque_nm`: the contract's "applied torque out of range" limit).
#[derive(Debug, Clone, Copy)]
pub struct RunLimits {
    pub h_s: f64,
    pub max_torque_nm: f64,
}

/// Adapter refusals (BEL) a bus may have above its allowance before it is a bus fault: one
/// refusal is a lost frame, ridden out like a dropped one; a sustained run of them (an adapter
/// that refuses every frame, bus-off) is not.
pub const REFUSAL_BUDGET: u64 = 20;
/// The allowance: one refusal per this many ticks drains the budget again.
pub const REFUSAL_ALLOWANCE_TICKS: u64 = 10;

/// How often the drives' watchdogs are fed while READY and through the START lead [ns]: five
/// times within the shortest `watchdog_timeout` an ODrive is usually given (50 ms).
pub const KEEP_ALIVE_NS: u64 = 10_000_000;

/// The bytes of one SLCAN line of an 8-byte standard frame (`t`, 3 id, 1 DLC, 16 data, CR):
/// how many frames a serial backlog of so many bytes holds.
pub const SLCAN_LINE_BYTES: f64 = 21.0;

/// Encoder estimates in a row with the same values, while they say the wheel moves, that make
/// an axis's feedback frozen: 20 ms at the usual 1 ms rate. (A moving wheel's position changes
/// at every estimate; the f32 position resolves 0.005 m/s at the ground over 20 ms up to
/// ~5 000 motor turns from zero with 0.1 m wheels and gear 10.)
pub const FROZEN_ESTIMATES: u64 = 20;

pub struct OdriveDrive {
    fw: Firmware,
    buses: Vec<Bus>,
    bus_names: Vec<String>,
    axes: Vec<Axis>,
    odo: Odometry,
    motor_limit_nm: f64,
    feedback_timeout_ns: u64,
    heartbeat_timeout_ns: u64,
    /// Per bus: the frames per second the drives send the host (a backlog's age per frame).
    rx_frames_per_s: Vec<f64>,
    /// [`FROZEN_ESTIMATES`] encoder periods [ns].
    frozen_bound_ns: u64,
    /// How old the estimates were found when a stale fault was latched [ms] (for the log).
    stale_ms: f64,
    /// The safe-stop's brake ([`brake`]).
    brake: brake::Brake,
    at_rest_mps: f64,
    n_side: [f64; 2],
    bus_errors0: Vec<u64>,
    /// Per bus: adapter refusals seen so far, and the leaky bucket they fill (×10 per refusal,
    /// −1 per tick).
    refusals_seen: Vec<u64>,
    refusal_bucket: Vec<u64>,
    fault: Option<DriveFault>,
    /// The faulted axis's error word when the fault was latched (before our Estop adds
    /// ESTOP_REQUESTED to it).
    fault_errors: u32,
    /// Where the stop is ([`Stop`]).
    stop: Stop,
    /// The braking's bound was reached before the robot came to rest.
    brake_bound_hit: bool,
    /// This tick's at-rest judgement ([`stop`]).
    rest_now: bool,
    h_s: f64,
    brake_max_ticks: u64,
    heartbeat_period_ns: u64,
    /// How the shutdown ended on the bus (None: not shut down yet).
    stop_report: Option<StopReport>,
    last_feed_ns: u64,
    /// The endpoint's time for this tick ([`Drive::tick_time`]), taken by the next `read` or
    /// `keep_alive`; without it (a caller that gives none) the drive reads the clock itself.
    told_ns: Option<u64>,
    /// The time of the last `read` or `keep_alive`: what `write`, `safe_stop` and the log
    /// words measure from.
    tick_ns: u64,
    shut_down: bool,
    telemetry: Option<contract::ipc::Pub<DriveSample>>,
    /// Samples that could not be sent (the service refused a loan or a send).
    telemetry_failed: u64,
    /// The hidden `--test-crash` hook.
    test_crash: Option<crate::bus::crash::TestCrash>,
}

fn side_index(s: Side) -> usize {
    match s {
        Side::Left => 0,
        Side::Right => 1,
    }
}

impl OdriveDrive {
    /// `body` (m [kg], I_z [kg·m²]) sizes the brake ([`brake`]: the config's deceleration
    /// and `BRAKE_ALPHA_RADPS2`), within 95 % of the run's `max_torque_nm` per side. Build it as
    /// soon as the axes are armed: from then on its Drop disarms them.
    pub fn new(
        cfg: &BridgeConfig,
        buses: Vec<Bus>,
        axes: Vec<Axis>,
        geo: Geometry,
        t_pose: [f64; 3],
        body: (f64, f64),
        run: RunLimits,
    ) -> Self {
        let n_side = [Side::Left, Side::Right].map(|s| axes.iter().filter(|a| a.side == s).count().max(1) as f64);
        let d = &cfg.drive;
        // a side's braking torque stays 5 % inside the run's limit (the endpoint refuses an
        // applied torque beyond it as a drive fault)
        let brake = brake::Brake {
            force_n: body.0 * d.brake_decel_mps2,
            moment_nm: body.1 * contract::timing::BRAKE_ALPHA_RADPS2,
            half_track_m: geo.half_track_m,
            wheel_radius_m: geo.wheel_radius_m,
            side_max_nm: 0.95 * run.max_torque_nm,
        };
        let bus_errors0 = buses.iter().map(|b| b.counters.hard_errors()).collect();
        let refusals_seen = buses.iter().map(|b| b.counters.adapter_errors.load(Relaxed)).collect();
        OdriveDrive {
            fw: cfg.firmware(),
            bus_names: buses.iter().map(|b| b.name.clone()).collect(),
            refusal_bucket: vec![0; buses.len()],
            buses,
            axes,
            odo: Odometry::new(geo, t_pose),
            motor_limit_nm: d.motor_torque_limit_nm,
            feedback_timeout_ns: d.feedback_timeout_ms * 1_000_000,
            heartbeat_timeout_ns: d.heartbeat_timeout_ms.unwrap_or(3 * d.heartbeat_rate_ms) * 1_000_000,
            rx_frames_per_s: cfg.rx_frames_per_s(),
            frozen_bound_ns: FROZEN_ESTIMATES * d.encoder_rate_ms * 1_000_000,
            stale_ms: 0.0,
            brake,
            at_rest_mps: d.at_rest_mps,
            n_side,
            bus_errors0,
            refusals_seen,
            fault: None,
            fault_errors: 0,
            stop: Stop::Running,
            brake_bound_hit: false,
            rest_now: false,
            h_s: run.h_s,
            brake_max_ticks: (contract::timing::STOP_BRAKE_MAX_NS as f64 / (run.h_s * 1e9)).ceil() as u64,
            heartbeat_period_ns: d.heartbeat_rate_ms * 1_000_000,
            stop_report: None,
            last_feed_ns: 0,
            told_ns: None,
            tick_ns: 0,
            shut_down: false,
            telemetry: None,
            telemetry_failed: 0,
            test_crash: None,
        }
    }

    /// Test hook: die at a tick of the run ([`crate::bus::crash::TestCrash`]).
    pub fn with_test_crash(mut self, c: Option<crate::bus::crash::TestCrash>) -> Self {
        self.test_crash = c;
        self
    }

    /// Publishes drive samples on `p` from now on.
    pub fn with_telemetry(mut self, p: contract::ipc::Pub<DriveSample>) -> Self {
        self.telemetry = Some(p);
        self
    }

    /// On 0.6, marks a faulted axis to be asked for Get_Error (once): the answer names the
    /// disarm reason. The request goes out in the safe-stop, after the Estop frames.
    fn ask_why(&mut self, code: u16) {
        let i = usize::from(code >> 10);
        // a bus's fault: no drive on it has a disarm reason to tell
        if self.fw == Firmware::V0_6 && i < self.axes.len() && !is_bus_fault(code) {
            self.axes[i].error_wanted = true;
        }
    }

    /// The Get_Error requests wanted and not yet sent, on the priority lane behind the Estops:
    /// on the torque lane the safe-stop's discard of the stale torques would drop them too
    /// (found in CI: a report without the disarm reason). A full lane is tried again next tick.
    fn send_asks(&mut self) {
        for i in 0..self.axes.len() {
            let a = &self.axes[i];
            if a.error_wanted && !a.error_asked {
                let (bus, node) = (a.bus, a.node);
                self.axes[i].error_asked = self.buses[bus].try_urgent(cansimple::request(node, cmd::GET_ERROR));
            }
        }
    }

    /// One line of the fault for the bridge's log: the axis, its errors by name and, on 0.6,
    /// the disarm reason; a bus's fault by the bus's name (off the tick path: it allocates).
    pub fn fault_words(&self) -> Option<String> {
        let f = self.fault?;
        let (kind, detail) = ((f.code >> 6) & 0xF, usize::from(f.code & 0x3F));
        if is_bus_fault(f.code) {
            let name = self.bus_names.get(detail).map_or("?", |s| s.as_str());
            if kind == fault_kind::BUS_BACKLOG {
                return Some(format!("bus `{name}`: {}: frames waited {:.0} ms", f.what, self.stale_ms));
            }
            return Some(format!("bus `{name}`: {}", f.what));
        }
        let i = usize::from(f.code >> 10);
        let a = self.axes.get(i)?;
        let disarm = AxisShared::words(&a.shared.error).map(|(_, d, _)| d);
        if kind == fault_kind::FEEDBACK_STALE {
            return Some(format!("axis {i} (node {}): {} for {:.0} ms", a.node, f.what, self.stale_ms));
        }
        if matches!(kind, fault_kind::FEEDBACK_SILENT | fault_kind::HEARTBEAT_SILENT | fault_kind::FEEDBACK_INVALID) {
            // the axis's last heartbeat is from before the fault: its state then, with its age,
            // never as if it were now
            let age_ms = self.tick_ns.saturating_sub(a.hb.at_ns) as f64 / 1e6;
            let last = if a.hb.at_ns == 0 {
                "no heartbeat ever".to_string()
            } else {
                format!("its last heartbeat, {age_ms:.0} ms ago, said {}", axis_state::name(a.hb.state))
            };
            return Some(format!("axis {i} (node {}): {}; {last}", a.node, f.what));
        }
        Some(format!(
            "axis {i} (node {}): state {}, {}",
            a.node,
            axis_state::name(a.hb.state),
            names::describe_fault(self.fw, self.fault_errors, disarm)
        ))
    }

    /// Positions now become the odometry's zero (call right before the run).
    pub fn zero_odometry(&mut self) {
        self.snapshot();
        for a in &mut self.axes {
            a.last_pos_rev = f64::from(a.enc.pos_rev);
            // judged from the run on: the gaps of start-up are not the run's
            a.shared.take_encoder_gap_ns();
        }
        // the buses are judged from the run on too: the adapter's refusals and errors of a long
        // READY (no tick leaks the refusal bucket there) would all land on tick 0 as a fault;
        // they stay in the counters the end of the run prints
        self.bus_errors0 = self.buses.iter().map(|b| b.counters.hard_errors()).collect();
        self.refusals_seen = self.buses.iter().map(|b| b.counters.adapter_errors.load(Relaxed)).collect();
        self.refusal_bucket.iter_mut().for_each(|b| *b = 0);
        for b in &self.buses {
            b.counters.pending_max_bytes.swap(0, Relaxed);
        }
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<DriveFault> {
        self.fault
    }

    /// The buses, for their counters.
    pub fn buses(&self) -> &[Bus] {
        &self.buses
    }

    /// Whether a safe-stop's braking reached its bound before the robot was at rest.
    pub fn brake_bound_hit(&self) -> bool {
        self.brake_bound_hit
    }

    /// Drive samples that could not be sent.
    pub fn telemetry_failed(&self) -> u64 {
        self.telemetry_failed
    }

    /// Whether the fault's Estop went out to every axis (the priority lane took it).
    pub fn estop_sent(&self) -> bool {
        self.stop == Stop::Estopped
    }

    /// How the shutdown ended on the bus (None before it).
    pub fn stop_report(&self) -> Option<&StopReport> {
        self.stop_report.as_ref()
    }

    /// This tick's feedback of every axis, read whole; an axis whose read was torn keeps the
    /// last one (and its time, which the age checks then judge).
    fn snapshot(&mut self) {
        for a in &mut self.axes {
            if let Some(e) = a.shared.encoder() {
                let bits = (e.pos_rev.to_bits(), e.vel_revps.to_bits());
                if bits != a.enc_bits || a.enc_changed_ns == 0 {
                    a.enc_bits = bits;
                    a.enc_changed_ns = e.at_ns;
                }
                a.enc = e;
            }
            if let Some(h) = a.shared.heartbeat() {
                a.hb = h;
            }
        }
    }

    fn wheel_speed(&self, a: &Axis) -> f64 {
        self.odo.geo.wheel_mps(f64::from(a.enc.vel_revps), a.direction)
    }

    /// Zero torque, then IDLE, to every axis on the priority lane: [`Stop::IdleQueued`] once
    /// every frame is in (a full lane: again next tick).
    fn queue_idle(&mut self) {
        let zero = self.urgent_all(|n| cansimple::set_input_torque(n, 0.0));
        if zero & self.urgent_all(|n| cansimple::set_axis_state(n, u32::from(axis_state::IDLE))) {
            self.stop = Stop::IdleQueued;
        }
    }

    /// Each side's brake torque now [N·m at the wheels]: from the sides' mean wheel speeds, the
    /// body's u and r (left = u + b·r), braked by [`brake::Brake`].
    fn brake_now(&self) -> [f64; 2] {
        let mut v = [0.0f64; 2];
        for a in &self.axes {
            v[side_index(a.side)] += self.wheel_speed(a) / self.n_side[side_index(a.side)];
        }
        let u = 0.5 * (v[0] + v[1]);
        let r = (v[0] - v[1]) / (2.0 * self.odo.geo.half_track_m);
        self.brake.wheel_nm(u, r)
    }

    /// Queues one frame per axis without waiting; true if every one was queued.
    fn send_all(&mut self, f: impl Fn(u8) -> cansimple::Frame) -> bool {
        let mut all = true;
        for a in &self.axes {
            all &= self.buses[a.bus].try_send(f(a.node));
        }
        all
    }

    /// One frame per axis on the priority lane; true if every one was queued.
    fn urgent_all(&mut self, f: impl Fn(u8) -> cansimple::Frame) -> bool {
        let mut all = true;
        for a in &self.axes {
            all &= self.buses[a.bus].try_urgent(f(a.node));
        }
        all
    }

    /// Every bus forgets the torques it still holds (a fault or a stop was latched).
    fn discard_queued(&mut self) {
        for b in &mut self.buses {
            b.discard_queued();
        }
    }

    /// A motor torque to send: clamped to the motor's limit; anything not finite is 0 (the
    /// endpoint and this drive judge every input before it gets here: this is the last guard).
    fn motor_nm(&self, want: f64) -> f32 {
        if want.is_finite() {
            want.clamp(-self.motor_limit_nm, self.motor_limit_nm) as f32
        } else {
            0.0
        }
    }
}

impl Drive for OdriveDrive {
    fn name(&self) -> &str {
        "ODrive (CAN Simple)"
    }

    fn tick_time(&mut self, now_ns: u64) {
        self.told_ns = Some(now_ns);
    }

    fn read(&mut self, k: u64, _t_s: f64) -> Result<Feedback, DriveFault> {
        self.tick_ns = self.told_ns.take().unwrap_or_else(now_ns);
        self.snapshot();
        self.note_rest();
        if self.fault.is_none() {
            self.fault = self.check(self.tick_ns);
            if let Some(a) = self.fault.and_then(|f| self.axes.get(usize::from(f.code >> 10))) {
                self.fault_errors = a.hb.axis_error;
            }
        }
        self.publish_telemetry(k);
        if let Some(f) = self.fault {
            self.ask_why(f.code);
            return Err(f);
        }
        let (mut ds, mut v) = ([0.0f64; 2], [0.0f64; 2]);
        for a in &mut self.axes {
            let s = side_index(a.side);
            let pos = f64::from(a.enc.pos_rev);
            ds[s] += self.odo.geo.wheel_mps(pos - a.last_pos_rev, a.direction) / self.n_side[s];
            v[s] += self.odo.geo.wheel_mps(f64::from(a.enc.vel_revps), a.direction) / self.n_side[s];
            a.last_pos_rev = pos;
        }
        let p = self.odo.update(ds[0], ds[1], v[0], v[1]);
        Ok(Feedback {
            x_m: p.x_m,
            y_m: p.y_m,
            xdot_mps: p.xdot_mps,
            ydot_mps: p.ydot_mps,
            theta_rad: p.theta_rad,
            u_mps: p.u_mps,
            r_radps: p.r_radps,
            disturbance: [0.0; 7],
        })
    }

    fn write(&mut self, k: u64, _t_s: f64, wheel_nm: [f64; 2]) -> Applied {
        if let Some(c) = self.test_crash {
            c.at(k);
        }
        let mut applied = Applied::default();
        let gear = self.odo.geo.gear_ratio;
        for i in 0..self.axes.len() {
            let a = &self.axes[i];
            let s = side_index(a.side);
            let want = wheel_nm[s] / self.n_side[s] / gear * a.direction;
            let sent = self.motor_nm(want);
            // limited by the clamp (not by the f32 the frame carries)
            applied.saturated |= want.abs() > self.motor_limit_nm;
            let a = &mut self.axes[i];
            // a frame that did not fit the lane never reaches the drive, which holds the torque
            // it was last told: that is what is applied (and counted as the bus's overflow)
            if self.buses[a.bus].try_send(cansimple::set_input_torque(a.node, sent)) {
                a.last_sent_nm = sent;
            }
            // what the drive was told, back at the wheel
            applied.wheel_nm[s] += f64::from(a.last_sent_nm) * gear * a.direction;
        }
        self.last_feed_ns = self.tick_ns;
        applied
    }

    fn safe_stop(&mut self, k: u64, _t_s: f64) -> Applied {
        if self.fault.is_some() {
            // a drive fault: no braking we can trust; every axis to Estop (→ IDLE) at once, on
            // the priority lane and ahead of every torque still queued (discarded). A full lane
            // is queued again next tick until every axis's frame is in (Estop is idempotent).
            if self.stop != Stop::Estopped {
                if self.stop != Stop::Estopping {
                    self.stop = Stop::Estopping;
                    self.discard_queued();
                }
                if self.urgent_all(cansimple::estop) {
                    self.stop = Stop::Estopped;
                }
            }
            if self.stop == Stop::Estopped {
                self.send_asks();
            }
            return Applied::default();
        }
        let since = match self.stop {
            Stop::Running => {
                // the torques the controller asked before the stop are not sent after it
                self.discard_queued();
                self.stop = Stop::Braking { since_tick: k };
                k
            }
            Stop::Braking { since_tick } => since_tick,
            // zero torque and IDLE did not all fit the priority lane: again, no more braking
            Stop::Idling => {
                self.queue_idle();
                return Applied::default();
            }
            // zero torque and IDLE are queued (or Estop, which a fault latched after them sends
            // above): nothing more to brake
            Stop::IdleQueued | Stop::Estopping | Stop::Estopped => return Applied::default(),
        };
        // at rest, or braked for as long as a stop may: zero torque and IDLE
        let bound = self.brake_bound_reached(since, k);
        self.brake_bound_hit |= bound && !self.at_rest();
        if self.at_rest() || bound {
            self.stop = Stop::Idling;
            self.queue_idle();
            return Applied::default();
        }
        // brake: against the body's u and r (this tick's judged snapshot of the wheels),
        // each side's share split over its axes
        let mut applied = Applied::default();
        let gear = self.odo.geo.gear_ratio;
        let side_nm = self.brake_now();
        for i in 0..self.axes.len() {
            let a = &self.axes[i];
            let s = side_index(a.side);
            let sent = self.motor_nm(side_nm[s] / self.n_side[s] / gear * a.direction);
            let a = &mut self.axes[i];
            // as in `write`: a brake frame that did not fit leaves the drive on what it was
            // last told, and that is what is applied
            if self.buses[a.bus].try_send(cansimple::set_input_torque(a.node, sent)) {
                a.last_sent_nm = sent;
            }
            applied.wheel_nm[side_index(a.side)] += f64::from(a.last_sent_nm) * gear * a.direction;
        }
        self.last_feed_ns = self.tick_ns;
        applied
    }

    fn at_rest(&self) -> bool {
        self.rest_now
    }

    fn fault_found(&mut self, f: DriveFault) {
        // a fault the endpoint judged (NaN or absurd odometry, an applied torque out of
        // range): no braking on data it cannot trust; Estop as for one of ours
        if self.fault.is_none() {
            self.fault = Some(f);
        }
    }

    fn keep_alive(&mut self) {
        // feed each axis's watchdog while READY and through the START lead, every
        // KEEP_ALIVE_NS however often this is called
        let now = self.told_ns.take().unwrap_or_else(now_ns);
        self.tick_ns = now;
        // the run's staleness is judged from its first tick: gaps and backlogs while READY
        // steer nothing, and how long the estimates have stood still counts from the first
        // tick's look (the last look was before READY: a standstill estimate whose jitter
        // happened to show the same count then and at tick 0 read as frozen for the whole wait)
        for a in &mut self.axes {
            a.shared.take_encoder_gap_ns();
            a.enc_changed_ns = 0;
        }
        for b in &self.buses {
            b.counters.pending_max_bytes.swap(0, Relaxed);
        }
        if now.saturating_sub(self.last_feed_ns) >= KEEP_ALIVE_NS {
            self.last_feed_ns = now;
            self.send_all(|n| cansimple::set_input_torque(n, 0.0));
        }
    }

    fn shutdown(&mut self) {
        // on every exit: every axis to zero torque and IDLE ahead of anything still queued,
        // confirmed by its heartbeat (asked again, then Estop), and only then the ports closed
        if self.shut_down {
            return;
        }
        self.shut_down = true;
        self.stop_report = Some(self.confirm_idle());
        for b in &mut self.buses {
            b.close();
        }
    }
}

impl Drop for OdriveDrive {
    /// An error path or an unwinding panic after arming: the axes are disarmed all the same.
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl Axis {
    pub fn new(bus: usize, node: u8, side: Side, direction: i8, shared: Arc<AxisShared>) -> Axis {
        Axis {
            bus,
            node,
            side,
            direction: f64::from(direction),
            shared,
            enc: Encoder::default(),
            hb: Heartbeat::default(),
            last_pos_rev: 0.0,
            last_sent_nm: 0.0,
            error_wanted: false,
            error_asked: false,
            error_published_ns: 0,
            enc_bits: (0, 0),
            enc_changed_ns: 0,
            rest: stop::RestWindow::default(),
        }
    }
}

#[cfg(test)]
mod tests;
