//! The controller endpoint's transport, as a trait so that unit tests drive it on a virtual
//! clock, and its implementation on the contract's iceoryx2 services (the clock is the plant
//! endpoint's [`crate::endpoint::Clock`]).

use crate::ipc::{self, IpcError, Services};
use crate::names::{service as s, COMMAND_BUFFER};
use crate::payload::{Command, State, Status, Torque};
use iceoryx2::prelude::*;

/// The controller's side of the services.
pub trait ControllerTransport {
    /// Blocks until a state may have arrived, at most `timeout_ns`.
    fn wait_state(&mut self, timeout_ns: u64);
    /// The newest state not yet taken.
    fn recv_state(&mut self) -> Option<State>;
    fn recv_command(&mut self) -> Option<Command>;
    /// Publishes a torque and wakes the plant.
    fn send_torque(&mut self, t: &Torque) -> bool;
    fn send_status(&mut self, s: &Status) -> bool;
}

/// How the iceoryx2 transport blocks for the next state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateWait {
    /// `ipc::wait` on the state event: ppoll on its descriptor, then a drain (allocation-free).
    Listener,
    /// An iceoryx2 WaitSet (attached per wait: two allocations and an epoll update a wait).
    WaitSet,
}

/// The controller's ports on the contract's iceoryx2 services.
pub struct IpcControllerTransport {
    torque: ipc::Pub<Torque>,
    torque_event: ipc::Notifier,
    state: ipc::Sub<State>,
    state_event: ipc::Listener,
    command: ipc::Sub<Command>,
    status: ipc::Pub<Status>,
    waitset: Option<WaitSet<iceoryx2::service::ipc::Service>>,
}

impl IpcControllerTransport {
    pub fn open(svc: &Services, wait: StateWait) -> Result<Self, IpcError> {
        let waitset = match wait {
            StateWait::Listener => None,
            StateWait::WaitSet => Some(
                WaitSetBuilder::new()
                    .signal_handling_mode(SignalHandlingMode::Disabled)
                    .create::<iceoryx2::service::ipc::Service>()
                    .map_err(IpcError::WaitSet)?,
            ),
        };
        Ok(IpcControllerTransport {
            status: ipc::publisher(&svc.status_controller, s::STATUS_CONTROLLER)?,
            torque: ipc::publisher(&svc.torque, s::TORQUE)?,
            torque_event: ipc::notifier(&svc.torque_event, s::TORQUE_EVENT)?,
            // the newest state only: a controller that fell behind answers the present
            state: ipc::subscriber(&svc.state, 1, s::STATE)?,
            state_event: ipc::listener(&svc.state_event, s::STATE_EVENT)?,
            command: ipc::subscriber(&svc.command, COMMAND_BUFFER, s::COMMAND)?,
            waitset,
        })
    }
}

impl ControllerTransport for IpcControllerTransport {
    fn wait_state(&mut self, timeout_ns: u64) {
        let timeout = core::time::Duration::from_nanos(timeout_ns);
        let (ws, ev) = (&self.waitset, &self.state_event);
        match ws {
            None => ipc::wait(ev, timeout),
            Some(ws) => {
                let _ = crate::alloc_count::ipc_scope(|| {
                    let Ok(guard) = ws.attach_notification(ev) else {
                        return Ok(iceoryx2::waitset::WaitSetRunResult::AllEventsHandled);
                    };
                    ws.wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(&guard) {
                                // drain, or the WaitSet wakes again at once
                                let _ = ev.try_wait(|_| {});
                            }
                            CallbackProgression::Stop
                        },
                        timeout,
                    )
                });
            }
        }
    }
    #[inline]
    fn recv_state(&mut self) -> Option<State> {
        ipc::receive(&self.state)
    }
    #[inline]
    fn recv_command(&mut self) -> Option<Command> {
        ipc::receive(&self.command)
    }
    #[inline]
    fn send_torque(&mut self, t: &Torque) -> bool {
        let sent = ipc::send(&self.torque, *t).is_ok();
        ipc::notify(&self.torque_event);
        sent
    }
    #[inline]
    fn send_status(&mut self, st: &Status) -> bool {
        ipc::send(&self.status, *st).is_ok()
    }
}
