//! Opening the contract's iceoryx2 services with identical settings in every process, and
//! turning iceoryx2's errors into ones that say what is wrong (a contract-version mismatch names
//! both versions). Signal handling of iceoryx2 is disabled on every node: the processes install
//! their own handlers (ctrlc), which iceoryx2's would otherwise pre-empt.

use crate::contract::{self, Command, State, Status, Torque};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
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
        "contract mismatch on service `{service}`: this {who} speaks wmr contract v{ours}, the rig's other side speaks {theirs}; rebuild both from the same source"
    )]
    ContractMismatch { service: String, who: String, ours: u32, theirs: String },
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx { what: String, detail: String },
    #[error("{0}")]
    Config(String),
}

fn ice<E: Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcError {
    let what = what.into();
    move |e| IpcError::Iceoryx { what, detail: format!("{e:?}") }
}

/// A node of the run `run_id`, named after its role, with iceoryx2 signal handling disabled.
pub fn node(run_id: &str, name: &str) -> Result<IpcNode, IpcError> {
    let cfg = contract::config(run_id).map_err(IpcError::Config)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ice(format!("node name `{name}`")))?)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice(format!("creating node `{name}` for run `{run_id}`")))
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(ice(format!("service name `{name}`")))
}

/// The contract's publish-subscribe settings; every process opens every service with exactly
/// these (iceoryx2 refuses an opener whose requirements differ).
fn pubsub_builder<T: Debug + ZeroCopySend + Copy>(
    node: &IpcNode,
    name: &str,
    history: usize,
) -> Result<iceoryx2::service::builder::publish_subscribe::Builder<T, (), ipc::Service>, IpcError> {
    Ok(node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(history)
        .subscriber_max_buffer_size(contract::MONITOR_BUFFER)
        .enable_safe_overflow(true)
        .max_publishers(1)
        .max_subscribers(8)
        .max_nodes(8))
}

/// History of the status services: a late subscriber still gets the last status.
const STATUS_HISTORY: usize = 1;

/// Opens (or creates) a data service of the contract. One publisher only, so a second plant or
/// controller on the same run fails loudly instead of cross-talking.
fn pubsub<T: Debug + ZeroCopySend + Copy>(
    node: &IpcNode,
    name: &str,
    history: usize,
    who: &str,
) -> Result<PubSub<T>, IpcError> {
    match pubsub_builder::<T>(node, name, history)?.open_or_create() {
        Ok(s) => Ok(s),
        Err(e) if format!("{e:?}").contains("IncompatibleTypes") => Err(IpcError::ContractMismatch {
            service: name.to_string(),
            who: who.to_string(),
            ours: contract::spoken_version(),
            theirs: peer_version(node).map_or_else(|| "another version".to_string(), |v| format!("v{v}")),
        }),
        Err(e) => Err(ice(format!("opening service `{name}`"))(e)),
    }
}

fn event(node: &IpcNode, name: &str) -> Result<Event, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_nodes(8)
        .max_notifiers(8)
        .max_listeners(8)
        .open_or_create()
        .map_err(ice(format!("opening event service `{name}`")))
}

/// Exit code of plant-proc and controller-proc when their contract version differs from the rig's.
pub const EXIT_CONTRACT_MISMATCH: u8 = 6;

/// The documented exit code of plant-proc and controller-proc for an error: 2 bad
/// configuration, 6 contract mismatch, 5 anything else (IPC, internal).
pub fn child_exit_code(err: &(dyn std::error::Error + 'static)) -> u8 {
    let mut e: Option<&(dyn std::error::Error + 'static)> = Some(err);
    while let Some(x) = e {
        if x.downcast_ref::<crate::ConfigError>().is_some() {
            return 2;
        }
        if matches!(x.downcast_ref::<IpcError>(), Some(IpcError::ContractMismatch { .. })) {
            return EXIT_CONTRACT_MISMATCH;
        }
        e = x.source();
    }
    5
}

/// The contract version the other processes of this run announce in their status, if any.
pub fn peer_version(node: &IpcNode) -> Option<u32> {
    let mine = contract::spoken_version();
    [contract::service::STATUS_SUPERVISOR, contract::service::STATUS_PLANT, contract::service::STATUS_CONTROLLER]
        .iter()
        .filter_map(|n| {
            let svc = pubsub_builder::<Status>(node, n, STATUS_HISTORY).ok()?.open().ok()?;
            let sub = svc.subscriber_builder().create().ok()?;
            // history reaches a new subscriber on the publisher's next send: peers beat every ms
            // while connecting, so 200 ms is plenty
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
        use contract::service as s;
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
pub fn publisher<T: Debug + ZeroCopySend + Copy>(svc: &PubSub<T>, what: &str) -> Result<Pub<T>, IpcError> {
    svc.publisher_builder()
        .create()
        .map_err(ice(format!("publisher on {what} (is another process of this run already publishing it?)")))
}

/// Subscriber with its own buffer size (1 = always the newest sample).
pub fn subscriber<T: Debug + ZeroCopySend + Copy>(
    svc: &PubSub<T>,
    buffer: usize,
    what: &str,
) -> Result<Sub<T>, IpcError> {
    svc.subscriber_builder().buffer_size(buffer).create().map_err(ice(format!("subscriber on {what}")))
}

pub fn notifier(svc: &Event, what: &str) -> Result<Notifier, IpcError> {
    svc.notifier_builder().create().map_err(ice(format!("notifier on {what}")))
}

pub fn listener(svc: &Event, what: &str) -> Result<Listener, IpcError> {
    svc.listener_builder().create().map_err(ice(format!("listener on {what}")))
}

/// Sends one sample. On the tick path: no allocation of ours; iceoryx2's loan makes one (measured
/// and reported by the processes' counting allocators).
#[inline]
pub fn send<T: Debug + ZeroCopySend + Copy>(p: &Pub<T>, v: T) -> bool {
    crate::alloc_count::ipc_scope(|| match p.loan_uninit() {
        Ok(s) => s.write_payload(v).send().is_ok(),
        Err(_) => false,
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

/// Notifies the listeners of an event service.
#[inline]
pub fn notify(n: &Notifier) {
    crate::alloc_count::ipc_scope(|| {
        let _ = n.notify();
    });
}

/// Blocks on an event for at most `timeout`, then drains it.
#[inline]
pub fn wait(l: &Listener, timeout: core::time::Duration) {
    crate::alloc_count::ipc_scope(|| {
        let _ = l.timed_wait(|_| {}, timeout);
    });
}

/// Status heartbeat of one process.
pub struct Heartbeat {
    publisher: Pub<Status>,
    pub status: Status,
}

impl Heartbeat {
    pub fn new(svc: &PubSub<Status>, role: u32, what: &str) -> Result<Heartbeat, IpcError> {
        Ok(Heartbeat {
            publisher: publisher(svc, what)?,
            status: Status {
                role,
                pid: std::process::id(),
                contract_version: contract::spoken_version(),
                ..Default::default()
            },
        })
    }

    #[inline]
    pub fn beat(&mut self, phase: u32) {
        self.status.phase = phase;
        self.status.beat += 1;
        self.status.t_ns = crate::rt::now_ns();
        let _ = send(&self.publisher, self.status);
    }
}

/// Opens the status service of `name` (for a process whose versioned services failed to open).
pub fn status_service(node: &IpcNode, name: &str) -> Result<PubSub<Status>, IpcError> {
    pubsub::<Status>(node, name, STATUS_HISTORY, "status")
}

/// Nodes of a run prefix, as (name, dead) pairs: `dead` only for nodes iceoryx2 positively
/// knows to be dead; nodes alive, being created or inaccessible count as not dead.
pub fn list_nodes(run_id: &str) -> Result<Vec<(String, bool)>, IpcError> {
    let cfg = contract::config(run_id).map_err(IpcError::Config)?;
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
    .map_err(ice("listing nodes"))?;
    Ok(out)
}

/// Removes the stale resources of every dead node of a run prefix; returns the names cleaned.
pub fn clean_dead_nodes(run_id: &str) -> Result<Vec<String>, IpcError> {
    let cfg = contract::config(run_id).map_err(IpcError::Config)?;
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
    .map_err(ice("cleaning dead nodes"))?;
    Ok(cleaned)
}
