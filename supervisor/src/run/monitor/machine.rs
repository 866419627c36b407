//! The run's rules as one state machine: what the supervisor does about what it sees, period by
//! period, from START to the end. It owns every decision — when SAFE_STOP and STOP are sent
//! (each once), which cause brought the rig down first, how long each wait lasts — and no I/O:
//! the shell in [`super`] observes the peers, feeds an [`Obs`] in and carries out the [`Step`]
//! that comes out. Time is what the observation says, so every path is a unit test on a
//! virtual clock ([`tests`](self)).
//!
//! Phases: Running → SafeStopping (a cause: the robot brakes, ≤ [`timing::AT_REST_WAIT_NS`])
//! → Stopping (STOP sent, ≤ [`timing::STOP_WAIT_NS`] for the FINAL state) → Ended. Every phase
//! after Running is bounded, a lost plant ends the run from any phase, and a second
//! SIGINT/SIGTERM ends it at once: no wait is unbounded.

use contract::timing;
use verdict::catalogue::ev;

/// What brought the rig down.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// A peer broke the contract (a refused message).
    ContractViolation,
    /// The plant's drive failed (a state flagged DRIVE_FAULT).
    DriveFault,
    /// `escalate_after` consecutive misses (miss policy hold or zero).
    Deadline,
    ControllerLost,
    PlantLost,
    /// SIGINT or SIGTERM.
    Interrupted,
}

impl Cause {
    pub fn name(self) -> &'static str {
        match self {
            Cause::ContractViolation => ev::CONTRACT_VIOLATION,
            Cause::DriveFault => ev::DRIVE_FAULT,
            Cause::Deadline => ev::DEADLINE,
            Cause::ControllerLost => ev::CONTROLLER_LOST,
            Cause::PlantLost => ev::PLANT_LOST,
            Cause::Interrupted => ev::INTERRUPTED,
        }
    }
}

/// How the run came to its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The plant's FINAL state arrived and was accepted.
    Final,
    /// The plant's FINAL state broke the contract: the run ends on it, as the violation it is.
    FinalRefused,
    /// The plant is gone: exited, its node dead or vanished, or silent.
    PlantGone,
    /// STOP was sent and no FINAL state came within the wait.
    NoFinalAfterStop,
    /// A second SIGINT/SIGTERM: ended at once, with what was known.
    SecondInterrupt,
    /// SIGINT/SIGTERM before the run started.
    InterruptedConnecting,
}

impl Ending {
    pub fn name(self) -> &'static str {
        match self {
            Ending::Final => "final state",
            Ending::FinalRefused => "final state refused (it broke the contract)",
            Ending::PlantGone => "the plant is gone",
            Ending::NoFinalAfterStop => "no final state within the wait after STOP",
            Ending::SecondInterrupt => "a second SIGINT/SIGTERM (at once)",
            Ending::InterruptedConnecting => "interrupted while connecting",
        }
    }
}

/// How a peer was found gone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gone {
    Exited,
    NodeDead,
    Silent,
}

/// What the shell saw of one peer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PeerObs {
    /// The process exited (a child reaped), or, for an attached plant, its node vanished.
    pub exited: bool,
    /// iceoryx2 lists its node as dead.
    pub node_dead: bool,
    /// When its last sign of life arrived [ns]: the controller's heartbeat change, the
    /// plant's newest accepted state (0: none yet).
    pub last_sign_ns: u64,
}

/// One period's observation (after draining every message waiting).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Obs {
    pub now_ns: u64,
    /// A FINAL state was accepted.
    pub final_accepted: bool,
    /// A state flagged FINAL was refused by the checks.
    pub final_refused: bool,
    /// At least one contract violation so far.
    pub violation: bool,
    /// The newest accepted state is flagged DRIVE_FAULT.
    pub drive_fault: bool,
    /// Consecutive misses, as the states report them.
    pub miss_run: u64,
    /// The newest accepted state is flagged AT_REST.
    pub at_rest: bool,
    pub controller: PeerObs,
    /// The supervisor itself holds the controller stopped (a `stall` injection): its silence
    /// is expected.
    pub controller_stalled_by_us: bool,
    pub plant: PeerObs,
    /// SIGINT/SIGTERM received so far.
    pub interrupts: u32,
}

/// What the shell must do after a step. Commands are sent in the order safe-stop, stop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Step {
    pub safe_stop: bool,
    pub stop: bool,
    /// Causes noted in this step (each cause is noted once per run), in order.
    pub noted: [Option<Cause>; 6],
    /// How the peer of a noted ControllerLost / PlantLost was found gone.
    pub controller_gone: Option<Gone>,
    pub plant_gone: Option<Gone>,
}

impl Step {
    fn note(&mut self, c: Cause) {
        if let Some(slot) = self.noted.iter_mut().find(|s| s.is_none()) {
            *slot = Some(c);
        }
    }
    pub fn noted(&self) -> impl Iterator<Item = Cause> + '_ {
        self.noted.iter().flatten().copied()
    }
}

/// The end of a run, as the report reads it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RunEnd {
    pub ending: Ending,
    pub at_ns: u64,
    /// Every cause, in the order noted, with when [ns].
    pub causes: Vec<(Cause, u64)>,
}

impl RunEnd {
    /// The cause the report leads with: the first one, except that a run of misses followed
    /// by a lost peer is the loss (the misses were its symptom). An interrupt never hides a
    /// cause that came before it.
    pub fn primary(&self) -> Option<Cause> {
        let first = self.causes.first().map(|c| c.0)?;
        let later_loss =
            self.causes.iter().map(|c| c.0).find(|c| matches!(c, Cause::ControllerLost | Cause::PlantLost));
        Some(match (first, later_loss) {
            (Cause::Deadline, Some(loss)) => loss,
            _ => first,
        })
    }
    pub fn has(&self, c: Cause) -> bool {
        self.causes.iter().any(|x| x.0 == c)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Running,
    SafeStopping { since_ns: u64 },
    Stopping { since_ns: u64 },
    Ended,
}

/// The settings the rules need.
#[derive(Debug, Clone, Copy)]
pub struct Rules {
    pub lockstep: bool,
    /// Consecutive misses that fail the run; None: miss policy warn (count only).
    pub escalate_after: Option<u64>,
    /// START's t_0: a plant silent since START is lost too.
    pub t0_ns: u64,
}

/// The supervisor's run, from START on.
pub struct Monitor {
    pub rules: Rules,
    phase: Phase,
    causes: Vec<(Cause, u64)>,
    safe_stop_sent_ns: Option<u64>,
    stop_sent_ns: Option<u64>,
    end: Option<RunEnd>,
}

impl Monitor {
    pub fn new(rules: Rules) -> Self {
        Monitor {
            rules,
            phase: Phase::Running,
            causes: Vec::new(),
            safe_stop_sent_ns: None,
            stop_sent_ns: None,
            end: None,
        }
    }

    /// A run that was interrupted before START: ended, with its one cause.
    pub fn interrupted_connecting(now_ns: u64) -> RunEnd {
        RunEnd { ending: Ending::InterruptedConnecting, at_ns: now_ns, causes: vec![(Cause::Interrupted, now_ns)] }
    }

    #[cfg(test)]
    pub fn phase(&self) -> Phase {
        self.phase
    }
    pub fn end(&self) -> Option<&RunEnd> {
        self.end.as_ref()
    }
    pub fn safe_stop_sent_ns(&self) -> Option<u64> {
        self.safe_stop_sent_ns
    }
    fn has(&self, c: Cause) -> bool {
        self.causes.iter().any(|x| x.0 == c)
    }

    fn stop_wait_ns(&self) -> u64 {
        timing::STOP_WAIT_NS + if self.rules.lockstep { timing::LOCKSTEP_TORQUE_TIMEOUT_NS } else { 0 }
    }

    fn note(&mut self, c: Cause, now: u64, step: &mut Step) {
        if !self.has(c) {
            self.causes.push((c, now));
            step.note(c);
        }
    }

    fn safe_stop(&mut self, now: u64, step: &mut Step) {
        if self.phase == Phase::Running {
            self.safe_stop_sent_ns = Some(now);
            self.phase = Phase::SafeStopping { since_ns: now };
            step.safe_stop = true;
        }
    }

    fn stop(&mut self, now: u64, step: &mut Step) {
        if self.stop_sent_ns.is_none() {
            self.stop_sent_ns = Some(now);
            step.stop = true;
        }
        if !matches!(self.phase, Phase::Stopping { .. } | Phase::Ended) {
            self.phase = Phase::Stopping { since_ns: now };
        }
    }

    fn finish(&mut self, ending: Ending, now: u64, step: &mut Step) {
        // every peer still running hears STOP once, whichever way the run ends
        self.stop(now, step);
        self.phase = Phase::Ended;
        self.end = Some(RunEnd { ending, at_ns: now, causes: self.causes.clone() });
    }

    fn gone(&self, p: &PeerObs, silent_after_ns: u64, now: u64) -> Option<Gone> {
        if p.exited {
            Some(Gone::Exited)
        } else if p.node_dead {
            Some(Gone::NodeDead)
        } else if p.last_sign_ns > 0 && now > p.last_sign_ns.saturating_add(silent_after_ns) {
            Some(Gone::Silent)
        } else {
            None
        }
    }

    /// One period: the rules in their order of precedence. Returns what to send.
    pub fn step(&mut self, o: &Obs) -> Step {
        let mut step = Step::default();
        let now = o.now_ns;
        if self.phase == Phase::Ended {
            return step;
        }
        if o.interrupts >= 2 {
            self.note(Cause::Interrupted, now, &mut step);
            self.finish(Ending::SecondInterrupt, now, &mut step);
            return step;
        }
        if o.final_accepted {
            self.finish(Ending::Final, now, &mut step);
            return step;
        }
        if o.final_refused {
            self.note(Cause::ContractViolation, now, &mut step);
            self.finish(Ending::FinalRefused, now, &mut step);
            return step;
        }
        // the plant, in every phase: exited, dead, or (real time) silent since its last state
        // or since t_0 (lockstep has no rate to be silent against; its phases are bounded)
        let plant = PeerObs { last_sign_ns: o.plant.last_sign_ns.max(self.rules.t0_ns), ..o.plant };
        let plant_silence = if self.rules.lockstep { u64::MAX } else { timing::NO_STATE_LIMIT_NS };
        if let Some(g) = self.gone(&plant, plant_silence, now) {
            self.note(Cause::PlantLost, now, &mut step);
            step.plant_gone = Some(g);
            self.finish(Ending::PlantGone, now, &mut step);
            return step;
        }
        if o.interrupts >= 1 && !self.has(Cause::Interrupted) {
            // the operator's STOP: the plant ends on it with a FINAL state, within the wait
            self.note(Cause::Interrupted, now, &mut step);
            self.stop(now, &mut step);
        }
        if o.violation && !self.has(Cause::ContractViolation) {
            self.note(Cause::ContractViolation, now, &mut step);
            self.safe_stop(now, &mut step);
        }
        if o.drive_fault && !self.has(Cause::DriveFault) {
            self.note(Cause::DriveFault, now, &mut step);
            self.safe_stop(now, &mut step);
        }
        // a controller that ends after STOP ends on the FINAL state: not a loss
        if !matches!(self.phase, Phase::Stopping { .. }) && !self.has(Cause::ControllerLost) {
            let silence = if o.controller_stalled_by_us { u64::MAX } else { timing::HEARTBEAT_SILENCE_NS };
            if let Some(g) = self.gone(&o.controller, silence, now) {
                self.note(Cause::ControllerLost, now, &mut step);
                step.controller_gone = Some(g);
                self.safe_stop(now, &mut step);
            }
        }
        if let (Phase::Running, Some(n)) = (self.phase, self.rules.escalate_after) {
            if o.miss_run >= n {
                self.note(Cause::Deadline, now, &mut step);
                self.safe_stop(now, &mut step);
            }
        }
        match self.phase {
            Phase::SafeStopping { since_ns } if o.at_rest || now > since_ns + timing::AT_REST_WAIT_NS => {
                self.stop(now, &mut step);
            }
            Phase::Stopping { since_ns } if now > since_ns + self.stop_wait_ns() => {
                self.finish(Ending::NoFinalAfterStop, now, &mut step);
            }
            _ => {}
        }
        step
    }
}

#[cfg(test)]
#[path = "machine_tests.rs"]
mod tests;
