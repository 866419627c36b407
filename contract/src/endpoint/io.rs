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
    /// Real-time: arms the wake-up for the deadline `t_ns` (CLOCK_MONOTONIC) ahead of time, so
    /// that arming a timer (a VM exit on this machine kind) is not paid between publishing a
    /// state and the controller's wake-up. The endpoint calls it before sleeping to t_k.
    fn arm_deadline(&mut self, t_ns: u64);
    /// Real-time: blocks until a torque may have arrived or the absolute time `t_ns` has come.
    fn wait_torque_until(&mut self, t_ns: u64);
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

/// A CLOCK_MONOTONIC timerfd armed for an absolute time: a deadline that costs nothing to wait
/// for once armed (poll on it and the torque event together, no timeout to program).
struct DeadlineTimer {
    fd: i32,
    armed_ns: u64,
}

/// A poll timeout [ms] that ends at or after `t_ns` (rounded up, at least 1, finite).
fn poll_timeout_ms(t_ns: u64) -> i32 {
    let left_ns = t_ns.saturating_sub(crate::rt::now_ns());
    (left_ns.div_ceil(1_000_000).max(1)).min(i32::MAX as u64) as i32
}

impl DeadlineTimer {
    fn new() -> Option<Self> {
        // SAFETY: plain timerfd_create; the fd is owned by the value and closed on drop.
        let fd = unsafe { libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC) };
        (fd >= 0).then_some(DeadlineTimer { fd, armed_ns: 0 })
    }

    fn arm(&mut self, t_ns: u64) {
        if self.armed_ns == t_ns {
            return;
        }
        let spec = libc::itimerspec {
            it_interval: libc::timespec { tv_sec: 0, tv_nsec: 0 },
            it_value: libc::timespec { tv_sec: (t_ns / 1_000_000_000) as _, tv_nsec: (t_ns % 1_000_000_000) as _ },
        };
        // SAFETY: valid fd and spec; the old value is not asked for.
        if unsafe { libc::timerfd_settime(self.fd, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut()) } == 0 {
            self.armed_ns = t_ns;
        }
    }

    /// Consumes an expiry (the fd is non-blocking).
    fn clear(&mut self) {
        let mut n = 0u64;
        // SAFETY: reads 8 bytes into a u64 we own.
        unsafe { libc::read(self.fd, (&mut n as *mut u64).cast(), 8) };
        self.armed_ns = 0;
    }
}

impl Drop for DeadlineTimer {
    fn drop(&mut self) {
        // SAFETY: our own fd, closed once.
        unsafe { libc::close(self.fd) };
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
    /// None if timerfd is refused: the deadline wait falls back to `clock_nanosleep`.
    deadline: Option<DeadlineTimer>,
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
            deadline: DeadlineTimer::new(),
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
    #[inline]
    fn arm_deadline(&mut self, t_ns: u64) {
        if let Some(d) = self.deadline.as_mut() {
            d.arm(t_ns);
        }
    }
    fn wait_torque_until(&mut self, t_ns: u64) {
        use iceoryx2::prelude::FileDescriptorBased;
        let Some(d) = self.deadline.as_mut() else {
            crate::rt::sleep_until_ns(t_ns);
            return;
        };
        d.arm(t_ns);
        // the armed timerfd is the deadline, so the poll needs no timeout of its own (one would
        // program a timer between the state's notify and the controller's turn: see
        // docs/performance.md); if arming failed, the poll's own timeout bounds the wait
        let timeout_ms = if d.armed_ns == t_ns { -1 } else { poll_timeout_ms(t_ns) };
        // SAFETY: the listener's fd lives as long as the listener, which we own.
        let event_fd = unsafe { self.torque_event.file_descriptor().native_handle() };
        let mut fds = [
            libc::pollfd { fd: event_fd, events: libc::POLLIN, revents: 0 },
            libc::pollfd { fd: d.fd, events: libc::POLLIN, revents: 0 },
        ];
        // EINTR just returns; the caller loops
        // SAFETY: two valid pollfds.
        unsafe { libc::poll(fds.as_mut_ptr(), 2, timeout_ms) };
        if fds[1].revents & libc::POLLIN != 0 {
            d.clear();
        }
        if fds[0].revents & libc::POLLIN != 0 {
            crate::alloc_count::ipc_scope(|| {
                let _ = self.torque_event.try_wait(|_| {});
            });
        }
    }
}
