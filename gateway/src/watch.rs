//! The link watched: who tried it and what was kept out. Zenoh refuses a handshake (no
//! certificate, one of another CA), an access-control denial and a second peer inside its own
//! runtime and says so only in its log, so the gateway installs a `tracing` layer that reads
//! exactly those records (by target and words, of the pinned Zenoh 1.10) and turns each into a
//! counted [`LinkEvent`]; a thread polls the session's links for the peer that is connected and
//! by which certificate. Events are printed as JSON lines on stdout, where the supervisor reads
//! them into `run.mcap` and the report. Nothing here touches the data path: the layer formats
//! into a fixed buffer, an access-control record only the first time its call site writes
//! (after that the call site tells what it is), and only a refusal (rare) allocates its detail.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::mpsc::SyncSender;
use std::sync::Arc;
use tracing::field::{Field, Visit};
use tracing_subscriber::layer::Context;
use tracing_subscriber::Layer;

/// What happened on the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// A TLS handshake failed: no certificate, one of another CA, not TLS at all.
    HandshakeRefused,
    /// Access control denied an authenticated peer something (a put or a subscription outside
    /// its role), or a certificate of the CA named no role.
    AccessDenied,
    /// A peer came while one was connected (`max_sessions` 1).
    SecondPeerRefused,
    PeerConnected,
    PeerDisconnected,
    /// A sample of an authenticated peer failed the gateway's own checks (envelope, direction,
    /// a `gw_seq` jump).
    SampleRefused,
}

/// One event, as printed (one JSON line: `{"event": …, "t_ns": …, "detail": …}`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinkEvent {
    pub event: EventKind,
    /// CLOCK_MONOTONIC of this host [ns].
    pub t_ns: u64,
    pub detail: String,
}

/// Every event counted, also those the bounded queue had to drop.
#[derive(Debug, Default)]
pub struct Counters {
    pub handshakes_refused: AtomicU64,
    pub access_denied: AtomicU64,
    pub second_peers_refused: AtomicU64,
    pub events_dropped: AtomicU64,
}

thread_local! {
    /// Zenoh's access control precomputes, for each key it meets, its decision for each of 9
    /// message kinds (`compute_keyexpr_cache`), one record per kind and per subject it holds
    /// for the peer (one subject per network interface of the link: 9 × k records on a host
    /// bound to k interfaces), in the same words as a decision on a real message. Every
    /// decision record after its "caching permissions" record, on the same thread, up to the
    /// next record of another kind (the message that asked for the cache, answered from it),
    /// is that precomputation and not a denial of anything.
    static PRECOMPUTING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// What one access-control record is. A record's kind is fixed by its call site in Zenoh (each
/// `tracing::trace!` has one format string), so it is read once per call site ([`Callsites`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AclRecord {
    /// "caching permissions for …": the precomputation starts.
    Caching,
    /// "X on S is (un)authorized to …": a decision (precomputed, or on a real message).
    Decision {
        denied: bool,
    },
    /// "Using cached result: X is (un)authorized …": a decision on a real message.
    Cached {
        denied: bool,
    },
    /// "… did not match any configured ACL subject": a certificate that names no role.
    NoSubject,
    Other,
}

fn acl_record(message: &str) -> AclRecord {
    if message.contains("caching permissions for") {
        AclRecord::Caching
    } else if message.starts_with("Using cached result:") {
        AclRecord::Cached { denied: message.contains(" is unauthorized to ") }
    } else if message.contains(" is unauthorized to ") || message.contains(" is authorized to ") {
        AclRecord::Decision { denied: message.contains(" is unauthorized to ") }
    } else if message.contains("did not match any configured ACL subject") {
        AclRecord::NoSubject
    } else {
        AclRecord::Other
    }
}

/// Whether an access-control record of kind `r` (on this thread, in order) denied a real
/// message. (A decision outside a precomputation — a message Zenoh found no cache for — is one
/// record per subject; with several subjects one may deny and the next allow. Zenoh 1.10 caches
/// every key our services use, so that path is not met in a run.)
fn acl_denial(r: AclRecord) -> bool {
    PRECOMPUTING.with(|pre| match r {
        AclRecord::Caching => {
            pre.set(true);
            false
        }
        AclRecord::Decision { .. } if pre.get() => false,
        AclRecord::Decision { denied } | AclRecord::Cached { denied } => {
            pre.set(false);
            denied
        }
        AclRecord::NoSubject => {
            pre.set(false);
            true
        }
        AclRecord::Other => {
            pre.set(false);
            false
        }
    })
}

/// The kind of record each access-control call site writes, learnt from its first record: the
/// records after it are told apart by the call site alone, never formatted. (Zenoh writes one
/// "authorized" record per message on the link's data path at TRACE.) A fixed table, filled
/// without a lock; a call site beyond it is read by its words each time.
struct Callsites {
    keys: [AtomicUsize; CALLSITES],
    kinds: [AtomicU8; CALLSITES],
}

const CALLSITES: usize = 64;

static ACL_CALLSITES: Callsites =
    Callsites { keys: [const { AtomicUsize::new(0) }; CALLSITES], kinds: [const { AtomicU8::new(0) }; CALLSITES] };

impl AclRecord {
    fn code(self) -> u8 {
        match self {
            AclRecord::Caching => 1,
            AclRecord::Decision { denied: false } => 2,
            AclRecord::Decision { denied: true } => 3,
            AclRecord::Cached { denied: false } => 4,
            AclRecord::Cached { denied: true } => 5,
            AclRecord::NoSubject => 6,
            AclRecord::Other => 7,
        }
    }
    fn from_code(c: u8) -> Option<AclRecord> {
        Some(match c {
            1 => AclRecord::Caching,
            2 => AclRecord::Decision { denied: false },
            3 => AclRecord::Decision { denied: true },
            4 => AclRecord::Cached { denied: false },
            5 => AclRecord::Cached { denied: true },
            6 => AclRecord::NoSubject,
            7 => AclRecord::Other,
            _ => return None,
        })
    }
}

impl Callsites {
    /// The kind learnt for call site `key` (the address of its static metadata), if any.
    fn get(&self, key: usize) -> Option<AclRecord> {
        let i = self.keys.iter().position(|k| k.load(Ordering::Acquire) == key)?;
        AclRecord::from_code(self.kinds[i].load(Ordering::Acquire))
    }
    /// Learns the kind of `key`; a full table learns nothing.
    fn learn(&self, key: usize, r: AclRecord) {
        for (k, kind) in self.keys.iter().zip(&self.kinds) {
            match k.compare_exchange(0, key, Ordering::AcqRel, Ordering::Acquire) {
                Ok(_) => {
                    kind.store(r.code(), Ordering::Release);
                    return;
                }
                Err(old) if old == key => return,
                Err(_) => {}
            }
        }
    }
}

const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// The records of Zenoh 1.10 that mean a refusal, by target and words. Access-control records
/// go through [`acl_denial`] (it keeps the precomputation apart), so call this in their order.
pub fn classify(target: &str, message: &str) -> Option<EventKind> {
    let link = target.starts_with("zenoh_link_tls") || target.starts_with("zenoh_link_commons::quic");
    if link && message.contains("Hint: increase the system open file limit") {
        // the accept loop's error: the TLS handshake of an incoming link failed (QUIC: "QUIC
        // acceptor failed: …")
        return Some(EventKind::HandshakeRefused);
    }
    if target.starts_with(ACL_TARGET) {
        return acl_denial(acl_record(message)).then_some(EventKind::AccessDenied);
    }
    if target.starts_with("zenoh_transport") && message.starts_with("Max transports reached") {
        return Some(EventKind::SecondPeerRefused);
    }
    None
}

/// The targets and levels the layer needs (and no more: the data path's records stay off).
pub fn targets() -> tracing_subscriber::filter::Targets {
    use tracing::Level;
    tracing_subscriber::filter::Targets::new()
        .with_target("zenoh_link_tls", Level::WARN)
        .with_target("zenoh_link_commons::quic", Level::WARN)
        .with_target("zenoh::net::routing::interceptor::access_control", Level::TRACE)
        .with_target("zenoh_transport::unicast::manager", Level::TRACE)
}

/// Sends events on, counted; never blocks (a full queue drops and counts).
#[derive(Clone)]
pub struct Sink {
    pub counters: Arc<Counters>,
    tx: SyncSender<LinkEvent>,
}

impl Sink {
    pub fn new(tx: SyncSender<LinkEvent>) -> Sink {
        Sink { counters: Arc::new(Counters::default()), tx }
    }
    pub fn emit(&self, event: EventKind, detail: String) {
        let c = &self.counters;
        match event {
            EventKind::HandshakeRefused => c.handshakes_refused.fetch_add(1, Ordering::Relaxed),
            EventKind::AccessDenied => c.access_denied.fetch_add(1, Ordering::Relaxed),
            EventKind::SecondPeerRefused => c.second_peers_refused.fetch_add(1, Ordering::Relaxed),
            _ => 0,
        };
        if self.tx.try_send(LinkEvent { event, t_ns: contract::rt::now_ns(), detail }).is_err() {
            c.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A message formatted into a fixed buffer (cut at its size), so reading a record allocates
/// nothing.
struct Buf {
    b: [u8; 384],
    n: usize,
}

impl std::fmt::Write for Buf {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let room = self.b.len() - self.n;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        self.b[self.n..self.n + take].copy_from_slice(&s.as_bytes()[..take]);
        self.n += take;
        Ok(())
    }
}

impl Visit for Buf {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self, "{value:?}");
        }
    }
}

/// The layer: Zenoh's refusal records → events.
pub struct Watch(pub Sink);

impl<S: tracing::Subscriber> Layer<S> for Watch {
    fn on_event(&self, ev: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let meta = ev.metadata();
        if meta.target().starts_with(ACL_TARGET) {
            // an access-control record is told by its call site once that is known: the
            // per-message records on the data path are never formatted
            let site = meta as *const _ as usize;
            if let Some(r) = ACL_CALLSITES.get(site) {
                if !acl_denial(r) {
                    return;
                }
                let text = Self::text(ev);
                let detail = std::str::from_utf8(&text.b[..text.n]).unwrap_or("").to_string();
                self.0.emit(EventKind::AccessDenied, detail);
                return;
            }
            let buf = Self::text(ev);
            let text = std::str::from_utf8(&buf.b[..buf.n]).unwrap_or("");
            let r = acl_record(text);
            ACL_CALLSITES.learn(site, r);
            if acl_denial(r) {
                self.0.emit(EventKind::AccessDenied, text.to_string());
            }
            return;
        }
        let buf = Self::text(ev);
        let text = std::str::from_utf8(&buf.b[..buf.n]).unwrap_or("");
        if let Some(kind) = classify(meta.target(), text) {
            let detail = text.split(" Hint:").next().unwrap_or(text).trim_end_matches('.').to_string();
            self.0.emit(kind, detail);
        }
    }
}

impl Watch {
    /// The record's message, formatted into a fixed buffer.
    fn text(ev: &tracing::Event<'_>) -> Buf {
        let mut buf = Buf { b: [0; 384], n: 0 };
        ev.record(&mut buf);
        buf
    }
}

/// A peer as the link showed it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Peer {
    pub zid: String,
    /// The common name of the certificate it presented (None: plaintext).
    pub certificate: Option<String>,
    /// The link, ours → theirs.
    pub link: String,
    /// SHA-256 of the certificate the bench issued to that name (the far role's file beside
    /// ours in `--certs`; Zenoh names the peer's certificate but does not hand it over).
    pub sha256: Option<String>,
}

fn print(e: &LinkEvent) {
    use std::io::Write;
    if let Ok(line) = serde_json::to_string(e) {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{line}");
        let _ = out.flush();
    }
}

/// The watch thread: prints every event as it comes, and every 200 ms compares the session's
/// links with the last look (a peer connected, or gone). Ends when `stop` is set, after
/// printing what is queued. Returns every peer that was connected.
pub fn run(
    session: &zenoh::Session,
    rx: std::sync::mpsc::Receiver<LinkEvent>,
    stop: &std::sync::atomic::AtomicBool,
) -> Vec<Peer> {
    use std::sync::mpsc::RecvTimeoutError;
    use zenoh::Wait;
    let (mut seen, mut up): (Vec<Peer>, Vec<Peer>) = (Vec::new(), Vec::new());
    let mut next_look = 0u64;
    loop {
        match rx.recv_timeout(std::time::Duration::from_millis(200)) {
            Ok(e) => print(&e),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = contract::rt::now_ns();
        if now >= next_look {
            next_look = now + 200_000_000;
            let links: Vec<Peer> = session
                .info()
                .links()
                .wait()
                .map(|l| Peer {
                    zid: l.zid().to_string(),
                    certificate: l.auth_identifier().map(str::to_string),
                    link: format!("{} -> {}", l.src(), l.dst()),
                    sha256: None,
                })
                .collect();
            for p in links.iter().filter(|p| !up.contains(p)) {
                let who = p.certificate.as_deref().unwrap_or("no certificate");
                print(&LinkEvent {
                    event: EventKind::PeerConnected,
                    t_ns: now,
                    detail: format!("{} ({who}), {}", p.zid, p.link),
                });
                if !seen.contains(p) {
                    seen.push(p.clone());
                }
            }
            for p in up.iter().filter(|p| !links.contains(p)) {
                print(&LinkEvent {
                    event: EventKind::PeerDisconnected,
                    t_ns: now,
                    detail: format!("{}, {}", p.zid, p.link),
                });
            }
            up = links;
        }
        if stop.load(Ordering::Relaxed) {
            while let Ok(e) = rx.try_recv() {
                print(&e);
            }
            break;
        }
    }
    seen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenohs_refusal_records_are_told_from_the_rest() {
        let tls = "zenoh_link_tls::unicast";
        assert_eq!(
            classify(tls, "invalid peer certificate: UnknownIssuer. Hint: increase the system open file limit."),
            Some(EventKind::HandshakeRefused)
        );
        assert_eq!(classify(tls, "Accepted TLS connection on 1.2.3.4:5"), None);
        assert_eq!(
            classify(
                "zenoh_link_commons::quic::unicast",
                "QUIC acceptor failed: ConnectionLost(TransportError(Error { code: Code::crypto(74) })) Hint: increase the system open file limit."
            ),
            Some(EventKind::HandshakeRefused)
        );
        let acl = "zenoh::net::routing::interceptor::access_control";
        assert_eq!(
            classify(acl, "a1b2 on subject(cert wmr-controller-side) is unauthorized to put on wmr/r/state"),
            Some(EventKind::AccessDenied)
        );
        // the precomputation of a key's 9 decisions, one per subject (3 interfaces here: the
        // connecting side's 180 of issue 33), denies nothing; a decision after another record does
        assert_eq!(classify(acl, "ACL (ingress): caching permissions for `wmr/r/state` ..."), None);
        for _ in 0..9 * 3 {
            assert_eq!(classify(acl, "a1b2 on S is unauthorized to Query (ingress) on wmr/r/state"), None);
        }
        assert_eq!(classify(acl, "Using cached result: a1b2 is authorized to put on wmr/r/state"), None);
        assert_eq!(
            classify(acl, "a1b2 on S is unauthorized to Put (ingress) on wmr/r/state"),
            Some(EventKind::AccessDenied)
        );
        assert_eq!(classify(acl, "a1b2 on S is authorized to Put (ingress) on wmr/r/torque"), None);
        assert_eq!(
            classify(acl, "Using cached result: a1b2 is unauthorized to put on wmr/r/command"),
            Some(EventKind::AccessDenied)
        );
        assert_eq!(classify(acl, "Using cached result: a1b2 is authorized to put on wmr/r/torque"), None);
        assert_eq!(
            classify(
                "zenoh_transport::unicast::manager",
                "Max transports reached (1). Denying new transport with peer: x"
            ),
            Some(EventKind::SecondPeerRefused)
        );
        assert_eq!(classify("zenoh_transport::unicast::manager", "New transport opened"), None);
    }

    /// Zenoh writes an "authorized" record per message on the link at TRACE: after the first
    /// of a call site, the layer tells its kind by the call site and formats nothing; a denial
    /// is still counted (and formatted, for its detail) every time.
    #[test]
    fn an_access_control_call_site_is_formatted_once_and_denials_still_count() {
        use std::sync::atomic::AtomicUsize;
        use tracing_subscriber::layer::SubscriberExt;
        static FORMATTED: AtomicUsize = AtomicUsize::new(0);
        struct Zid;
        impl std::fmt::Display for Zid {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                FORMATTED.fetch_add(1, Ordering::Relaxed);
                f.write_str("a1b2")
            }
        }
        let (tx, _rx) = std::sync::mpsc::sync_channel(64);
        let sink = Sink::new(tx);
        let sub = tracing_subscriber::registry().with(Watch(sink.clone()));
        tracing::subscriber::with_default(sub, || {
            for _ in 0..1000 {
                tracing::trace!(target: "zenoh::net::routing::interceptor::access_control",
                    "Using cached result: {} is authorized to Put (egress) on wmr/r/state", Zid);
            }
            assert_eq!(FORMATTED.load(Ordering::Relaxed), 1, "the per-message records, formatted once");
            for _ in 0..3 {
                tracing::trace!(target: "zenoh::net::routing::interceptor::access_control",
                    "Using cached result: {} is unauthorized to Put (ingress) on wmr/r/command", Zid);
            }
        });
        assert_eq!(sink.counters.access_denied.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn the_layer_reads_a_record_and_a_full_queue_still_counts() {
        use tracing_subscriber::layer::SubscriberExt;
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let sink = Sink::new(tx);
        let sub = tracing_subscriber::registry().with(Watch(sink.clone()));
        tracing::subscriber::with_default(sub, || {
            for _ in 0..3 {
                tracing::warn!(target: "zenoh_link_tls::unicast", "peer sent no certificates. Hint: increase the system open file limit.");
            }
            tracing::warn!(target: "zenoh_link_tls::unicast", "something else");
        });
        let e = rx.try_recv().unwrap();
        assert_eq!((e.event, e.detail.as_str()), (EventKind::HandshakeRefused, "peer sent no certificates"));
        assert_eq!(sink.counters.handshakes_refused.load(Ordering::Relaxed), 3);
        assert_eq!(sink.counters.events_dropped.load(Ordering::Relaxed), 2);
    }
}
