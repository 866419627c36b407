//! Opening the contract's iceoryx2 services with identical settings in every process, and
//! keeping iceoryx2's errors typed (`#[source]`), so a contract-version mismatch is recognised by
//! iceoryx2's own error variant (`IncompatibleTypes`) and reported with both versions. Signal
//! handling of iceoryx2 is disabled on every node: the processes install their own handlers
//! (ctrlc), which iceoryx2's would otherwise pre-empt.

use crate::names::{self, service as s, BadRunId};
use crate::payload::{self as p, Command, State, Status, Torque};
use iceoryx2::node::{NodeCreationFailure, NodeListFailure, NodeView};
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::{event as ev, publish_subscribe as ps};
use std::fmt::Debug;
use thiserror::Error;

pub type IpcNode = Node<ipc::Service>;
pub type PubSub<T> = ps::PortFactory<ipc::Service, T, ()>;
pub type Event = ev::PortFactory<ipc::Service>;
pub type Pub<T> = iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>;
pub type Sub<T> = iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>;
pub type Notifier = iceoryx2::port::notifier::Notifier<ipc::Service>;
pub type Listener = iceoryx2::port::listener::Listener<ipc::Service>;

#[derive(Debug, Error)]
pub enum IpcError {
    #[error(
        "contract mismatch on service `{service}`: this {who} speaks wmr contract v{ours} with the payload layout `{ours_type}`; the rig's other side {theirs}; rebuild both from the same source (docs/contract.md, \"What changed\", lists each layout)"
    )]
    ContractMismatch {
        service: &'static str,
        who: String,
        ours: u32,
        /// Our payload's iceoryx2 type name (`wmr::Status.s3`): its layout.
        ours_type: &'static str,
        /// What the other side has, as far as the service says: its layout and version.
        theirs: String,
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    #[error(transparent)]
    RunId(#[from] BadRunId),
    #[error("run id `{run_id}`: not a valid iceoryx2 file-name prefix")]
    Prefix {
        run_id: String,
        #[source]
        source: iceoryx2_bb_container::semantic_string::SemanticStringError,
    },
    #[error("node name `{name}` is not valid")]
    NodeName {
        name: String,
        #[source]
        source: iceoryx2_bb_container::semantic_string::SemanticStringError,
    },
    #[error("service name `{name}` is not valid")]
    ServiceName {
        name: String,
        #[source]
        source: iceoryx2::service::service_name::ServiceNameError,
    },
    #[error("iceoryx2: creating node `{name}` for run `{run_id}`")]
    Node {
        name: String,
        run_id: String,
        #[source]
        source: NodeCreationFailure,
    },
    #[error("iceoryx2: opening service `{service}`")]
    OpenPubSub {
        service: &'static str,
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    #[error("iceoryx2: opening event service `{service}`")]
    OpenEvent {
        service: &'static str,
        #[source]
        source: EventOpenOrCreateError,
    },
    #[error("iceoryx2: publisher on `{service}` (is another process of this run already publishing it?)")]
    Publisher {
        service: &'static str,
        #[source]
        source: PublisherCreateError,
    },
    #[error("iceoryx2: subscriber on `{service}`")]
    Subscriber {
        service: &'static str,
        #[source]
        source: SubscriberCreateError,
    },
    #[error("iceoryx2: connecting the subscriber on `{service}` to its publishers")]
    Connect {
        service: &'static str,
        #[source]
        source: iceoryx2::port::update_connections::ConnectionFailure,
    },
    #[error("iceoryx2: notifier on `{service}`")]
    Notifier {
        service: &'static str,
        #[source]
        source: NotifierCreateError,
    },
    #[error("iceoryx2: listener on `{service}`")]
    Listener {
        service: &'static str,
        #[source]
        source: ListenerCreateError,
    },
    #[error("iceoryx2: listing the nodes of the run")]
    ListNodes(#[source] NodeListFailure),
    #[error("iceoryx2: creating the WaitSet")]
    WaitSet(#[source] iceoryx2::waitset::WaitSetCreateError),
}

impl IpcError {
    /// True for a contract-version mismatch (the processes exit with
    /// [`EXIT_CONTRACT_MISMATCH`] on it).
    pub fn is_contract_mismatch(&self) -> bool {
        matches!(self, IpcError::ContractMismatch { .. })
    }
}

/// Why a sample could not be sent.
#[derive(Debug, Error)]
pub enum SendFailure {
    #[error("iceoryx2: loaning a sample")]
    Loan(#[source] LoanError),
    #[error("iceoryx2: sending a sample")]
    Send(#[source] SendError),
}

/// The iceoryx2 config of a run (default config with the run's prefix).
pub fn config(run_id: &str) -> Result<Config, IpcError> {
    names::validate_run_id(run_id)?;
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(names::prefix(run_id).as_bytes())
        .map_err(|source| IpcError::Prefix { run_id: run_id.to_string(), source })?;
    Ok(cfg)
}

/// A node of the run `run_id`, named after its role, with iceoryx2 signal handling disabled.
pub fn node(run_id: &str, name: &str) -> Result<IpcNode, IpcError> {
    let cfg = config(run_id)?;
    let node_name = NodeName::new(name).map_err(|source| IpcError::NodeName { name: name.to_string(), source })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|source| IpcError::Node { name: name.to_string(), run_id: run_id.to_string(), source })
}

fn service_name(name: &'static str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|source| IpcError::ServiceName { name: name.to_string(), source })
}

/// The contract's publish-subscribe settings; every process opens every service with exactly
/// these (iceoryx2 refuses an opener whose requirements differ).
fn pubsub_builder<T: Debug + ZeroCopySend + Copy>(
    node: &IpcNode,
    name: &'static str,
    history: usize,
) -> Result<iceoryx2::service::builder::publish_subscribe::Builder<T, (), ipc::Service>, IpcError> {
    Ok(node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(history)
        .subscriber_max_buffer_size(names::MONITOR_BUFFER)
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(8)
        .max_nodes(8))
}

/// History of the status services: a late subscriber still gets the last status.
pub const STATUS_HISTORY: usize = 1;

/// Opens (or creates) a data service of the contract. One publisher only, so a second plant or
/// controller on the same run fails loudly instead of cross-talking.
fn pubsub<T: Debug + ZeroCopySend + Copy>(
    node: &IpcNode,
    name: &'static str,
    history: usize,
    who: &str,
) -> Result<PubSub<T>, IpcError> {
    match pubsub_builder::<T>(node, name, history)?.open_or_create() {
        Ok(s) => Ok(s),
        Err(
            source @ PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            ),
        ) => {
            // SAFETY: type_name only returns the type's name
            let ours_type = unsafe { <T as ZeroCopySend>::type_name() };
            Err(IpcError::ContractMismatch {
                service: name,
                who: who.to_string(),
                ours: p::spoken_version(),
                ours_type,
                theirs: theirs(node, name, ours_type),
                source,
            })
        }
        Err(source) => Err(IpcError::OpenPubSub { service: name, source }),
    }
}

/// The other side of a service whose types did not match, in words: the payload type name its
/// creator registered (`wmr::Status.s2`: another layout of the same contract version, or
/// `.v2`: another version), and the version its status announces, as far as either can be read.
fn theirs(node: &IpcNode, name: &'static str, ours_type: &str) -> String {
    use iceoryx2::service::messaging_pattern::MessagingPattern;
    use iceoryx2::service::Service as _;
    let their_type = service_name(name).ok().and_then(|n| {
        let d = ipc::Service::details(&n, node.config(), MessagingPattern::PublishSubscribe).ok()??;
        Some(d.static_details.publish_subscribe().message_type_details().payload.type_name().to_string())
    });
    let version = peer_version(node).map(|v| format!(", and announces contract v{v}"));
    match their_type {
        Some(t) if t != ours_type => format!("created it with `{t}`{}", version.unwrap_or_default()),
        Some(t) => format!("created it with `{t}` too, but another header or size{}", version.unwrap_or_default()),
        None => version.map_or(
            "has another layout (not `{ours_type}`), its name unreadable".replace("{ours_type}", ours_type),
            |v| format!("has another layout (not `{ours_type}`){v}"),
        ),
    }
}

/// The live-injection request service: several publishers (one per `supervisor inject` at a
/// time), the run's supervisor the one subscriber that acts on them. `create` is the
/// supervisor's (it owns the service for the run); a requester only opens it, so a run id without
/// a running supervisor is an error, not a silent new service.
pub fn inject_service(node: &IpcNode, create: bool) -> Result<PubSub<p::InjectRequest>, IpcError> {
    let b = node
        .service_builder(&service_name(s::INJECT)?)
        .publish_subscribe::<p::InjectRequest>()
        .history_size(0)
        .subscriber_max_buffer_size(16)
        .max_publishers(4)
        .max_subscribers(2)
        .max_nodes(8);
    let r = if create { b.open_or_create() } else { b.open().map_err(PublishSubscribeOpenOrCreateError::from) };
    r.map_err(|source| IpcError::OpenPubSub { service: s::INJECT, source })
}

fn event(node: &IpcNode, name: &'static str) -> Result<Event, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_nodes(8)
        .max_notifiers(8)
        .max_listeners(8)
        .open_or_create()
        .map_err(|source| IpcError::OpenEvent { service: name, source })
}

/// Exit code of plant-proc, controller-proc and bridges when their contract version differs
/// from the rig's.
pub const EXIT_CONTRACT_MISMATCH: u8 = 6;

/// The documented exit code of a peer process for an error: 2 for a bad configuration (an
/// error of type `C` anywhere in the chain), 6 for a contract mismatch, 5 for anything else.
pub fn child_exit_code<C: std::error::Error + 'static>(err: &(dyn std::error::Error + 'static)) -> u8 {
    let mut e: Option<&(dyn std::error::Error + 'static)> = Some(err);
    while let Some(x) = e {
        if x.downcast_ref::<C>().is_some() {
            return 2;
        }
        if x.downcast_ref::<IpcError>().is_some_and(IpcError::is_contract_mismatch) {
            return EXIT_CONTRACT_MISMATCH;
        }
        e = x.source();
    }
    5
}

/// The contract version the other processes of this run announce in their status, if any.
pub fn peer_version(node: &IpcNode) -> Option<u32> {
    let mine = p::spoken_version();
    [s::STATUS_SUPERVISOR, s::STATUS_PLANT, s::STATUS_CONTROLLER]
        .iter()
        .filter_map(|n| {
            let svc = pubsub_builder::<Status>(node, n, STATUS_HISTORY).ok()?.open().ok()?;
            let sub = svc.subscriber_builder().create().ok()?;
            // history reaches a new subscriber on the publisher's next send: peers beat every few
            // ms while connecting, so 200 ms is plenty
            let until = crate::rt::now_ns() + 200_000_000;
            loop {
                if let Ok(Some(s)) = sub.receive() {
                    return Some(s.contract_version);
                }
                if crate::rt::now_ns() > until {
                    return None;
                }
                crate::rt::sleep_until_ns(crate::rt::now_ns() + 1_000_000);
            }
        })
        .find(|&v| v != mine)
}

/// The optional drive-telemetry service (`wmr/drive`): opened by a drive bridge to publish and
/// by the supervisor to subscribe, with the contract's settings; no other peer opens it.
pub fn drive_service(node: &IpcNode, who: &str) -> Result<PubSub<crate::telemetry::DriveSample>, IpcError> {
    pubsub(node, s::DRIVE, 0, who)
}

/// Every service of the contract, opened from one node.
pub struct Services {
    pub state: PubSub<State>,
    pub state_event: Event,
    pub torque: PubSub<Torque>,
    pub torque_event: Event,
    pub command: PubSub<Command>,
    pub command_event: Event,
    pub status_plant: PubSub<Status>,
    pub status_controller: PubSub<Status>,
    pub status_supervisor: PubSub<Status>,
}

impl Services {
    /// `who` names this process in errors ("plant-proc", "controller-proc", "supervisor").
    pub fn open(node: &IpcNode, who: &str) -> Result<Services, IpcError> {
        // status first: a peer that fails on a versioned service can still read our version
        let status_plant = pubsub::<Status>(node, s::STATUS_PLANT, STATUS_HISTORY, who)?;
        let status_controller = pubsub::<Status>(node, s::STATUS_CONTROLLER, STATUS_HISTORY, who)?;
        let status_supervisor = pubsub::<Status>(node, s::STATUS_SUPERVISOR, STATUS_HISTORY, who)?;
        Ok(Services {
            state: pubsub(node, s::STATE, 0, who)?,
            state_event: event(node, s::STATE_EVENT)?,
            torque: pubsub(node, s::TORQUE, 0, who)?,
            torque_event: event(node, s::TORQUE_EVENT)?,
            command: pubsub(node, s::COMMAND, 0, who)?,
            command_event: event(node, s::COMMAND_EVENT)?,
            status_plant,
            status_controller,
            status_supervisor,
        })
    }
}

/// Publisher of a service, with a clear error.
pub fn publisher<T: Debug + ZeroCopySend + Copy>(svc: &PubSub<T>, service: &'static str) -> Result<Pub<T>, IpcError> {
    svc.publisher_builder().create().map_err(|source| IpcError::Publisher { service, source })
}

/// Subscriber with its own buffer size (1 = always the newest sample).
pub fn subscriber<T: Debug + ZeroCopySend + Copy>(
    svc: &PubSub<T>,
    buffer: usize,
    service: &'static str,
) -> Result<Sub<T>, IpcError> {
    svc.subscriber_builder().buffer_size(buffer).create().map_err(|source| IpcError::Subscriber { service, source })
}

/// Connects `sub` to the publishers of its service now. iceoryx2 connects a subscriber to a
/// publisher at its first receive after the publisher appeared; a publisher that published and
/// left before that delivered into a connection that never existed on this side, and its
/// samples are lost (tested below). A monitor that must see every sample of a short run
/// connects before the run starts.
pub fn connect<T: Debug + ZeroCopySend + Copy>(sub: &Sub<T>, service: &'static str) -> Result<(), IpcError> {
    use iceoryx2::port::update_connections::UpdateConnections;
    sub.update_connections().map_err(|source| IpcError::Connect { service, source })
}

pub fn notifier(svc: &Event, service: &'static str) -> Result<Notifier, IpcError> {
    svc.notifier_builder().create().map_err(|source| IpcError::Notifier { service, source })
}

pub fn listener(svc: &Event, service: &'static str) -> Result<Listener, IpcError> {
    svc.listener_builder().create().map_err(|source| IpcError::Listener { service, source })
}

/// Sends one sample. On the tick path: no allocation of ours; iceoryx2's loan makes one (measured
/// and reported by the processes' counting allocators). The caller decides what a failure means.
#[inline]
pub fn send<T: Debug + ZeroCopySend + Copy>(p: &Pub<T>, v: T) -> Result<(), SendFailure> {
    crate::alloc_count::ipc_scope(|| {
        let s = p.loan_uninit().map_err(SendFailure::Loan)?;
        s.write_payload(v).send().map(|_| ()).map_err(SendFailure::Send)
    })
}

/// Takes the next sample, if any (copied out; the sample is released at once).
#[inline]
pub fn receive<T: Debug + ZeroCopySend + Copy>(s: &Sub<T>) -> Option<T> {
    crate::alloc_count::ipc_scope(|| match s.receive() {
        Ok(Some(x)) => Some(*x),
        _ => None,
    })
}

/// Notifies the listeners of an event service. A failed notify only delays a waiting peer until
/// its wait times out; the sample itself was delivered, so it returns whether it worked.
#[inline]
pub fn notify(n: &Notifier) -> bool {
    crate::alloc_count::ipc_scope(|| n.notify().is_ok())
}

/// Blocks on an event for at most `timeout`, then drains it: `ppoll` on the listener's file
/// descriptor, then one non-blocking drain. Not `Listener::timed_wait`, for two reasons measured
/// here: iceoryx2 0.10's Linux listener sets its timeout as SO_RCVTIMEO, whose `timeval` holds
/// whole microseconds, and a zero `timeval` there means *no* timeout — a wait of 0–999 ns
/// blocked until the next notification, or forever; and each timed wait flips the socket
/// between blocking and non-blocking (fcntl twice, setsockopt once) around its receive, where
/// this path costs one ppoll and the drain's receives (a lockstep tick waits twice).
#[inline]
pub fn wait(l: &Listener, timeout: core::time::Duration) {
    use iceoryx2::prelude::FileDescriptorBased;
    crate::alloc_count::ipc_scope(|| {
        // SAFETY: the listener's descriptor lives as long as the listener, borrowed for the call.
        let fd = unsafe { l.file_descriptor().native_handle() };
        let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec { tv_sec: timeout.as_secs() as libc::time_t, tv_nsec: timeout.subsec_nanos().into() };
        // SAFETY: one valid pollfd and a valid timespec; EINTR just returns (callers loop).
        unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
        let _ = l.try_wait(|_| {});
    });
}

/// Status heartbeat of one process.
pub struct Heartbeat {
    publisher: Pub<Status>,
    pub status: Status,
    /// Heartbeats whose send failed (reported by the process at exit).
    pub send_failures: u64,
}

impl Heartbeat {
    pub fn new(svc: &PubSub<Status>, role: u32, service: &'static str) -> Result<Heartbeat, IpcError> {
        Ok(Heartbeat {
            publisher: publisher(svc, service)?,
            status: Status {
                role,
                pid: std::process::id(),
                contract_version: p::spoken_version(),
                ..Default::default()
            },
            send_failures: 0,
        })
    }

    /// Sends the status with `phase`; a failed send is counted (the next beat repeats it).
    #[inline]
    pub fn beat(&mut self, phase: u32) -> bool {
        self.status.phase = phase;
        self.status.beat += 1;
        self.status.t_ns = crate::rt::now_ns();
        let ok = send(&self.publisher, self.status).is_ok();
        if !ok {
            self.send_failures += 1;
        }
        ok
    }
}

/// Opens the status service of `name` (for a process whose versioned services failed to open).
pub fn status_service(node: &IpcNode, name: &'static str) -> Result<PubSub<Status>, IpcError> {
    pubsub::<Status>(node, name, STATUS_HISTORY, "status")
}

/// Nodes of a run prefix, as (name, dead) pairs: `dead` only for nodes iceoryx2 positively
/// knows to be dead; nodes alive, being created or inaccessible count as not dead.
pub fn list_nodes(run_id: &str) -> Result<Vec<(String, bool)>, IpcError> {
    let cfg = config(run_id)?;
    let mut out = Vec::new();
    Node::<ipc::Service>::list(&cfg, |st| {
        match st {
            NodeState::Alive(v) => {
                out.push((v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default(), false))
            }
            NodeState::Dead(v) => {
                out.push((v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default(), true))
            }
            // being created, or not readable: never treat as dead
            _ => out.push((String::from("?"), false)),
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::ListNodes)?;
    Ok(out)
}

/// Removes the stale resources of every dead node of a run prefix; returns the names cleaned.
pub fn clean_dead_nodes(run_id: &str) -> Result<Vec<String>, IpcError> {
    let cfg = config(run_id)?;
    let mut cleaned = Vec::new();
    Node::<ipc::Service>::list(&cfg, |st| {
        if let NodeState::Dead(v) = st {
            let name = v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default();
            if v.try_remove_stale_resources().is_ok() {
                cleaned.push(name);
            }
        }
        CallbackProgression::Continue
    })
    .map_err(IpcError::ListNodes)?;
    Ok(cleaned)
}

/// Where iceoryx2 0.10 keeps a run's shared memory, and its node and service files.
pub const SHM: &str = "/dev/shm";
pub const IOX_ROOT: &str = "/tmp/iceoryx2";

/// Deletes every file of run `id` in /dev/shm and /tmp/iceoryx2 (call after all nodes are gone).
/// Returns the number of files removed.
pub fn remove_prefix_files(id: &str) -> usize {
    let prefix = crate::names::prefix(id);
    let mut n = 0;
    let mut rm_in = |dir: &std::path::Path| {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) && std::fs::remove_file(e.path()).is_ok() {
                    n += 1;
                }
            }
        }
    };
    rm_in(std::path::Path::new(SHM));
    rm_in(&std::path::Path::new(IOX_ROOT).join("services"));
    rm_in(&std::path::Path::new(IOX_ROOT).join("nodes"));
    // node folders are named by node id; remove ours once they hold only our files
    if let Ok(rd) = std::fs::read_dir(std::path::Path::new(IOX_ROOT).join("nodes")) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                let files: Vec<_> = std::fs::read_dir(&p).map(|r| r.flatten().collect()).unwrap_or_default();
                if !files.is_empty() && files.iter().all(|f| f.file_name().to_string_lossy().starts_with(&prefix)) {
                    n += files.len();
                    let _ = std::fs::remove_dir_all(&p);
                }
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A wait of under a microsecond returns (iceoryx2's zero `timeval` would block forever).
    #[test]
    fn a_wait_shorter_than_a_microsecond_returns() {
        let id = format!("ipcwait{}", std::process::id());
        let (tx, rx) = std::sync::mpsc::channel();
        let waiter = {
            let id = id.clone();
            std::thread::spawn(move || {
                let node = node(&id, crate::names::node_name::SUPERVISOR).unwrap();
                let svc = Services::open(&node, "test").unwrap();
                let l = listener(&svc.state_event, crate::names::service::STATE_EVENT).unwrap();
                for ns in [0, 1, 999] {
                    wait(&l, Duration::from_nanos(ns));
                    tx.send(ns).unwrap();
                }
            })
        };
        // a hang detector, not a timing threshold: each wait returns at once or never
        for ns in [0, 1, 999] {
            assert_eq!(rx.recv_timeout(Duration::from_secs(60)), Ok(ns), "a wait of {ns} ns did not return");
        }
        waiter.join().unwrap();
        assert!(list_nodes(&id).unwrap_or_default().is_empty());
        remove_prefix_files(&id);
    }

    /// The status payload of an earlier contract text (`wmr::Status.s2`: no settings), as a
    /// peer written to it registers its service.
    #[derive(Debug, Clone, Copy, Default)]
    #[repr(C)]
    struct StatusS2 {
        words: [u64; 8],
    }
    // SAFETY: plain numbers, #[repr(C)]
    unsafe impl ZeroCopySend for StatusS2 {
        unsafe fn type_name() -> &'static str {
            "wmr::Status.s2"
        }
    }

    /// A peer of the same contract version with another status layout: the mismatch names both
    /// layouts, never "another version".
    #[test]
    fn a_layout_mismatch_names_both_layouts() {
        let id = format!("ipclayout{}", std::process::id());
        {
            let node = node(&id, crate::names::node_name::SUPERVISOR).unwrap();
            let _old = pubsub::<StatusS2>(&node, s::STATUS_PLANT, STATUS_HISTORY, "old peer").unwrap();
            let e = pubsub::<Status>(&node, s::STATUS_PLANT, STATUS_HISTORY, "supervisor").unwrap_err().to_string();
            assert!(e.contains("`wmr::Status.s3`") && e.contains("created it with `wmr::Status.s2`"), "{e}");
            assert!(!e.contains("another version"), "{e}");
        }
        remove_prefix_files(&id);
    }

    /// Samples of a publisher that left before the subscriber's first receive: lost unless the
    /// subscriber was connected while the publisher was there ([`connect`]). The unconnected
    /// case is iceoryx2's behaviour, asserted so that the day it changes is seen.
    #[test]
    fn a_subscriber_connected_before_its_publisher_leaves_gets_every_sample() {
        let id = format!("ipcconn{}", std::process::id());
        {
            let node = node(&id, crate::names::node_name::SUPERVISOR).unwrap();
            let svc = Services::open(&node, "test").unwrap();
            for connected in [true, false] {
                let sub = subscriber(&svc.state, 16, s::STATE).unwrap();
                {
                    let p = publisher(&svc.state, s::STATE).unwrap();
                    if connected {
                        connect(&sub, s::STATE).unwrap();
                    }
                    for seq in 0..3 {
                        p.send_copy(State { seq, ..Default::default() }).unwrap();
                    }
                }
                let mut got = 0;
                while let Ok(Some(_)) = sub.receive() {
                    got += 1;
                }
                assert_eq!(got, if connected { 3 } else { 0 }, "connected first: {connected}");
            }
        }
        remove_prefix_files(&id);
    }
}
