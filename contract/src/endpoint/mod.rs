//! The plant endpoint: every plant-side rule of the contract in one state machine, over a
//! [`Drive`] that reads feedback and applies torques. plant-proc is this endpoint plus the
//! simulated WMR; a drive bridge is this endpoint plus a real drive.
//!
//! The rules it owns (docs/contract.md, "Timing: what a plant must do"): READY beats until START
//! and its t_0; the t_k schedule on an absolute clock; state k at t_k; τ_k taken as soon as it
//! arrives, at the latest at t_k + D (lockstep: however long it takes); late, invalid, missing, duplicated and out-of-order
//! torques; the miss policy; its own watchdog; SAFE_STOP (commanded, watchdog, drive fault,
//! contract violation) with braking to rest; STOP and the FINAL state; status heartbeats.
//! Clock and transport are injected ([`io`]), so tests run it tick by tick on a virtual clock.

pub mod drive;
pub mod io;
mod stop;
#[cfg(test)]
mod tests;

pub use drive::{
    bus_fault_code, describe_fault, fault_code, fault_kind, invalid, is_bus_fault, judge_feedback, stale, Applied,
    Drive, DriveFault, Feedback, A_BUS, WHOLE_DRIVE,
};
pub use io::{Clock, IpcPlantTransport, MonotonicClock, PlantTransport};

use crate::check::{Broken, Example, TorqueChecker, Violation, ViolationLog};
use crate::payload::{command_kind, detail, phase, state_flags, Command, InjectCommand, State, Status, Torque};
use crate::timing;
use std::sync::atomic::{AtomicBool, Ordering};

/// Messages (torques, commands) one drain of the endpoint takes at most: a peer that publishes
/// as fast as the plant reads never keeps it from its tick (what is left is read next time,
/// and a wait is bounded by the deadline or the lockstep timeout either way).
pub const DRAIN_MAX: usize = 64;

/// What the plant does with a tick whose torque missed its deadline (or was rejected).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissPolicy {
    /// Apply the last valid torque again (the supervisor only counts).
    Warn,
    /// Apply the last valid torque again.
    Hold,
    /// Apply zero torque.
    Zero,
}

/// The endpoint's settings (from the scenario and the command line).
#[derive(Debug, Clone, Copy)]
pub struct PlantConfig {
    /// Period h [ns].
    pub h_ns: u64,
    /// The same period in seconds, exactly as the controller side has it: t_s = k·h_s is
    /// published in every state (the controller evaluates its reference there).
    pub h_s: f64,
    /// Deadline D after t_k [ns], 0 < D < h.
    pub deadline_ns: u64,
    /// Largest |τ| accepted [N·m]; a larger one is rejected like a NaN.
    pub max_torque_nm: f64,
    pub miss_policy: MissPolicy,
    /// Consecutive ticks without a valid torque before the plant safe-stops by itself.
    pub watchdog_ticks: u64,
    /// No clock: wait for each torque before integrating.
    pub lockstep: bool,
    /// Lockstep: give up on one torque after this long [ns] and count a miss.
    pub lockstep_timeout_ns: u64,
    /// Lockstep: poll for τ_k this long [ns] before blocking on the torque event (0: block at
    /// once). A bounded spin saves the two cross-CPU wake-ups of a tick; it is for normal
    /// priority only (at SCHED_FIFO a spinning loop starves its peer), which the processes
    /// enforce.
    pub spin_ns: u64,
}

/// A START the endpoint accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Start {
    pub t0_ns: u64,
    pub ticks: u64,
}

/// Why [`PlantEndpoint::wait_start_until`] returned without a START.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoStart {
    /// A STOP command or the stop flag.
    Stopped,
    /// No START by the time given.
    TimedOut,
}

/// Why safe-stop was engaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeStopCause {
    Commanded,
    Watchdog,
    DriveFault(DriveFault),
    PeerViolation(Violation),
}

/// How a stop braked (a STOP or the stop flag before the run's last tick).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StopBrake {
    /// The tick the stop was seen at.
    pub from_tick: u64,
    /// The FINAL state's tick.
    pub final_tick: u64,
    /// Ticks braked after FINAL (the braking ran into the run's last tick).
    pub after_final_ticks: u64,
    /// The drive said at rest when the braking ended (false: the bound cut it short).
    pub at_rest: bool,
}

/// What a run came to, for the process to print and exit on.
#[derive(Debug, Clone, Copy)]
pub struct Summary {
    /// Ticks integrated (the seq of the final state).
    pub ticks_run: u64,
    /// A STOP or the stop flag ended the run before its last tick.
    pub stopped_early: bool,
    /// How that stop braked.
    pub stop: Option<StopBrake>,
    /// Ticks braked after FINAL (a stop's, or a run whose last tick came with the robot moving)
    /// and whether the drive said at rest when the plant let go (zero torque, IDLE).
    pub brake_after_final_ticks: u64,
    pub at_rest_at_end: bool,
    pub safe_stop: Option<(u64, SafeStopCause)>,
    pub misses: u64,
    pub rejected: u64,
    pub late: u64,
    /// Torques and commands that broke the contract.
    pub violations: ViolationLog,
    /// States and statuses whose send failed.
    pub send_failures: u64,
    /// Heap allocations of our own / iceoryx2's inside the tick loop.
    pub loop_allocations: (u64, u64),
}

/// The state machine. Build with [`PlantEndpoint::new`], then [`wait_start`](Self::wait_start)
/// and [`run`](Self::run).
pub struct PlantEndpoint<D: Drive, C: Clock, T: PlantTransport> {
    pub cfg: PlantConfig,
    pub drive: D,
    pub clock: C,
    pub transport: T,
    status: Status,
    state: State,
    torques: TorqueChecker,
    violations: ViolationLog,
    feedback: Feedback,
    last_good: [f64; 2],
    miss_run: u64,
    safe_stop: Option<(u64, SafeStopCause)>,
    /// Flags for the next state, gathered while handling the current tick.
    next_flags: u32,
    /// A live injection waiting for its tick (one at a time; the supervisor sends the next only
    /// after this one's INJECTED or INJECT_REFUSED).
    pending_inject: Option<InjectCommand>,
    send_failures: u64,
    /// The tick at which a STOP (or the stop flag) was first seen: braking to rest from there.
    stop_tick: Option<u64>,
    /// That stop came while safe-stopped: its braking was the safe-stop's.
    stop_in_safe_stop: bool,
    shut_down: bool,
}

impl<D: Drive, C: Clock, T: PlantTransport> PlantEndpoint<D, C, T> {
    /// `status` carries role, pid, version and the real-time flags in effect (set up before
    /// READY, never in the START lead).
    pub fn new(cfg: PlantConfig, drive: D, clock: C, transport: T, status: Status) -> Self {
        PlantEndpoint {
            cfg,
            drive,
            clock,
            transport,
            status,
            state: State::default(),
            torques: TorqueChecker::new(0),
            violations: ViolationLog::default(),
            feedback: Feedback::default(),
            last_good: [0.0, 0.0],
            miss_run: 0,
            safe_stop: None,
            next_flags: 0,
            pending_inject: None,
            send_failures: 0,
            stop_tick: None,
            stop_in_safe_stop: false,
            shut_down: false,
        }
    }

    fn beat(&mut self, ph: u32) {
        self.status.phase = ph;
        self.status.beat += 1;
        self.status.t_ns = self.clock.now_ns();
        if !self.transport.send_status(&self.status) {
            self.send_failures += 1;
        }
    }

    fn violation(&mut self, v: Violation, tick: Option<u64>, example: Example) {
        let mut b = Broken::default();
        b.add(v);
        let now = self.clock.now_ns();
        self.violations.record(b, tick, now, example);
    }

    /// Announces READY every [`timing::READY_BEAT_NS`] until a valid START arrives (`Some`), or a
    /// STOP or the stop flag ends it (`None`). A START with t_0 too far from now or N = 0 is
    /// counted as a violation and ignored.
    pub fn wait_start(&mut self, stop: &AtomicBool) -> Option<Start> {
        self.wait_start_until(stop, u64::MAX).ok()
    }

    /// [`wait_start`](Self::wait_start) bounded: no START by `until_ns` (the clock's time) is
    /// [`NoStart::TimedOut`]. The drive's watchdog is fed at every beat.
    pub fn wait_start_until(&mut self, stop: &AtomicBool, until_ns: u64) -> Result<Start, NoStart> {
        loop {
            self.beat(phase::READY);
            let now = self.clock.now_ns();
            self.drive.tick_time(now);
            self.drive.keep_alive();
            if stop.load(Ordering::Relaxed) {
                return Err(NoStart::Stopped);
            }
            for _ in 0..DRAIN_MAX {
                let Some(c) = self.transport.recv_command() else { break };
                match c.kind {
                    command_kind::START => {
                        if let Some(s) = self.accept_start(&c) {
                            return Ok(s);
                        }
                    }
                    command_kind::STOP => return Err(NoStart::Stopped),
                    command_kind::SAFE_STOP => {}
                    _ => self.violation(Violation::CommandUnknownKind, None, Example::Command(c)),
                }
            }
            let now = self.clock.now_ns();
            if now >= until_ns {
                return Err(NoStart::TimedOut);
            }
            self.clock.sleep_until_ns(now + timing::READY_BEAT_NS);
        }
    }

    /// The START lead: sleeps until t_0 in beats of [`timing::READY_BEAT_NS`], feeding the
    /// drive's watchdog at each (a lead may be up to [`timing::START_MAX_LEAD_NS`], twenty times
    /// an ODrive's usual 50 ms `watchdog_timeout`).
    fn lead(&mut self, t0_ns: u64) {
        loop {
            let now = self.clock.now_ns();
            self.drive.tick_time(now);
            self.drive.keep_alive();
            if now >= t0_ns {
                return;
            }
            self.clock.sleep_until_ns(t0_ns.min(now + timing::READY_BEAT_NS));
        }
    }

    fn accept_start(&mut self, c: &Command) -> Option<Start> {
        let now = self.clock.now_ns();
        let late = c.t0_ns.saturating_add(self.cfg.h_ns) < now;
        let ok_time = self.cfg.lockstep || (!late && c.t0_ns <= now.saturating_add(timing::START_MAX_LEAD_NS));
        // every tick's nominal time t_0 + k·h, k ≤ N, must fit a u64 (untrusted input: an
        // overflow there would panic, or wrap, on the tick path)
        let fits = c.ticks.checked_mul(self.cfg.h_ns).and_then(|d| d.checked_add(c.t0_ns)).is_some();
        if c.ticks == 0 || !ok_time || !fits {
            self.violation(Violation::CommandBadStart, None, Example::Command(*c));
            if late && !self.cfg.lockstep {
                // said in every READY beat from now on, so the run ends named, not as a silence
                self.status.detail = detail::START_LATE;
            }
            return None;
        }
        if self.status.detail == detail::START_LATE {
            self.status.detail = detail::NONE;
        }
        Some(Start { t0_ns: c.t0_ns, ticks: c.ticks })
    }

    fn engage(&mut self, k: u64, cause: SafeStopCause) {
        if let SafeStopCause::DriveFault(f) = cause {
            // one owner of the stop: the drive hears of every fault, its own or found here
            self.drive.fault_found(f);
        }
        if self.safe_stop.is_none() {
            self.safe_stop = Some((k, cause));
            self.status.detail = match cause {
                SafeStopCause::Commanded => detail::COMMANDED,
                SafeStopCause::Watchdog => detail::WATCHDOG,
                SafeStopCause::DriveFault(f) => detail::DRIVE_FAULT_BASE | u32::from(f.code),
                SafeStopCause::PeerViolation(_) => detail::PEER_VIOLATION,
            };
        } else if let SafeStopCause::DriveFault(f) = cause {
            // a drive that fails while already safe-stopped (e.g. braking after the watchdog)
            // must still be named: its code outranks the first cause in the status, while the
            // safe-stop keeps its first tick and cause
            if self.status.detail & detail::DRIVE_FAULT_BASE == 0 {
                self.status.detail = detail::DRIVE_FAULT_BASE | u32::from(f.code);
            }
        }
    }

    /// Runs ticks 0…N−1 and publishes the final state N, or, after a STOP, brakes to rest and
    /// publishes FINAL|STOPPED then. Never panics on what a peer sends; returns what happened.
    pub fn run(&mut self, start: Start, stop: &AtomicBool) -> Summary {
        self.torques = TorqueChecker::new(start.ticks);
        self.state = State::default();
        let (own0, ipc0) = crate::alloc_count::allocations();
        let beat_every = (timing::HEARTBEAT_PERIOD_NS / self.cfg.h_ns.max(1)).max(1);
        let brake_ticks = (timing::STOP_BRAKE_MAX_NS / self.cfg.h_ns.max(1)).max(1);
        let h_s = self.cfg.h_s;
        if !self.cfg.lockstep {
            self.lead(start.t0_ns);
        }
        self.beat(phase::RUNNING);
        let mut k = 0u64;
        loop {
            let t_nom = if self.cfg.lockstep { 0 } else { start.t0_ns + k * self.cfg.h_ns };
            if !self.cfg.lockstep {
                self.transport.arm_deadline(t_nom + self.cfg.deadline_ns);
                self.clock.sleep_until_ns(t_nom);
            }
            let t_wake = self.clock.now_ns();
            let stopped = self.take_commands(k) | stop.load(Ordering::Relaxed);
            if stopped && self.stop_tick.is_none() && k < start.ticks {
                self.stop_tick = Some(k);
                // a STOP during a safe-stop (Ctrl-C, the supervisor's death) keeps its braking:
                // to rest, or to the bound counted from the safe-stop's first tick
                self.stop_in_safe_stop = self.safe_stop.is_some();
            }
            let t_s = k as f64 * h_s;
            let inject_flag = self.take_injection(k, start.ticks);
            // what a drive read is judged before it can reach a state: a NaN or absurd value
            // is a drive fault (safe-stop; the last good feedback is published)
            self.drive.tick_time(t_wake);
            match self.drive.read(k, t_s).and_then(|f| judge_feedback(&f).map_or(Ok(f), Err)) {
                Ok(f) => self.feedback = f,
                Err(fault) => {
                    self.next_flags |= state_flags::DRIVE_FAULT;
                    self.engage(k, SafeStopCause::DriveFault(fault));
                }
            }
            self.fill_state(k, t_nom, t_wake, t_s);
            self.next_flags |= inject_flag;
            // a stop brakes: FINAL|STOPPED once the robot is at rest (as this state says) or
            // the braking's bound is reached, never at the STOP itself while it moves
            let stop_done = self.stop_done(k, brake_ticks);
            let last = k >= start.ticks || stop_done;
            if last {
                self.state.flags |= state_flags::FINAL;
                if self.stop_tick.is_some() && k < start.ticks {
                    self.state.flags |= state_flags::STOPPED;
                }
            } else if self.stop_tick.is_some() {
                self.state.flags |= state_flags::STOPPING;
            }
            self.publish_state();
            if last {
                break;
            }
            let (tau, rejected) = self.take_torque(k, t_nom);
            self.integrate(k, t_s, tau, rejected);
            if self.safe_stop.is_none() && self.miss_run >= self.cfg.watchdog_ticks {
                // the controller is gone or hopeless: protect the robot without waiting for orders
                self.engage(k, SafeStopCause::Watchdog);
            }
            k += 1;
            if k.is_multiple_of(beat_every) {
                self.status.last_seq = k;
                let (own, ipc) = crate::alloc_count::allocations();
                (self.status.loop_allocations, self.status.loop_allocations_ipc) = (own - own0, ipc - ipc0);
                self.beat(if self.safe_stop.is_some() { phase::SAFE_STOP } else { phase::RUNNING });
            }
        }
        self.status.last_seq = k;
        let (own, ipc) = crate::alloc_count::allocations();
        (self.status.loop_allocations, self.status.loop_allocations_ipc) = (own - own0, ipc - ipc0);
        // the bound counts from the first tick that braked: the safe-stop's, or the STOP's
        let first_brake = [self.stop_tick, self.safe_stop.map(|s| s.0)].into_iter().flatten().min().unwrap_or(k);
        let until = first_brake.saturating_add(brake_ticks).max(k);
        let brake = self.brake_after_final(start, k, until);
        self.beat(phase::DONE);
        self.shutdown();
        Summary {
            ticks_run: k,
            stopped_early: self.stop_tick.is_some(),
            stop: self.stop_tick.map(|from_tick| StopBrake {
                from_tick,
                final_tick: k,
                after_final_ticks: brake.0,
                at_rest: brake.1,
            }),
            brake_after_final_ticks: brake.0,
            at_rest_at_end: brake.1,
            safe_stop: self.safe_stop,
            misses: self.state.misses_total,
            rejected: self.state.rejected_total,
            late: self.state.late_total,
            violations: self.violations,
            send_failures: self.send_failures,
            loop_allocations: (self.status.loop_allocations, self.status.loop_allocations_ipc),
        }
    }

    fn publish_state(&mut self) {
        self.state.t_publish_ns = self.clock.now_ns();
        if !self.transport.send_state(&self.state) {
            // one retry at once; a state that cannot be sent is counted and reported
            self.send_failures += 1;
            // a safe-stop's cause (a drive's fault code) outranks the note of a failed send
            if !self.transport.send_state(&self.state) && self.safe_stop.is_none() {
                self.status.detail = detail::SEND_RETRIED;
            }
        }
    }

    /// Calls the drive's shutdown once (also on early exits, through Drop of the process).
    pub fn shutdown(&mut self) {
        if !self.shut_down {
            self.shut_down = true;
            self.drive.shutdown();
        }
    }

    /// The status the endpoint sends (for a process that must report a failure itself).
    pub fn status(&self) -> &Status {
        &self.status
    }

    #[inline]
    fn fill_state(&mut self, k: u64, t_nominal: u64, t_wake: u64, t_s: f64) {
        // taken apart with no `..`: a field added to the feedback does not compile until the
        // state says where it goes
        let Feedback { x_m, y_m, xdot_mps, ydot_mps, theta_rad, u_mps, r_radps, disturbance } = self.feedback;
        let s = &mut self.state;
        s.seq = k;
        s.t_nominal_ns = t_nominal;
        s.t_wake_ns = t_wake;
        s.t_s = t_s;
        (s.x_m, s.y_m, s.xdot_mps, s.ydot_mps, s.theta_rad) = (x_m, y_m, xdot_mps, ydot_mps, theta_rad);
        (s.u_mps, s.r_radps, s.disturbance) = (u_mps, r_radps, disturbance);
        s.flags = self.next_flags;
        self.next_flags = 0;
        if self.safe_stop.is_some() {
            s.flags |= state_flags::SAFE_STOP;
            if self.drive.at_rest() {
                s.flags |= state_flags::AT_REST;
            }
        } else if self.drive.at_rest() {
            s.flags |= state_flags::AT_REST;
        }
        // sticky: the report and the supervisor see what made the plant stop on every state
        if let Some((_, cause)) = self.safe_stop {
            match cause {
                SafeStopCause::DriveFault(_) => s.flags |= state_flags::DRIVE_FAULT,
                SafeStopCause::PeerViolation(_) => s.flags |= state_flags::PEER_VIOLATION,
                _ => {}
            }
        }
    }

    /// τ_k: at the deadline (real-time) or as soon as it arrives (lockstep). Returns the torque
    /// to apply (None: miss) and whether a τ_k arrived but was rejected.
    fn take_torque(&mut self, k: u64, t_nom: u64) -> (Option<[f64; 2]>, bool) {
        if self.braking() {
            // ignored by design while braking: neither late nor rejected, but still checked
            for _ in 0..DRAIN_MAX {
                let Some(t) = self.transport.recv_torque() else { break };
                self.screen(&t, k);
            }
            return (None, false);
        }
        if self.cfg.lockstep {
            let t_begin = self.clock.now_ns();
            let give_up = t_begin.saturating_add(self.cfg.lockstep_timeout_ns);
            let spin_until = t_begin.saturating_add(self.cfg.spin_ns).min(give_up);
            loop {
                if let Some(r) = self.drain_torques(k) {
                    return r;
                }
                let now = self.clock.now_ns();
                if now >= give_up || self.braking() {
                    return (None, false);
                }
                if now < spin_until {
                    // the controller's notify costs it one atomic while we spin: its event
                    // stays pending, so a later fallback wait returns at once and re-checks
                    core::hint::spin_loop();
                    continue;
                }
                self.transport.wait_torque((give_up - now).min(20_000_000));
            }
        }
        // τ_k is taken as soon as it arrives, at the latest at t_k + D: the plant wakes once, on
        // the torque event, not again at the deadline
        let deadline = t_nom + self.cfg.deadline_ns;
        loop {
            if let Some(r) = self.drain_torques(k) {
                return r;
            }
            if self.clock.now_ns() >= deadline {
                return (None, false);
            }
            self.transport.wait_torque_until(deadline);
        }
    }

    /// Checks one torque against the contract; a violation safe-stops the plant. Returns true if
    /// the torque may be used.
    fn screen(&mut self, t: &Torque, k: u64) -> bool {
        let now = self.clock.now_ns();
        let b = self.torques.check(t, Some(k), now);
        if b.is_empty() {
            return true;
        }
        self.violations.record(b, Some(t.seq), now, Example::Torque(*t));
        if let Some(v) = b.iter().next() {
            self.engage(k, SafeStopCause::PeerViolation(v));
        }
        false
    }

    /// Takes every torque waiting. Some once τ_k was seen: valid → Some(τ), invalid → None with
    /// rejected = true. Older seqs are late: discarded, never applied to a later step.
    fn drain_torques(&mut self, k: u64) -> Option<(Option<[f64; 2]>, bool)> {
        let mut found = None;
        for _ in 0..DRAIN_MAX {
            let Some(t) = self.transport.recv_torque() else { break };
            if !self.screen(&t, k) {
                continue;
            }
            if t.seq == k {
                found = Some(if self.valid(&t) {
                    (Some([t.tau_l_nm, t.tau_r_nm]), false)
                } else {
                    self.state.rejected_total += 1;
                    (None, true)
                });
            } else {
                self.state.late_total += 1;
            }
        }
        if self.braking() {
            return Some((None, false));
        }
        found
    }

    #[inline]
    fn valid(&self, t: &Torque) -> bool {
        let m = self.cfg.max_torque_nm;
        t.tau_l_nm.is_finite() && t.tau_r_nm.is_finite() && t.tau_l_nm.abs() <= m && t.tau_r_nm.abs() <= m
    }

    /// Applies tick k: the torque, or the miss policy, or the brake.
    #[inline]
    fn integrate(&mut self, k: u64, t_s: f64, tau: Option<[f64; 2]>, rejected: bool) {
        let t_start = self.clock.now_ns();
        let applied = if self.braking() {
            self.drive.safe_stop(k, t_s)
        } else {
            let wheel = match tau {
                Some(w) => {
                    self.miss_run = 0;
                    self.last_good = w;
                    w
                }
                None => {
                    self.miss_run += 1;
                    self.state.misses_total += 1;
                    self.next_flags |= state_flags::PREV_MISSED;
                    if rejected {
                        self.next_flags |= state_flags::PREV_REJECTED;
                    }
                    match self.cfg.miss_policy {
                        MissPolicy::Warn | MissPolicy::Hold => self.last_good,
                        MissPolicy::Zero => [0.0, 0.0],
                    }
                }
            };
            self.drive.write(k, t_s, wheel)
        };
        if applied.saturated {
            self.state.saturated_total += 1;
        }
        // what the drive says it applied goes into the next state: judged like its feedback
        // (a non-finite torque is a drive fault, and the state carries zero, never the NaN)
        // (the supervisor's state check allows the same: the scenario's largest torque)
        let max_nm = self.cfg.max_torque_nm * (1.0 + 1e-9);
        let wrong = applied.wheel_nm.iter().find_map(|&t| invalid::how(t, max_nm));
        let applied_ok = wrong.is_none();
        if let Some(how) = wrong {
            let fault = DriveFault {
                code: fault_code(
                    WHOLE_DRIVE,
                    fault_kind::FEEDBACK_INVALID,
                    invalid::detail(invalid::APPLIED_TORQUE, how),
                ),
                what: invalid::what(how),
            };
            self.next_flags |= state_flags::DRIVE_FAULT;
            self.engage(k, SafeStopCause::DriveFault(fault));
        }
        self.state.prev_applied_wheel_nm = if applied_ok { applied.wheel_nm } else { [0.0; 2] };
        self.state.prev_step_ns = self.clock.now_ns().saturating_sub(t_start);
    }
}

impl<D: Drive, C: Clock, T: PlantTransport> Drop for PlantEndpoint<D, C, T> {
    fn drop(&mut self) {
        self.shutdown();
    }
}
