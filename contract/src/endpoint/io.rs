//! The endpoint's clock and transport, as traits so that unit tests drive it tick by tick on a
//! virtual clock with no iceoryx2 and no sleeps; and their real implementations: CLOCK_MONOTONIC
//! with absolute sleeps, and the contract's iceoryx2 services.

use crate::ipc::{self, IpcError, Services};
use crate::names::{service as s, COMMAND_BUFFER, PLANT_TORQUE_BUFFER};
use crate::payload::{Command, State, Status, Torque};

/// Time for the endpoint: CLOCK_MONOTONIC in a real plant, virtual in tests.
pub trait Clock {
    fn now_ns(&mut self) -> u64;
    /// Sleeps until `t_ns` (absolute); returns at once if it has passed.
    fn sleep_until_ns(&mut self, t_ns: u64);
}

/// The plant's side of the services. Every send reports whether it worked.
pub trait PlantTransport {
    /// Publishes state k and wakes the controller.
    fn send_state(&mut self, s: &State) -> bool;
    fn recv_torque(&mut self) -> Option<Torque>;
    fn recv_command(&mut self) -> Option<Command>;
    fn send_status(&mut self, s: &Status) -> bool;
    /// Lockstep: blocks until a torque may have arrived, at most `timeout_ns`.
    fn wait_torque(&mut self, timeout_ns: u64);
}

/// CLOCK_MONOTONIC, `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Debug, Default, Clone, Copy)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    #[inline]
    fn now_ns(&mut self) -> u64 {
        crate::rt::now_ns()
    }
    #[inline]
    fn sleep_until_ns(&mut self, t_ns: u64) {
        crate::rt::sleep_until_ns(t_ns)
    }
}

/// The plant's ports on the contract's iceoryx2 services.
pub struct IpcPlantTransport {
    state: ipc::Pub<State>,
    state_event: ipc::Notifier,
    torque: ipc::Sub<Torque>,
    torque_event: ipc::Listener,
    command: ipc::Sub<Command>,
    status: ipc::Pub<Status>,
}

impl IpcPlantTransport {
    pub fn open(svc: &Services) -> Result<Self, IpcError> {
        Ok(IpcPlantTransport {
            status: ipc::publisher(&svc.status_plant, s::STATUS_PLANT)?,
            state: ipc::publisher(&svc.state, s::STATE)?,
            state_event: ipc::notifier(&svc.state_event, s::STATE_EVENT)?,
            torque: ipc::subscriber(&svc.torque, PLANT_TORQUE_BUFFER, s::TORQUE)?,
            torque_event: ipc::listener(&svc.torque_event, s::TORQUE_EVENT)?,
            command: ipc::subscriber(&svc.command, COMMAND_BUFFER, s::COMMAND)?,
        })
    }
}

impl PlantTransport for IpcPlantTransport {
    #[inline]
    fn send_state(&mut self, st: &State) -> bool {
        let sent = ipc::send(&self.state, *st).is_ok();
        // the sample is delivered even if the wake-up fails; the controller's wait times out
        ipc::notify(&self.state_event);
        sent
    }
    #[inline]
    fn recv_torque(&mut self) -> Option<Torque> {
        ipc::receive(&self.torque)
    }
    #[inline]
    fn recv_command(&mut self) -> Option<Command> {
        ipc::receive(&self.command)
    }
    #[inline]
    fn send_status(&mut self, st: &Status) -> bool {
        ipc::send(&self.status, *st).is_ok()
    }
    #[inline]
    fn wait_torque(&mut self, timeout_ns: u64) {
        ipc::wait(&self.torque_event, core::time::Duration::from_nanos(timeout_ns));
    }
}
