//! Collect: IPC messages → validated samples. Every field of every message a peer sends is
//! untrusted: each state, torque and status passes the contract's checks (`contract::check`)
//! before it is used, and one that breaks a rule is counted as a contract violation, with its
//! first tick and a copy as the example, and never used. Nothing a peer sends indexes, sizes or
//! allocates anything here: slots are sized from the scenario, and a seq is only used after the
//! checks bound it to [0, N]. Nothing is kept per tick for the whole run: each accepted state
//! and torque goes through the tick join into the online analysis ([`crate::run::analyse`]).

use crate::run::analyse::Analysis;
use crate::run::join::{TickJoin, JOIN_LAG};
use contract::check::{Broken, Example, RunShape, StateChecker, StatusChecker, TorqueChecker, Violation, ViolationLog};
use contract::{ipc, state_flags, State, Status, Torque};
use verdict::catalogue::ev;

/// Latest status of a peer, and when its heartbeat last changed.
#[derive(Default, Clone, Copy)]
pub struct Seen {
    pub status: Option<Status>,
    pub last_beat_ns: u64,
    /// The first drive-fault detail the peer's statuses carried (kept even if a later status,
    /// or the lack of a final one, would lose it).
    pub drive_fault_detail: Option<u32>,
}

impl Seen {
    /// Before START: statuses are read for READY and the contract version only (a mismatch is a
    /// configuration error, reported as such).
    pub fn note(&mut self, s: Status, now_ns: u64) {
        if self.status.is_none_or(|o| o.beat != s.beat) {
            self.last_beat_ns = now_ns;
        }
        if s.detail & contract::detail::DRIVE_FAULT_BASE != 0 && self.drive_fault_detail.is_none() {
            self.drive_fault_detail = Some(s.detail);
        }
        self.status = Some(s);
    }
}

/// Messages received and used, per kind: received = used + violating, always.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Tally {
    pub received: u64,
    pub used: u64,
    pub violating: u64,
}

impl Tally {
    fn count(&mut self, used: bool) {
        self.received += 1;
        if used {
            self.used += 1;
        } else {
            self.violating += 1;
        }
    }
}

/// States (and then torques) taken per turn of [`Collected::drain`]: well below the join's lag.
pub const DRAIN_TURN: usize = 64;
/// States (and torques) one drain reads at most: the monitor's whole buffer, so a period
/// empties it when the peers keep to the contract (at 100 000 lockstep ticks/s a 1 ms period
/// brings ~100).
pub const DRAIN_MAX: usize = contract::names::MONITOR_BUFFER;
/// Statuses of each peer one drain reads at most (a status is a heartbeat: 10 a second).
pub const STATUS_DRAIN_MAX: usize = 64;
/// Drive samples one drain reads at most (a bridge sends one per axis every 10 ticks).
pub const DRIVE_DRAIN_MAX: usize = 1024;
const _: () = assert!((DRAIN_TURN as u64) * 2 < crate::run::join::JOIN_LAG);

/// What the supervisor accepted and refused, and the online analysis of the accepted.
pub struct Collected {
    /// State k, torque k and state k+1 joined, tick by tick, into `analysis`.
    pub join: TickJoin,
    pub analysis: Analysis,
    pub final_state: Option<State>,
    /// A state flagged FINAL that broke the contract (the run ends on it, as the violation).
    pub final_refused: Option<State>,
    pub last_state: Option<State>,
    /// When the last state arrived here [ns].
    pub last_state_ns: u64,
    pub first_state_ns: u64,
    /// t_publish of the newest state / t_send of the newest torque (the peers' own clocks are
    /// CLOCK_MONOTONIC like ours, so detection latencies are exact).
    pub last_state_published_ns: u64,
    pub last_torque_sent_ns: u64,
    /// `controller_id` of the newest valid torque (0 before the first).
    pub controller_id: u32,
    /// Current run of consecutive misses, as the states report them.
    pub miss_run: u64,
    pub violations: ViolationLog,
    pub state_tally: Tally,
    pub torque_tally: Tally,
    pub status_tally: Tally,
    pub plant: Seen,
    pub controller: Seen,
    /// The recording's tap: every message used is handed on (never blocks).
    pub tap: Option<crate::output::mcap::Tap>,
    /// `report.partial.json`, while the run goes (removed once report.json is written).
    pub partial: Option<crate::output::partial::Partial>,
    /// Live injections: requested, in flight, applied at the tick a state names.
    pub live: crate::run::live::Live,
    /// What the plant's drives measured (a drive bridge's `wmr/drive` samples).
    pub drives: crate::run::drives::Drives,
    pub drive_tally: Tally,
    /// States the monitor itself lost (its buffer overflowed while it was held up).
    pub overruns: crate::run::overrun::Overruns,
    shape: RunShape,
    state_check: StateChecker,
    torque_check: TorqueChecker,
    plant_check: StatusChecker,
    controller_check: StatusChecker,
}

impl Collected {
    /// Sized by the scenario (the analysis) and a fixed join window, never by a peer.
    pub fn new(shape: RunShape, plant: Seen, controller: Seen, analysis: Analysis) -> Self {
        let version = contract::spoken_version();
        Collected {
            join: TickJoin::new(JOIN_LAG),
            analysis,
            final_state: None,
            final_refused: None,
            last_state: None,
            last_state_ns: 0,
            first_state_ns: 0,
            last_state_published_ns: 0,
            last_torque_sent_ns: 0,
            controller_id: 0,
            miss_run: 0,
            violations: ViolationLog::default(),
            state_tally: Tally::default(),
            torque_tally: Tally::default(),
            status_tally: Tally::default(),
            plant,
            controller,
            tap: None,
            partial: None,
            live: crate::run::live::Live::default(),
            drives: crate::run::drives::Drives::new(shape.ticks),
            drive_tally: Tally::default(),
            overruns: Default::default(),
            shape,
            state_check: StateChecker::new(shape),
            torque_check: TorqueChecker::new(shape.ticks),
            plant_check: StatusChecker::new(contract::role::PLANT, version),
            controller_check: StatusChecker::new(contract::role::CONTROLLER, version),
        }
    }

    /// One state as it arrived at `now_ns`. Returns whether it was used.
    pub fn ingest_state(&mut self, s: State, now_ns: u64) -> bool {
        let mut broken = self.state_check.check(&s, now_ns);
        if broken == Broken::only(Violation::StateSeqGap) {
            // the monitor's own overflow is its overrun, not the plant's gap
            let prev = self.last_state.map_or(0, |l| l.seq);
            let accepted = (self.state_tally.used, self.first_state_ns);
            if self.overruns.excuse(&self.shape, prev, s.seq, now_ns, accepted) {
                broken.remove(Violation::StateSeqGap);
            }
        }
        let used = !self.violations.record(broken, Some(s.seq), now_ns, Example::State(s));
        self.state_tally.count(used);
        if !used {
            if s.flags & state_flags::FINAL != 0 && self.final_refused.is_none() {
                self.final_refused = Some(s);
            }
            return false;
        }
        if self.first_state_ns == 0 {
            self.first_state_ns = now_ns;
        }
        self.last_state_ns = now_ns;
        self.last_state_published_ns = s.t_publish_ns;
        self.last_state = Some(s);
        if s.flags & state_flags::PREV_MISSED != 0 {
            self.miss_run += 1;
        } else if s.flags & state_flags::SAFE_STOP == 0 {
            self.miss_run = 0;
        }
        if s.flags & (state_flags::INJECTED | state_flags::INJECT_REFUSED) != 0 {
            // the plant's answer to the INJECT in flight: its window opens at this tick, before
            // the join reaches it (the join lags JOIN_LAG states behind)
            let applied = s.flags & state_flags::INJECTED != 0;
            if let Some(spec) = self.live.ack(s.seq, s.t_s, applied) {
                self.analysis.open_window(spec);
            }
            if let Some(t) = &self.tap {
                let what = if applied { ev::INJECT_APPLIED } else { ev::INJECT_REFUSED };
                t.event(now_ns, what, &format!("at tick {} (t = {} s)", s.seq, s.t_s));
            }
        }
        // the checks bound seq to [0, N]; the join indexes only its own ring
        let analysis = &mut self.analysis;
        self.join.push_state(s, |j| analysis.tick(j));
        if s.flags & state_flags::FINAL != 0 {
            self.final_state = Some(s);
        }
        if let Some(t) = &self.tap {
            t.send(crate::output::mcap::Rec::State(s, now_ns));
        }
        true
    }

    /// One torque as it arrived at `now_ns`. Returns whether it was used.
    pub fn ingest_torque(&mut self, t: Torque, now_ns: u64) -> bool {
        // states and torques are drained separately, so a torque may overtake its state here:
        // "ahead" is the plant's check, which knows exactly what it published
        let broken = self.torque_check.check(&t, None, now_ns);
        let used = !self.violations.record(broken, Some(t.seq), now_ns, Example::Torque(t));
        self.torque_tally.count(used);
        if used {
            self.last_torque_sent_ns = self.last_torque_sent_ns.max(t.t_send_ns);
            self.controller_id = t.controller_id;
            self.join.push_torque(t);
            if let Some(tap) = &self.tap {
                tap.send(crate::output::mcap::Rec::Torque(t, now_ns));
            }
        }
        used
    }

    /// One status of the plant (`plant` true) or the controller. A repeat of the last status
    /// is neither counted nor used.
    pub fn ingest_status(&mut self, plant: bool, s: Status, now_ns: u64) -> bool {
        let (check, seen) = if plant {
            (&mut self.plant_check, &mut self.plant)
        } else {
            (&mut self.controller_check, &mut self.controller)
        };
        let Some(broken) = check.check(&s, now_ns) else { return false };
        let used = !self.violations.record(broken, Some(s.last_seq), now_ns, Example::Status(s));
        self.status_tally.count(used);
        if used {
            seen.note(s, now_ns);
            if let Some(t) = &self.tap {
                t.send(crate::output::mcap::Rec::Status { plant, status: s, seen_ns: now_ns });
            }
        }
        used
    }

    /// Drains every state and torque waiting, in turns of at most [`DRAIN_TURN`] of each: the
    /// tick join closes tick k once state k + [`crate::run::join::JOIN_LAG`] is in, so the
    /// torques (sent before the states that follow them) must never trail the states by that
    /// many. Draining all states first did, after a monitor stall of a few ms in a lockstep run
    /// at ~100 000 ticks/s (4 096 states queued): their torques were then "unjoined", and a
    /// replay of that run stepped its controller over states it could not know were answered.
    /// At most [`DRAIN_MAX`] of each a call: a peer that publishes as fast as this reads never
    /// keeps the monitor from the rest of its period (what is left is read next period).
    pub fn drain(&mut self, states: &ipc::Sub<State>, torques: &ipc::Sub<Torque>) {
        for _ in 0..DRAIN_MAX / DRAIN_TURN {
            let mut any = false;
            for _ in 0..DRAIN_TURN {
                let Some(s) = ipc::receive(states) else { break };
                self.ingest_state(s, contract::rt::now_ns());
                any = true;
            }
            for _ in 0..DRAIN_TURN {
                let Some(t) = ipc::receive(torques) else { break };
                self.ingest_torque(t, contract::rt::now_ns());
                any = true;
            }
            if !any {
                break;
            }
        }
        self.overruns.drained(contract::rt::now_ns());
    }

    /// Drains both status services, at most [`STATUS_DRAIN_MAX`] of each a call.
    pub fn drain_status(&mut self, plant: &ipc::Sub<Status>, controller: &ipc::Sub<Status>) {
        for (is_plant, sub) in [(true, plant), (false, controller)] {
            for _ in 0..STATUS_DRAIN_MAX {
                let Some(s) = ipc::receive(sub) else { break };
                self.ingest_status(is_plant, s, contract::rt::now_ns());
            }
        }
    }

    /// Drains the drive samples waiting (a plant without drives sends none).
    pub fn drain_drive(&mut self, sub: Option<&ipc::Sub<contract::telemetry::DriveSample>>) {
        let Some(sub) = sub else { return };
        for _ in 0..DRIVE_DRAIN_MAX {
            let Some(d) = ipc::receive(sub) else { break };
            let now = contract::rt::now_ns();
            let used = self.drives.ingest(d, now, &mut self.violations);
            self.drive_tally.count(used);
            if let (true, Some(t)) = (used, &self.tap) {
                t.send(crate::output::mcap::Rec::Drive(d, now));
            }
        }
    }

    /// Ticks integrated: those with a successor state (bounded by N: only checked states count).
    pub fn cycles(&self) -> u64 {
        match self.final_state {
            Some(f) => f.seq,
            None => self.join.newest_state().unwrap_or(0),
        }
    }

    /// The end of the run: joins the ticks still held and closes the analysis (idempotent).
    pub fn finish(&mut self) {
        let analysis = &mut self.analysis;
        self.join.finish(|j| analysis.tick(j));
        self.analysis.finish();
    }
}

#[cfg(test)]
#[path = "collect_tests.rs"]
mod tests;
