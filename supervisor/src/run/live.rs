//! Live injection: `supervisor inject --run-id ID "at=now kind=force px=20 for=0.5s"` from another
//! terminal into a running rig.
//!
//! The request travels to the run's supervisor on its inject service (`wmr/inject`). The
//! supervisor checks it (a request is a peer's message: its text is parsed, never trusted), turns
//! it into the contract's INJECT command for a tick — `at=now`: the newest state's tick plus a
//! lead; `at=T`: the tick of T — and sends it on the command service, one at a time. The plant
//! applies it at a tick boundary and flags that tick's state INJECTED (or the next state
//! INJECT_REFUSED); the supervisor records the tick it hit (report `live_injections`, an event in
//! run.mcap) and counts its effects in a window like a scheduled one. `supervisor simulate
//! --injections-from RUN_DIR` adds the applied ones at their ticks to reproduce the run.

use common::inject::{Inject, InjectKind};
use contract::{inject_kind, InjectCommand};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Ticks between the newest state and the tick an `at=now` request is sent for: room for the
/// command to reach the plant before that tick (20 ms at 1 kHz).
pub const NOW_LEAD_TICKS: u64 = 20;
/// A request sent for tick k that no state has acknowledged by state k + this many is recorded
/// as not acknowledged, and the next one goes out.
pub const ACK_TIMEOUT_TICKS: u64 = 2000;
/// Requests a run keeps (waiting, and done); more are refused and counted.
pub const MAX_LIVE: usize = 64;

/// One request as the report keeps it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LiveInjection {
    /// The text as it came.
    pub request: String,
    /// The tick it was sent for (None: not sent).
    pub requested_tick: Option<u64>,
    /// The tick whose state the plant flagged INJECTED.
    pub applied_tick: Option<u64>,
    /// The spec as applied (at_s = the applied tick's time), for `simulate --injections-from`.
    pub spec: Option<Inject>,
    /// applied, refused by the plant, not acknowledged, or invalid: why.
    pub outcome: String,
}

/// When a request wants its injection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum At {
    Now,
    Time(f64),
}

/// Parses a request: the `--inject` syntax with `at=now` allowed; physical kinds only (faults
/// stay scheduled: they are the controller's and the supervisor's, not the plant's).
pub fn parse(text: &str) -> Result<(At, Inject), String> {
    let mut now = false;
    let fixed: Vec<String> = text
        .split_whitespace()
        .map(|w| {
            if w == "at=now" {
                now = true;
                "at=0".to_string()
            } else {
                w.to_string()
            }
        })
        .collect();
    let i = Inject::parse(&fixed.join(" "))?;
    if i.kind.is_fault() {
        return Err(format!(
            "kind {:?} is a fault, not a physical injection: live injection takes force, slip, skid or payload \
             (schedule faults with --inject)",
            i.kind
        )
        .to_lowercase());
    }
    Ok((if now { At::Now } else { At::Time(i.at_s) }, i))
}

fn code_of(kind: InjectKind) -> u32 {
    match kind {
        InjectKind::Force => inject_kind::FORCE,
        InjectKind::Slip => inject_kind::SLIP,
        InjectKind::Skid => inject_kind::SKID,
        _ => inject_kind::PAYLOAD,
    }
}

/// The INJECT command of a physical spec for tick k.
pub fn command_of(spec: &Inject, k: u64) -> InjectCommand {
    InjectCommand {
        k,
        kind: code_of(spec.kind),
        for_s: spec.for_s,
        ramp_s: spec.ramp_s,
        values: spec.physical_values(),
    }
}

/// The supervisor's side: requests waiting, the one in flight, and what became of each.
#[derive(Default)]
pub struct Live {
    queue: VecDeque<(String, At, Inject)>,
    /// (index into `done`, tick sent for, spec).
    in_flight: Option<(usize, u64, Inject)>,
    pub done: Vec<LiveInjection>,
    /// Requests refused because the run already had MAX_LIVE.
    pub overflow: u64,
}

impl Live {
    /// A request's text (None: not UTF-8 or `len` out of range).
    pub fn request(&mut self, text: Option<&str>) {
        if self.done.len() + self.queue.len() >= MAX_LIVE {
            self.overflow += 1;
            return;
        }
        let Some(text) = text else {
            self.done.push(invalid("(not text)", "the request's text is not UTF-8 or its length is out of range"));
            return;
        };
        match parse(text) {
            Ok((at, spec)) => self.queue.push_back((text.to_string(), at, spec)),
            Err(e) => self.done.push(invalid(text, &e)),
        }
    }

    /// The next command to send, if none is in flight: (index of its record, the command).
    pub fn next_command(&mut self, newest_seq: u64, h_s: f64, ticks: u64) -> Option<InjectCommand> {
        if self.in_flight.is_some() {
            return None;
        }
        let (text, at, spec) = self.queue.pop_front()?;
        let soonest = newest_seq + NOW_LEAD_TICKS;
        let k = match at {
            At::Now => soonest,
            // a time already past goes out for the soonest tick (recorded as applied there)
            At::Time(t) => ((t / h_s).round().max(0.0) as u64).max(soonest),
        };
        let i = self.done.len();
        self.done.push(LiveInjection {
            request: text,
            requested_tick: Some(k),
            applied_tick: None,
            spec: None,
            outcome: String::new(),
        });
        if k >= ticks {
            self.done[i].outcome = format!("not sent: tick {k} is past the run's end (N = {ticks})");
            return None;
        }
        self.in_flight = Some((i, k, spec));
        Some(command_of(&spec, k))
    }

    /// A state flagged INJECTED or INJECT_REFUSED: resolves the request in flight. Returns the
    /// applied spec (its window opens at that tick).
    pub fn ack(&mut self, seq: u64, t_s: f64, applied: bool) -> Option<Inject> {
        let (i, _, mut spec) = self.in_flight.take()?;
        let d = &mut self.done[i];
        if applied {
            spec.at_s = t_s;
            d.applied_tick = Some(seq);
            d.spec = Some(spec);
            d.outcome = format!("applied from tick {seq} (t = {t_s} s)");
            Some(spec)
        } else {
            d.outcome = format!("refused by the plant (state {seq} flagged INJECT_REFUSED)");
            None
        }
    }

    /// A request in flight that no state acknowledged in time is given up.
    pub fn check_timeout(&mut self, newest_seq: u64) {
        if let Some((i, k, _)) = self.in_flight {
            if newest_seq > k + ACK_TIMEOUT_TICKS {
                self.done[i].outcome =
                    format!("not acknowledged: no state flagged INJECTED or INJECT_REFUSED by tick {newest_seq}");
                self.in_flight = None;
            }
        }
    }

    /// The end of the run: whatever is still waiting was never applied.
    pub fn finish(&mut self) {
        self.check_timeout(u64::MAX - ACK_TIMEOUT_TICKS - 1);
        if let Some((i, _, _)) = self.in_flight.take() {
            self.done[i].outcome = "not acknowledged before the run ended".into();
        }
        while let Some((text, _, _)) = self.queue.pop_front() {
            self.done.push(LiveInjection {
                request: text,
                requested_tick: None,
                applied_tick: None,
                spec: None,
                outcome: "not sent: the run ended first".into(),
            });
        }
    }
}

fn invalid(text: &str, why: &str) -> LiveInjection {
    LiveInjection {
        request: text.to_string(),
        requested_tick: None,
        applied_tick: None,
        spec: None,
        outcome: format!("invalid: {why}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_with_now_or_a_time_and_faults_are_refused() {
        let (at, i) = parse("at=now kind=force px=20 for=0.5s").unwrap();
        assert_eq!(at, At::Now);
        assert_eq!((i.kind, i.px_n, i.for_s), (InjectKind::Force, 20.0, Some(0.5)));
        assert_eq!(parse("at=3s kind=skid skid=0.2 for=1").unwrap().0, At::Time(3.0));
        assert!(parse("at=now kind=stall for=1").unwrap_err().contains("fault"));
        assert!(parse("at=now kind=bogus").is_err());
    }

    /// One in flight at a time; at=now goes out for the newest tick + the lead, a past time for
    /// the soonest tick; the ack names the tick and opens the spec there.
    #[test]
    fn one_in_flight_and_the_ack_records_the_tick() {
        let mut l = Live::default();
        l.request(Some("at=now kind=force px=20 for=0.5"));
        l.request(Some("at=0.001 kind=slip left=0.1 for=0.2"));
        l.request(Some("nonsense"));
        l.request(None);
        assert_eq!(l.done.len(), 2, "the two bad ones are recorded at once");
        let c = l.next_command(100, 1e-3, 10_000).unwrap();
        assert_eq!((c.k, c.kind, c.values), (100 + NOW_LEAD_TICKS, inject_kind::FORCE, [20.0, 0.0, 0.0]));
        assert!(l.next_command(101, 1e-3, 10_000).is_none(), "one at a time");
        let spec = l.ack(121, 0.121, true).unwrap();
        assert_eq!(spec.at_s, 0.121);
        let c = l.next_command(130, 1e-3, 10_000).unwrap();
        assert_eq!(c.k, 130 + NOW_LEAD_TICKS, "a time already past: the soonest tick");
        assert!(l.ack(150, 0.15, false).is_none());
        l.finish();
        let outcomes: Vec<_> = l.done.iter().map(|d| d.outcome.split(':').next().unwrap().to_string()).collect();
        assert_eq!(
            outcomes,
            vec![
                "invalid",
                "invalid",
                "applied from tick 121 (t = 0.121 s)",
                "refused by the plant (state 150 flagged INJECT_REFUSED)"
            ]
        );
    }

    #[test]
    fn an_unacknowledged_request_times_out_and_the_queue_is_bounded() {
        let mut l = Live::default();
        l.request(Some("at=now kind=force px=1 for=0.1"));
        l.next_command(0, 1e-3, 100_000).unwrap();
        l.check_timeout(NOW_LEAD_TICKS + ACK_TIMEOUT_TICKS + 1);
        assert!(l.done[0].outcome.starts_with("not acknowledged"));
        for _ in 0..MAX_LIVE + 5 {
            l.request(Some("at=now kind=force px=1 for=0.1"));
        }
        assert_eq!(l.overflow, 6);
    }
}
