//! The link to a remote controller, as the run sees it: the plant-side `wmr-gateway` prints
//! every link event (a refused handshake, an access-control denial, a second peer refused, a
//! peer connected or gone, a sample its checks refused) and its final summary as JSON lines on
//! stdout. A reader thread takes them: each event goes to `run.mcap` `/wmr/events` (kept until
//! the recording starts, if it came before) and into the report's `link` section. Knocking on
//! the link never changes the run's outcome: who was kept out is reported, and the run goes on.

use crate::output::mcap::Tap;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::BufRead;
use std::sync::{Arc, Mutex};
use verdict::catalogue::ev;

/// Events the report lists in full (all are counted).
const EVENTS_LISTED: usize = 64;

/// One event as the gateway printed it.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct LinkEvent {
    pub event: String,
    pub t_ns: u64,
    pub detail: String,
}

/// The gateway's summary, the part the report shows.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
pub struct GatewaySummary {
    pub security: String,
    pub certificate: Option<(String, String)>,
    pub peers: Vec<serde_json::Value>,
    pub handshakes_refused: u64,
    pub access_denied: u64,
    pub second_peers_refused: u64,
    pub events_dropped: u64,
    pub refused: BTreeMap<String, u64>,
    pub wrong_direction: u64,
    pub dropped_full: u64,
}

/// The report's `link` section.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LinkReport {
    /// mutual_tls or insecure_plaintext.
    pub security: String,
    pub endpoint: String,
    /// The plant side's own certificate: (name, SHA-256).
    pub certificate: Option<(String, String)>,
    /// Every peer that was connected: its Zenoh id, the name of its certificate, the link, and
    /// the SHA-256 of the certificate the bench issued to that name.
    pub peers: Vec<serde_json::Value>,
    /// Kept out: TLS handshakes refused, access-control denials, second peers refused.
    pub handshakes_refused: u64,
    pub access_denied: u64,
    pub second_peers_refused: u64,
    /// Samples of the connected peer the gateway refused, by reason (envelope, gw_seq jump),
    /// and those of a kind that side does not send.
    pub samples_refused: BTreeMap<String, u64>,
    pub wrong_direction: u64,
    /// The first events, in order, with their time after t_0 [s] (negative: before START).
    pub events: Vec<EventAt>,
    pub events_total: u64,
    /// False if the gateway ended without its summary (it was killed): the counts are those of
    /// the events seen.
    pub summary_received: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct EventAt {
    pub event: String,
    pub at_s: f64,
    pub detail: String,
}

/// A short detail for the recording (it keeps 48 bytes): an access-control denial by what was
/// denied, the rest as said.
fn short(e: &LinkEvent) -> String {
    match e.detail.split_once(" is unauthorized to ") {
        Some((_, what)) => what.to_string(),
        None => e.detail.clone(),
    }
}

fn static_kind(event: &str) -> &'static str {
    match event {
        "handshake_refused" => ev::LINK_HANDSHAKE_REFUSED,
        "access_denied" => ev::LINK_ACCESS_DENIED,
        "second_peer_refused" => ev::LINK_SECOND_PEER_REFUSED,
        "peer_connected" => ev::LINK_PEER_CONNECTED,
        "peer_disconnected" => ev::LINK_PEER_DISCONNECTED,
        "sample_refused" => ev::LINK_SAMPLE_REFUSED,
        _ => ev::LINK_EVENT,
    }
}

#[derive(Default)]
struct Shared {
    tap: Option<Tap>,
    /// Events seen before the recording started.
    pending: Vec<LinkEvent>,
}

/// The reader of one gateway's stdout.
pub struct LinkWatch {
    shared: Arc<Mutex<Shared>>,
    reader: std::thread::JoinHandle<(Vec<LinkEvent>, u64, Option<GatewaySummary>)>,
}

impl LinkWatch {
    pub fn start(out: std::process::ChildStdout) -> LinkWatch {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let s2 = shared.clone();
        let reader = std::thread::spawn(move || {
            let (mut events, mut total, mut summary) = (Vec::new(), 0u64, None);
            for line in std::io::BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if let Ok(e) = serde_json::from_str::<LinkEvent>(&line) {
                    total += 1;
                    let mut g = s2.lock().unwrap_or_else(|p| p.into_inner());
                    match &g.tap {
                        Some(t) => t.event(e.t_ns, static_kind(&e.event), &short(&e)),
                        None if g.pending.len() < EVENTS_LISTED => g.pending.push(e.clone()),
                        None => {}
                    }
                    if events.len() < EVENTS_LISTED {
                        events.push(e);
                    }
                } else if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                    summary = serde_json::from_value(v["summary"].clone()).ok();
                }
            }
            (events, total, summary)
        });
        LinkWatch { shared, reader }
    }

    /// The recording has started: what came before goes in now, the rest as it comes.
    pub fn record_into(&self, tap: Tap) {
        let mut g = self.shared.lock().unwrap_or_else(|p| p.into_inner());
        for e in g.pending.drain(..) {
            tap.event(e.t_ns, static_kind(&e.event), &short(&e));
        }
        g.tap = Some(tap);
    }

    /// After the gateway was reaped (its stdout closed): the report's section.
    pub fn finish(self, endpoint: &str, t0_ns: u64) -> LinkReport {
        self.shared.lock().unwrap_or_else(|p| p.into_inner()).tap = None;
        let (events, total, summary) = self.reader.join().unwrap_or_default();
        let count = |kind: &str| events.iter().filter(|e| e.event == kind).count() as u64;
        let at = |ns: u64| (ns as f64 - t0_ns as f64) / 1e9;
        let mut r = LinkReport {
            endpoint: endpoint.to_string(),
            events: events
                .iter()
                .map(|e| EventAt { event: e.event.clone(), at_s: at(e.t_ns), detail: e.detail.clone() })
                .collect(),
            events_total: total,
            summary_received: summary.is_some(),
            ..Default::default()
        };
        match summary {
            Some(s) => {
                r.security = s.security;
                r.certificate = s.certificate;
                r.peers = s.peers;
                (r.handshakes_refused, r.access_denied, r.second_peers_refused) =
                    (s.handshakes_refused, s.access_denied, s.second_peers_refused);
                r.samples_refused = s.refused;
                r.wrong_direction = s.wrong_direction;
            }
            None => {
                r.security = "unknown (the gateway ended without its summary)".to_string();
                (r.handshakes_refused, r.access_denied, r.second_peers_refused) =
                    (count("handshake_refused"), count("access_denied"), count("second_peer_refused"));
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_denial_is_recorded_by_what_was_denied() {
        let e = LinkEvent {
            event: "access_denied".into(),
            t_ns: 5,
            detail:
                "ab on Interface(v)+CertCommonName(wmr-controller-side) is unauthorized to Put (ingress) on wmr/r/state"
                    .into(),
        };
        assert_eq!(short(&e), "Put (ingress) on wmr/r/state");
        assert_eq!(static_kind(&e.event), "link_access_denied");
    }
}
