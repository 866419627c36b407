//! The Monitor on a virtual clock: each path of a run, period by period, with no process, no
//! sleep and no wall clock. Times are in ms from START's t_0 (at 1 s on the virtual clock).

use super::*;

const T0: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

fn rules() -> Rules {
    Rules { lockstep: false, escalate_after: Some(5), t0_ns: T0 }
}

/// A run in progress: both peers alive, states arriving.
struct Sim {
    m: Monitor,
    o: Obs,
    safe_stops: Vec<u64>,
    stops: Vec<u64>,
    noted: Vec<Cause>,
    gone: Vec<(Cause, Gone)>,
}

impl Sim {
    fn new(r: Rules) -> Self {
        let o = Obs {
            now_ns: T0,
            plant: PeerObs { last_sign_ns: T0, ..Default::default() },
            controller: PeerObs { last_sign_ns: T0, ..Default::default() },
            ..Default::default()
        };
        Sim { m: Monitor::new(r), o, safe_stops: vec![], stops: vec![], noted: vec![], gone: vec![] }
    }
    /// Advances the clock by `ms`, one 1 ms period at a time; each period the live peers show
    /// a sign of life (a state, a heartbeat) unless told otherwise.
    fn run_ms(&mut self, ms: u64, plant_alive: bool, controller_alive: bool) {
        for _ in 0..ms {
            if self.m.end().is_some() {
                return;
            }
            self.o.now_ns += MS;
            if plant_alive {
                self.o.plant.last_sign_ns = self.o.now_ns;
            }
            if controller_alive {
                self.o.controller.last_sign_ns = self.o.now_ns;
            }
            self.step();
        }
    }
    fn step(&mut self) {
        let s = self.m.step(&self.o);
        let t = (self.o.now_ns - T0) / MS;
        if s.safe_stop {
            self.safe_stops.push(t);
        }
        if s.stop {
            self.stops.push(t);
        }
        self.noted.extend(s.noted());
        if let Some(g) = s.controller_gone {
            self.gone.push((Cause::ControllerLost, g));
        }
        if let Some(g) = s.plant_gone {
            self.gone.push((Cause::PlantLost, g));
        }
    }
    fn ended(&self) -> (Ending, u64, Option<Cause>) {
        let e = self.m.end().expect("the run ended");
        (e.ending, (e.at_ns - T0) / MS, e.primary())
    }
}

#[test]
fn a_clean_run_ends_on_the_final_state_with_no_cause() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    assert!(s.m.end().is_none() && s.safe_stops.is_empty() && s.stops.is_empty());
    s.o.final_accepted = true;
    s.run_ms(1, true, true);
    assert_eq!(s.ended(), (Ending::Final, 101, None));
    assert_eq!(s.stops, [101], "STOP once at the end, for any peer still up");
    s.run_ms(10, true, true);
    assert_eq!(s.stops, [101], "nothing after the end");
}

#[test]
fn the_controller_exiting_safe_stops_then_stops_when_at_rest() {
    let mut s = Sim::new(rules());
    s.run_ms(50, true, true);
    s.o.controller.exited = true;
    s.run_ms(1, true, false);
    assert_eq!(s.safe_stops, [51]);
    assert_eq!(s.gone, [(Cause::ControllerLost, Gone::Exited)]);
    s.run_ms(300, true, false);
    assert!(s.stops.is_empty(), "braking: no STOP before rest");
    s.o.at_rest = true;
    s.run_ms(1, true, false);
    assert_eq!(s.stops, [352]);
    s.o.final_accepted = true;
    s.run_ms(1, true, false);
    assert_eq!(s.ended(), (Ending::Final, 353, Some(Cause::ControllerLost)));
    assert_eq!(s.stops, [352], "STOP sent once");
}

#[test]
fn a_dead_controller_node_is_a_loss() {
    let mut s = Sim::new(rules());
    s.run_ms(10, true, true);
    s.o.controller.node_dead = true;
    s.run_ms(1, true, true);
    assert_eq!(s.gone, [(Cause::ControllerLost, Gone::NodeDead)]);
    assert_eq!(s.safe_stops, [11]);
}

#[test]
fn a_silent_controller_heartbeat_is_a_loss_after_one_second_and_not_before() {
    // also the lost link to a remote controller: its heartbeat, carried by the gateway, stops
    let mut s = Sim::new(rules());
    s.run_ms(10, true, true);
    s.run_ms(timing::HEARTBEAT_SILENCE_NS / MS, true, false);
    assert!(s.gone.is_empty(), "silent for exactly the limit: not yet");
    s.run_ms(1, true, false);
    assert_eq!(s.gone, [(Cause::ControllerLost, Gone::Silent)]);
    assert_eq!(s.safe_stops, [1011]);
}

#[test]
fn a_controller_the_supervisor_stalls_is_not_silent() {
    let mut s = Sim::new(rules());
    s.o.controller_stalled_by_us = true;
    s.run_ms(3000, true, false);
    assert!(s.gone.is_empty() && s.safe_stops.is_empty());
}

#[test]
fn a_lost_plant_ends_the_run_at_once_in_each_way() {
    for (how, gone) in [("exited", Gone::Exited), ("dead", Gone::NodeDead), ("silent", Gone::Silent)] {
        let mut s = Sim::new(rules());
        s.run_ms(20, true, true);
        match how {
            "exited" => s.o.plant.exited = true,
            "dead" => s.o.plant.node_dead = true,
            _ => {}
        }
        if how == "silent" {
            s.run_ms(timing::NO_STATE_LIMIT_NS / MS + 1, false, true);
        } else {
            s.run_ms(1, false, true);
        }
        let (ending, _, primary) = s.ended();
        assert_eq!((ending, primary), (Ending::PlantGone, Some(Cause::PlantLost)), "{how}");
        assert_eq!(s.gone, [(Cause::PlantLost, gone)], "{how}");
        assert_eq!(s.stops.len(), 1, "{how}: STOP once");
        assert!(s.safe_stops.is_empty(), "{how}: nothing to brake");
    }
}

#[test]
fn a_plant_silent_since_start_is_lost_and_lockstep_has_no_silence() {
    let mut s = Sim::new(rules());
    s.o.plant.last_sign_ns = 0;
    s.run_ms(timing::NO_STATE_LIMIT_NS / MS + 1, false, true);
    assert_eq!(s.ended().0, Ending::PlantGone);
    let mut s = Sim::new(Rules { lockstep: true, ..rules() });
    s.run_ms(10_000, false, true);
    assert!(s.m.end().is_none(), "lockstep: a slow plant is not a lost one");
}

#[test]
fn escalation_after_n_misses_and_not_with_warn() {
    let mut s = Sim::new(rules());
    s.run_ms(10, true, true);
    s.o.miss_run = 4;
    s.run_ms(1, true, true);
    assert!(s.safe_stops.is_empty());
    s.o.miss_run = 5;
    s.run_ms(1, true, true);
    assert_eq!((s.safe_stops.as_slice(), s.noted.as_slice()), (&[12][..], &[Cause::Deadline][..]));
    let mut s = Sim::new(Rules { escalate_after: None, ..rules() });
    s.o.miss_run = 1000;
    s.run_ms(10, true, true);
    assert!(s.safe_stops.is_empty() && s.noted.is_empty());
}

#[test]
fn misses_then_a_lost_controller_report_the_loss() {
    let mut s = Sim::new(rules());
    s.o.miss_run = 5;
    s.run_ms(1, true, true);
    s.o.controller.exited = true;
    s.run_ms(1, true, false);
    s.o.final_accepted = true;
    s.run_ms(1, true, false);
    assert_eq!(s.noted, [Cause::Deadline, Cause::ControllerLost]);
    assert_eq!(s.ended().2, Some(Cause::ControllerLost), "the misses were the loss's symptom");
    assert_eq!(s.safe_stops, [1], "SAFE_STOP once");
}

#[test]
fn a_contract_violation_and_a_drive_fault_each_safe_stop() {
    for (violation, cause) in [(true, Cause::ContractViolation), (false, Cause::DriveFault)] {
        let mut s = Sim::new(rules());
        s.run_ms(30, true, true);
        s.o.violation = violation;
        s.o.drive_fault = !violation;
        s.run_ms(1, true, true);
        assert_eq!(s.safe_stops, [31]);
        s.run_ms(timing::AT_REST_WAIT_NS / MS, true, true);
        assert!(s.stops.is_empty(), "braking up to the wait");
        s.run_ms(1, true, true);
        assert_eq!(s.stops, [31 + timing::AT_REST_WAIT_NS / MS + 1], "STOP when the wait is over");
        s.o.final_accepted = true;
        s.run_ms(1, true, true);
        assert_eq!(s.ended().2, Some(cause));
    }
}

/// The first cause is kept; SAFE_STOP goes out once and its wait is not restarted by a second
/// cause (the old monitor restarted the 2 s wait on escalation and on a controller loss).
#[test]
fn a_second_cause_during_safe_stop_keeps_the_first_and_its_wait() {
    let mut s = Sim::new(rules());
    s.run_ms(10, true, true);
    s.o.drive_fault = true;
    s.run_ms(1, true, true);
    s.run_ms(500, true, true);
    s.o.violation = true;
    s.o.miss_run = 50;
    s.o.controller.exited = true;
    s.run_ms(1, true, false);
    assert_eq!(s.safe_stops, [11]);
    assert_eq!(s.noted, [Cause::DriveFault, Cause::ContractViolation, Cause::ControllerLost]);
    s.run_ms(timing::AT_REST_WAIT_NS / MS, true, false);
    assert_eq!(s.stops, [11 + timing::AT_REST_WAIT_NS / MS + 1], "the wait counts from the first SAFE_STOP");
    s.o.final_accepted = true;
    s.run_ms(1, true, false);
    assert_eq!(s.ended().2, Some(Cause::DriveFault));
}

/// The hang of the hostile bus: a violation safe-stops, the controller ends (on a FINAL the
/// supervisor refused, so it never came), then the attached plant exits. The run ends there.
#[test]
fn after_a_loss_the_plant_leaving_still_ends_the_run() {
    let mut s = Sim::new(rules());
    s.run_ms(1500, true, true);
    s.o.violation = true;
    s.run_ms(1, true, true);
    s.o.controller.exited = true;
    s.run_ms(300, true, false);
    s.o.plant.exited = true;
    s.run_ms(1, false, false);
    assert_eq!(s.ended(), (Ending::PlantGone, 1802, Some(Cause::ContractViolation)));
}

#[test]
fn after_a_loss_a_plant_that_stays_but_says_nothing_ends_the_run_in_bounded_time() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    s.o.controller.exited = true;
    s.run_ms(1, true, false);
    // the plant publishes nothing more and never exits
    s.run_ms(60_000, false, false);
    let (ending, at_ms, primary) = s.ended();
    assert_eq!((ending, primary), (Ending::PlantGone, Some(Cause::ControllerLost)));
    assert!(at_ms <= 101 + timing::NO_STATE_LIMIT_NS / MS + 1, "ended at {at_ms} ms");
}

#[test]
fn a_plant_that_keeps_publishing_but_ignores_stop_is_left_after_the_wait() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    s.o.violation = true;
    s.run_ms(1, true, true);
    s.run_ms(60_000, true, true);
    let (ending, at_ms, _) = s.ended();
    assert_eq!(ending, Ending::NoFinalAfterStop);
    let stop_at = 101 + timing::AT_REST_WAIT_NS / MS + 1;
    assert_eq!(s.stops, [stop_at]);
    assert_eq!(at_ms, stop_at + timing::STOP_WAIT_NS / MS + 1);
}

#[test]
fn a_refused_final_state_ends_the_run_as_a_violation() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    s.o.final_refused = true;
    s.o.violation = true;
    s.run_ms(1, true, true);
    assert_eq!(s.ended(), (Ending::FinalRefused, 101, Some(Cause::ContractViolation)));
}

#[test]
fn sigint_stops_and_ends_within_the_wait_in_every_phase() {
    // (phase before the signal, what set it up)
    for phase in ["running", "safe-stopping", "after a loss"] {
        let mut s = Sim::new(rules());
        s.run_ms(100, true, true);
        match phase {
            "safe-stopping" => s.o.drive_fault = true,
            "after a loss" => s.o.controller.exited = true,
            _ => {}
        }
        s.run_ms(10, true, phase != "after a loss");
        s.o.interrupts = 1;
        s.run_ms(1, true, phase != "after a loss");
        assert_eq!(s.stops, [111], "{phase}: STOP at the signal");
        assert!(s.noted.contains(&Cause::Interrupted));
        // a plant that never answers STOP: the wait is the bound
        s.run_ms(60_000, true, false);
        let (ending, at_ms, _) = s.ended();
        assert_eq!((ending, at_ms), (Ending::NoFinalAfterStop, 111 + timing::STOP_WAIT_NS / MS + 1), "{phase}");
    }
}

#[test]
fn sigint_then_the_final_state_ends_the_run_interrupted() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    s.o.interrupts = 1;
    s.run_ms(1, true, true);
    s.o.final_accepted = true;
    s.run_ms(1, true, true);
    let e = s.m.end().unwrap();
    assert_eq!((e.ending, e.primary()), (Ending::Final, Some(Cause::Interrupted)));
    assert!(s.safe_stops.is_empty(), "STOP, not SAFE_STOP");
}

#[test]
fn a_second_sigint_ends_at_once() {
    let mut s = Sim::new(rules());
    s.run_ms(100, true, true);
    s.o.interrupts = 1;
    s.run_ms(5, true, true);
    s.o.interrupts = 2;
    s.run_ms(1, true, true);
    assert_eq!(s.ended().0, Ending::SecondInterrupt);
    assert_eq!(s.ended().1, 106);
    assert_eq!(s.stops, [101], "STOP once");
    // two signals before any period: ends at once, STOP sent
    let mut s = Sim::new(rules());
    s.o.interrupts = 2;
    s.run_ms(1, true, true);
    assert_eq!((s.ended().0, s.stops.as_slice()), (Ending::SecondInterrupt, &[1][..]));
}

#[test]
fn a_controller_exiting_after_stop_is_not_a_loss() {
    let mut s = Sim::new(rules());
    s.run_ms(10, true, true);
    s.o.interrupts = 1;
    s.run_ms(1, true, true);
    s.o.controller.exited = true;
    s.run_ms(5, true, false);
    assert!(!s.noted.contains(&Cause::ControllerLost));
}

#[test]
fn lockstep_waits_longer_for_the_final_state() {
    let mut s = Sim::new(Rules { lockstep: true, ..rules() });
    s.o.interrupts = 1;
    s.run_ms(1, true, true);
    s.run_ms(timing::STOP_WAIT_NS / MS + 1, true, true);
    assert!(s.m.end().is_none(), "a lockstep tick may wait for its torque");
    s.run_ms(timing::LOCKSTEP_TORQUE_TIMEOUT_NS / MS, true, true);
    assert_eq!(s.ended().0, Ending::NoFinalAfterStop);
}

/// Whatever happens, in whatever order, the run ends within the bounds, SAFE_STOP and STOP go
/// out at most once each, and the first cause noted is the first in the end's list.
#[test]
fn every_sequence_of_events_ends_within_the_bound() {
    use proptest::prelude::*;
    let events = proptest::collection::vec((0u8..8, 1u64..3000), 1..8);
    proptest!(ProptestConfig::with_cases(256), |(evs in events, lockstep in any::<bool>())| {
        let mut s = Sim::new(Rules { lockstep, ..rules() });
        let (mut plant_alive, mut ctrl_alive) = (true, true);
        for (e, after_ms) in evs {
            s.run_ms(after_ms, plant_alive, ctrl_alive);
            match e {
                0 => s.o.violation = true,
                1 => s.o.drive_fault = true,
                2 => s.o.miss_run = 100,
                3 => { s.o.controller.exited = true; ctrl_alive = false }
                4 => plant_alive = false,
                5 => s.o.interrupts += 1,
                6 => s.o.at_rest = true,
                _ => ctrl_alive = false,
            }
        }
        // then nothing more happens: no FINAL ever comes, the plant keeps publishing
        let bound_ms = (timing::AT_REST_WAIT_NS + timing::STOP_WAIT_NS + timing::LOCKSTEP_TORQUE_TIMEOUT_NS
            + timing::NO_STATE_LIMIT_NS + timing::HEARTBEAT_SILENCE_NS) / MS + 2;
        let before = s.o.now_ns;
        let any_cause = s.o.violation || s.o.drive_fault || s.o.miss_run > 0 || s.o.interrupts > 0
            || !ctrl_alive || !plant_alive;
        s.run_ms(bound_ms, plant_alive, ctrl_alive);
        prop_assert!(s.safe_stops.len() <= 1 && s.stops.len() <= 1);
        if any_cause && !(lockstep && !plant_alive && s.noted.is_empty()) {
            let e = s.m.end();
            prop_assert!(e.is_some(), "no end {bound_ms} ms after the last event: {:?}", s.m.phase());
            prop_assert!(e.unwrap().at_ns <= before + bound_ms * MS);
            prop_assert_eq!(e.unwrap().causes.first().map(|c| c.0), s.noted.first().copied());
        }
    });
}
