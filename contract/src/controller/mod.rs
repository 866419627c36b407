//! The controller endpoint: every controller-side rule of the contract in one state machine,
//! over a [`ControlLaw`] that turns a state into wheel torques. The twin of the plant endpoint
//! ([`crate::endpoint`]): controller-proc is this endpoint plus `common`'s controllers; a
//! controller of your own is this endpoint plus your law.
//!
//! The rules it owns (docs/contract.md, "What a controller must do"): READY beats until START;
//! START gives N (a state before it is answered all the same: across a link START may come
//! late); every state is checked with the supervisor's checks ([`crate::check`]) before
//! the law sees it — a state that breaks the contract is counted, reported in the status
//! (`detail::PEER_VIOLATION`) and never answered (the plant counts that tick as a miss); each
//! accepted state is answered once, with its seq; FINAL and STOP end the run, SAFE_STOP does not
//! (the plant ignores torques while it brakes); heartbeats; a plant silent for
//! [`timing::CONTROLLER_GIVE_UP_NS`] after START ends it too (a cut link brings no STOP). Clock
//! and transport are injected ([`io`]), so tests run it on a virtual clock.
//!
//! Two checks are left to the supervisor, which has the plant's clock: a state's timestamps may
//! be another host's (across `wmr-gateway` they are the plant's), so "not in the future" and
//! t_nominal = t_0 + k·h are not judged here; and a skipped tick is not a violation here (the
//! controller keeps only the newest state: a stalled controller skips ticks itself).

pub mod io;
#[cfg(test)]
mod tests;

pub use io::{ControllerTransport, IpcControllerTransport, StateWait};

use crate::check::{Example, RunShape, StateChecker, Violation, ViolationLog};
use crate::endpoint::Clock;
use crate::payload::{command_kind, detail, phase, state_flags, State, Status, Torque};
use crate::timing;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a control law gives for one state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawOutput {
    /// [τ_L, τ_R] at the wheels [N·m].
    pub wheel_nm: [f64; 2],
    /// The law's sliding variables (or any two diagnostics), recorded with the torque.
    pub sigma: [f64; 2],
    /// `torque_flags` bits the law sets (funnel clamp, non-finite input or internal).
    pub flags: u32,
}

/// A controller's law behind the endpoint. Called once per accepted state, on the tick path:
/// no allocation, no blocking I/O, no panic on any finite state.
pub trait ControlLaw {
    /// `Torque::controller_id` of its torques.
    fn id(&self) -> u32;
    /// The torque for state `s` (checked: finite, in range, in order). `None`: no torque for this
    /// state (a fault the law injects on purpose; the plant counts a miss).
    fn step(&mut self, s: &State) -> Option<LawOutput>;
}

/// The endpoint's settings.
#[derive(Debug, Clone, Copy)]
pub struct ControllerConfig {
    /// Period h [ns] (t_s = k·h is checked in every state).
    pub h_ns: u64,
    /// Largest |τ| a plant may apply (the state check's `state_absurd`).
    pub max_torque_nm: f64,
    /// Poll for the next state this long [ns] after each answer before blocking (0: block at
    /// once). Normal priority only, which the process enforces.
    pub spin_ns: u64,
    /// Poll for states instead of blocking (normal priority only).
    pub busy_poll: bool,
    /// After START, no state for this long ends the run.
    pub give_up_ns: u64,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    /// The plant's FINAL state (accepted).
    Final,
    /// STOP from the supervisor.
    Stopped,
    /// SIGINT/SIGTERM (the process's stop flag).
    Interrupted,
    /// No state for `give_up_ns` after START.
    PlantSilent,
}

impl Ending {
    /// Its name in words, for a terminal or a log.
    pub fn name(self) -> &'static str {
        match self {
            Ending::Final => "final state",
            Ending::Stopped => "stopped",
            Ending::Interrupted => "interrupted",
            Ending::PlantSilent => "plant silent",
        }
    }
}

/// What a run came to, for the process to print and exit on.
#[derive(Debug, Clone, Copy)]
pub struct ControllerSummary {
    pub ending: Ending,
    /// States answered with a torque.
    pub answered: u64,
    /// States and commands that broke the contract, by class.
    pub violations: ViolationLog,
    /// States that came before START (answered; their FINAL tick not judged).
    pub before_start: u64,
    /// Torques whose send failed.
    pub send_failures: u64,
    /// Heap allocations of our own / iceoryx2's since the first answer.
    pub loop_allocations: (u64, u64),
}

/// The state machine. Build with [`ControllerEndpoint::new`], then [`run`](Self::run).
pub struct ControllerEndpoint<L: ControlLaw, C: Clock, T: ControllerTransport> {
    pub cfg: ControllerConfig,
    pub law: L,
    pub clock: C,
    pub transport: T,
    status: Status,
    checker: Option<StateChecker>,
    /// The check of states that came before START (N unknown).
    provisional: Option<StateChecker>,
    violations: ViolationLog,
    answered: u64,
    before_start: u64,
    send_failures: u64,
    alloc0: Option<(u64, u64)>,
    spin_until_ns: u64,
}

impl<L: ControlLaw, C: Clock, T: ControllerTransport> ControllerEndpoint<L, C, T> {
    /// `status` carries role, pid, version and the real-time flags in effect.
    pub fn new(cfg: ControllerConfig, law: L, clock: C, transport: T, status: Status) -> Self {
        ControllerEndpoint {
            cfg,
            law,
            clock,
            transport,
            status,
            checker: None,
            provisional: None,
            violations: ViolationLog::default(),
            answered: 0,
            before_start: 0,
            send_failures: 0,
            alloc0: None,
            spin_until_ns: 0,
        }
    }

    /// The status the endpoint sends.
    pub fn status(&self) -> &Status {
        &self.status
    }

    fn beat(&mut self, ph: u32) {
        if let Some((own0, ipc0)) = self.alloc0 {
            let (own, ipc) = crate::alloc_count::allocations();
            (self.status.loop_allocations, self.status.loop_allocations_ipc) = (own - own0, ipc - ipc0);
        }
        self.status.phase = ph;
        self.status.beat += 1;
        self.status.t_ns = self.clock.now_ns();
        // a heartbeat that cannot be sent is the supervisor's to notice (silence)
        let _ = self.transport.send_status(&self.status);
    }

    fn refuse(&mut self, b: crate::check::Broken, tick: Option<u64>, example: Example) {
        let now = self.clock.now_ns();
        if self.violations.record(b, tick, now, example) {
            self.status.detail = detail::PEER_VIOLATION;
        }
    }

    /// The commands waiting (before START ahead of the states, so that START is known before
    /// the states it announces). Returns the ending a command brought, if any.
    fn commands(&mut self) -> Option<Ending> {
        while let Some(c) = self.transport.recv_command() {
            match c.kind {
                command_kind::START if c.ticks > 0 && self.checker.is_none() => {
                    let shape = RunShape {
                        ticks: c.ticks,
                        h_ns: self.cfg.h_ns,
                        t0_ns: None,
                        max_torque_nm: self.cfg.max_torque_nm,
                    };
                    self.checker = Some(StateChecker::new(shape));
                }
                command_kind::START => {
                    self.refuse(crate::check::Broken::only(Violation::CommandBadStart), None, Example::Command(c))
                }
                command_kind::STOP => return Some(Ending::Stopped),
                // SAFE_STOP is the plant's to carry out (it ignores torques while braking); an
                // INJECT is the plant's too
                command_kind::SAFE_STOP | command_kind::INJECT => {}
                _ => self.refuse(crate::check::Broken::only(Violation::CommandUnknownKind), None, Example::Command(c)),
            }
        }
        None
    }

    /// One state as it arrived at `t_receive`: checked, then answered once, or refused.
    fn state(&mut self, st: State, t_receive: u64) -> Option<Ending> {
        let known_n = self.checker.is_some();
        if !known_n {
            // a state before START: across a link START can come late or be lost (the far
            // side's routes settle after its READY came through), so the state is answered,
            // checked against a run of unknown length (its FINAL tick is judged once START
            // gives N)
            self.before_start += 1;
            let shape = RunShape {
                ticks: u64::MAX / 2,
                h_ns: self.cfg.h_ns,
                t0_ns: None,
                max_torque_nm: self.cfg.max_torque_nm,
            };
            self.provisional.get_or_insert_with(|| StateChecker::new(shape));
        }
        let checker = self.checker.as_mut().or(self.provisional.as_mut())?;
        // the timestamps may be another host's clock: no "future" check here (see the module)
        let mut broken = checker.check(&st, u64::MAX);
        broken.remove(Violation::StateSeqGap);
        if !known_n {
            broken.remove(Violation::FinalWrongTick);
        }
        if !broken.is_empty() {
            self.refuse(broken, Some(st.seq), Example::State(st));
            return None;
        }
        if st.flags & state_flags::FINAL != 0 {
            return Some(Ending::Final);
        }
        if self.alloc0.is_none() {
            self.alloc0 = Some(crate::alloc_count::allocations());
        }
        if let Some(out) = self.law.step(&st) {
            let tq = Torque {
                seq: st.seq,
                tau_l_nm: out.wheel_nm[0],
                tau_r_nm: out.wheel_nm[1],
                t_receive_ns: t_receive,
                t_send_ns: self.clock.now_ns(),
                sigma: out.sigma,
                flags: out.flags,
                controller_id: self.law.id(),
            };
            if !self.transport.send_torque(&tq) {
                self.send_failures += 1;
            }
        }
        self.answered += 1;
        self.status.last_seq = st.seq;
        self.spin_until_ns = self.clock.now_ns().saturating_add(self.cfg.spin_ns);
        None
    }

    /// Runs until FINAL, STOP, the stop flag, or a plant silent after START.
    pub fn run(&mut self, stop: &AtomicBool) -> ControllerSummary {
        self.beat(phase::READY);
        let mut last_beat = self.clock.now_ns();
        let mut last_state = last_beat;
        let mut last_seq: Option<u64> = None;
        let ending = loop {
            if stop.load(Ordering::Relaxed) {
                break Ending::Interrupted;
            }
            if self.cfg.busy_poll || self.clock.now_ns() < self.spin_until_ns {
                // opt-in, normal priority only: the plant's notify stays pending meanwhile
                core::hint::spin_loop();
            } else {
                self.transport.wait_state(timing::CONTROLLER_WAIT_NS);
            }
            // before START, commands first (START gives N before the states it announces);
            // once running, after the answer: the command poll stays off the loop's path
            let running = self.checker.is_some();
            if !running {
                if let Some(e) = self.commands() {
                    break e;
                }
            }
            let now = self.clock.now_ns();
            if let Some(st) = self.transport.recv_state() {
                last_state = now;
                // a state more than one tick past the last one: this controller fell behind (it
                // was not scheduled for ticks), and a STOP may have come meanwhile — commands
                // first then, so nothing is answered after it (on time, the poll stays after)
                let behind = last_seq.is_some_and(|l: u64| st.seq > l.saturating_add(1));
                last_seq = Some(st.seq);
                if running && behind {
                    if let Some(e) = self.commands() {
                        break e;
                    }
                }
                if let Some(e) = self.state(st, now) {
                    break e;
                }
            }
            if running {
                if let Some(e) = self.commands() {
                    break e;
                }
            }
            if self.checker.is_some() && now > last_state.saturating_add(self.cfg.give_up_ns) {
                break Ending::PlantSilent;
            }
            if now.saturating_sub(last_beat) >= timing::HEARTBEAT_PERIOD_NS {
                last_beat = now;
                self.beat(if self.answered > 0 { phase::RUNNING } else { phase::READY });
            }
        };
        self.beat(phase::DONE);
        ControllerSummary {
            ending,
            answered: self.answered,
            violations: self.violations,
            before_start: self.before_start,
            send_failures: self.send_failures,
            loop_allocations: (self.status.loop_allocations, self.status.loop_allocations_ipc),
        }
    }
}
