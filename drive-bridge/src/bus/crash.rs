//! The crash path: when the bridge dies in a way no Drop survives (a panic, which aborts in
//! release builds; SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT, SIGQUIT; a stack overflow or an
//! allocation failure, which end in SIGSEGV or SIGABRT), every registered axis gets its Estop
//! straight on its port, and nothing after it.
//!
//! How, and why each part:
//! - **[`GATE`] closes the send thread.** It is set first; the send thread checks it before
//!   every write and writes nothing once it is set. A send thread still in a write when the
//!   crash comes is waited for (bounded, [`IN_FLIGHT_WAIT_NS`]): its line is finished before the
//!   Estop, never cut by it. Queued frames (during start-up: Clear_Errors and
//!   Set_Axis_State(CLOSED_LOOP), which would clear the Estop and re-arm) never go out.
//! - **Pre-built bytes, our own descriptors.** At registration each port's Estop frames are
//!   encoded once (an SLCAN line led by `\r`, which ends any half line, or a `struct
//!   can_frame`) and leaked into a fixed table of slots read with atomics: the crash path
//!   allocates nothing, takes no lock and calls only async-signal-safe functions (`write`,
//!   `send`, `poll`, `clock_gettime`, `nanosleep`), so a signal handler can run it.
//! - **Never blocks for ever.** An SLCAN adapter's tty is opened a second time, non-blocking,
//!   for this path alone (a blocking tty write waits for ever on a stalled adapter); a CAN
//!   socket is written with `MSG_DONTWAIT`. Partial writes, EINTR and EAGAIN are retried under
//!   `poll` until a deadline ([`WRITE_BUDGET_NS`] per port).
//! - **Twice.** The Estops are written, one frame time is waited ([`REPEAT_AFTER_NS`]), and
//!   they are written again: a frame that was on the wire as the first went is followed by the
//!   second.

use crate::cansimple::{self, Frame};
use crate::slcan;
use std::os::fd::RawFd;
use std::sync::atomic::Ordering::{Acquire, Relaxed, Release, SeqCst};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU32};

/// The send threads' gate: closed once the crash path has begun (they write nothing more), and
/// a count of the writes in progress (the crash path lets them finish their line).
pub struct Gate {
    estopped: AtomicBool,
    in_flight: AtomicU32,
}

/// The process's gate ([`Gate`]).
pub static GATE: Gate = Gate::new();

impl Gate {
    pub const fn new() -> Gate {
        Gate { estopped: AtomicBool::new(false), in_flight: AtomicU32::new(0) }
    }

    /// The send thread's side: Some(guard) while it may write one frame; None once the gate is
    /// closed (the frame is not written). The guard's Drop ends the write.
    pub fn begin_write(&self) -> Option<InFlight<'_>> {
        self.in_flight.fetch_add(1, SeqCst);
        if self.estopped.load(SeqCst) {
            self.in_flight.fetch_sub(1, SeqCst);
            return None;
        }
        Some(InFlight(self))
    }

    /// Closes the gate and waits, at most `within_ns`, for the writes in progress to end; false
    /// if one still runs (it is the crashing thread's own, or stuck).
    pub fn close(&self, within_ns: u64) -> bool {
        self.estopped.store(true, SeqCst);
        let until = now_ns() + within_ns;
        while self.in_flight.load(SeqCst) > 0 {
            if now_ns() >= until {
                return false;
            }
            nap_ns(50_000);
        }
        true
    }

    pub fn is_closed(&self) -> bool {
        self.estopped.load(SeqCst)
    }
}

impl Default for Gate {
    fn default() -> Self {
        Gate::new()
    }
}

/// A send thread's write in progress ([`Gate::begin_write`]).
pub struct InFlight<'a>(&'a Gate);

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Release);
    }
}

/// How long the crash path waits for a send thread to finish the line it is writing [ns].
pub const IN_FLIGHT_WAIT_NS: u64 = 20_000_000;
/// How long the crash path may spend on one port's Estops, each time [ns].
pub const WRITE_BUDGET_NS: u64 = 20_000_000;
/// The wait between the two rounds of Estops: one CAN frame at 125 kbit/s and more [ns].
pub const REPEAT_AFTER_NS: u64 = 1_000_000;

/// Ports the crash path can hold (a bridge has one per bus).
const SLOTS: usize = 16;

/// One port's Estop frames, ready to write.
struct Target {
    fd: RawFd,
    socket: bool,
    /// One buffer per write: an axis's Estop.
    writes: Vec<Vec<u8>>,
}

#[allow(clippy::declare_interior_mutable_const)]
const EMPTY: AtomicPtr<Target> = AtomicPtr::new(std::ptr::null_mut());
static TARGETS: [AtomicPtr<Target>; SLOTS] = [EMPTY; SLOTS];

/// Why a port could not be registered.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("opening {device} a second time for the crash path's Estop")]
    Open { device: String, source: std::io::Error },
    #[error("duplicating the CAN socket for the crash path's Estop")]
    Dup(#[source] std::io::Error),
    #[error("more than {SLOTS} ports: the crash path holds no more")]
    Full,
}

/// Registers an SLCAN adapter's tty at `device` (opened here a second time, non-blocking and
/// write-only, and never closed) with the Estops of `nodes`. Open it before the port proper:
/// the serial port's exclusive mode refuses a later open by anyone but root.
pub fn register_tty(device: &str, nodes: &[u8]) -> Result<(), RegisterError> {
    let open_err = |source| RegisterError::Open { device: device.to_string(), source };
    let path = std::ffi::CString::new(device).map_err(|_| open_err(std::io::ErrorKind::InvalidInput.into()))?;
    // SAFETY: open(2) of a path we own the bytes of.
    let fd = unsafe { libc::open(path.as_ptr(), libc::O_WRONLY | libc::O_NONBLOCK | libc::O_NOCTTY | libc::O_CLOEXEC) };
    if fd < 0 {
        return Err(open_err(std::io::Error::last_os_error()));
    }
    let writes = slcan_estops(nodes);
    push(Target { fd, socket: false, writes })
}

/// The SLCAN lines of `nodes`' Estops, each led by `\r` (which ends any half line before it).
fn slcan_estops(nodes: &[u8]) -> Vec<Vec<u8>> {
    nodes
        .iter()
        .map(|&n| {
            let mut out = [0u8; 22];
            let len = slcan::encode(&cansimple::estop(n), &mut out);
            [b"\r".as_slice(), &out[..len]].concat()
        })
        .collect()
}

/// Registers a CAN socket (duplicated here; the copy is never closed) with the Estops of
/// `nodes`.
pub fn register_socket(fd: RawFd, nodes: &[u8]) -> Result<(), RegisterError> {
    // SAFETY: dup of a descriptor the caller holds open; the copy is ours and never closed.
    let dup = unsafe { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, 0) };
    if dup < 0 {
        return Err(RegisterError::Dup(std::io::Error::last_os_error()));
    }
    let writes = nodes.iter().map(|&n| can_frame_bytes(&cansimple::estop(n))).collect();
    push(Target { fd: dup, socket: true, writes })
}

/// Registers an already open descriptor written as an SLCAN line (tests: a pipe).
#[cfg(test)]
pub fn register_fd(fd: RawFd, nodes: &[u8]) -> Result<(), RegisterError> {
    let writes = slcan_estops(nodes);
    push(Target { fd, socket: false, writes })
}

fn push(t: Target) -> Result<(), RegisterError> {
    let p = Box::into_raw(Box::new(t));
    for slot in &TARGETS {
        if slot.compare_exchange(std::ptr::null_mut(), p, SeqCst, Relaxed).is_ok() {
            return Ok(());
        }
    }
    // SAFETY: `p` came from Box::into_raw above and was stored nowhere.
    drop(unsafe { Box::from_raw(p) });
    Err(RegisterError::Full)
}

/// Linux's `struct can_frame` of a standard data frame: id, length, three bytes of padding and
/// reserved fields, eight data bytes.
fn can_frame_bytes(f: &Frame) -> Vec<u8> {
    let mut b = vec![0u8; 16];
    b[..4].copy_from_slice(&u32::from(f.id).to_ne_bytes());
    b[4] = f.len;
    b[8..8 + usize::from(f.len)].copy_from_slice(&f.data[..usize::from(f.len)]);
    b
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime into our own struct (async-signal-safe).
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn nap_ns(ns: u64) {
    let ts = libc::timespec { tv_sec: (ns / 1_000_000_000) as libc::time_t, tv_nsec: (ns % 1_000_000_000) as _ };
    // SAFETY: nanosleep with our own struct (async-signal-safe); an early wake is harmless.
    unsafe { libc::nanosleep(&ts, std::ptr::null_mut()) };
}

fn errno() -> i32 {
    // SAFETY: the thread's errno (async-signal-safe to read).
    unsafe { *libc::__errno_location() }
}

/// Writes all of `buf` to `fd` before `deadline_ns`: partial writes continued, EINTR retried,
/// EAGAIN waited out under `poll`. False if it could not be (the deadline, or an error).
fn write_all_until(fd: RawFd, socket: bool, buf: &[u8], deadline_ns: u64) -> bool {
    let mut off = 0;
    while off < buf.len() {
        let rest = &buf[off..];
        // SAFETY: our own descriptor and a buffer we own.
        let r = unsafe {
            if socket {
                libc::send(fd, rest.as_ptr().cast(), rest.len(), libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL)
            } else {
                libc::write(fd, rest.as_ptr().cast(), rest.len())
            }
        };
        if r > 0 {
            off += r as usize;
            continue;
        }
        let e = errno();
        if r < 0 && e == libc::EINTR {
            continue;
        }
        let now = now_ns();
        if now >= deadline_ns || (r < 0 && e != libc::EAGAIN && e != libc::EWOULDBLOCK && e != libc::ENOBUFS) {
            return false;
        }
        let mut p = libc::pollfd { fd, events: libc::POLLOUT, revents: 0 };
        let ms = ((deadline_ns - now) / 1_000_000).max(1) as i32;
        // SAFETY: poll of one pollfd we own (async-signal-safe). ENOBUFS on a CAN socket is
        // not signalled by poll: the wait is bounded by `ms` all the same.
        unsafe { libc::poll(&mut p, 1, ms.min(2)) };
    }
    true
}

/// One round: every registered port's Estops. Returns the frames written whole.
pub(crate) fn estop_round() -> usize {
    let mut n = 0;
    for slot in &TARGETS {
        let p = slot.load(Acquire);
        if p.is_null() {
            continue;
        }
        // SAFETY: a leaked Box, never freed, never written after it was published.
        let t = unsafe { &*p };
        let deadline = now_ns() + WRITE_BUDGET_NS;
        for w in &t.writes {
            if write_all_until(t.fd, t.socket, w, deadline) {
                n += 1;
            }
        }
    }
    n
}

/// The crash path: closes the send thread, waits (bounded) for a line in flight to finish,
/// writes every registered Estop, waits one frame time and writes them again. Async-signal-
/// safe; callable more than once (the Estops go out each time). Returns the frames written.
pub fn estop_now() -> usize {
    GATE.close(IN_FLIGHT_WAIT_NS);
    let first = estop_round();
    nap_ns(REPEAT_AFTER_NS);
    first + estop_round()
}

/// The signals the crash path answers: the faults, abort (a release build's panic, an
/// allocation failure) and quit.
pub const FATAL_SIGNALS: [libc::c_int; 6] =
    [libc::SIGSEGV, libc::SIGBUS, libc::SIGILL, libc::SIGFPE, libc::SIGABRT, libc::SIGQUIT];

extern "C" fn on_fatal_signal(sig: libc::c_int) {
    estop_now();
    const SAID: &[u8] = b"drive-bridge: fatal signal: Estop written to the ports twice; nothing is sent after it\n";
    // SAFETY: write(2) of a static buffer to stderr (async-signal-safe); a failure is ignored.
    unsafe { libc::write(2, SAID.as_ptr().cast(), SAID.len()) };
    // the handler was reset to the default on entry (SA_RESETHAND): the signal, raised again,
    // ends the process as it would have (a core, the signal's exit status)
    // SAFETY: raise(3) is async-signal-safe.
    unsafe { libc::raise(sig) };
}

/// Installs the crash path: the panic hook (the Estops, a line, then the previous hook) and a
/// `sigaction` handler of each of [`FATAL_SIGNALS`] on the alternate signal stack (a stack
/// overflow still runs it). Returns the signals whose handler could not be installed.
pub fn install() -> Vec<libc::c_int> {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let n = estop_now();
        peer::say!("drive-bridge: panic: Estop written to the ports twice ({n} frames); nothing is sent after it");
        previous(info);
    }));
    let mut refused = Vec::new();
    for sig in FATAL_SIGNALS {
        // SAFETY: a zeroed sigaction filled in below; the handler only calls async-signal-safe
        // functions (estop_now) and raise.
        let ok = unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_fatal_signal as extern "C" fn(libc::c_int) as usize;
            sa.sa_flags = libc::SA_ONSTACK | libc::SA_RESETHAND;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut()) == 0
        };
        if !ok {
            refused.push(sig);
        }
    }
    refused
}

/// A test hook (the bridge's hidden `--test-crash KIND@TICK`): die at a tick of the run, so a
/// test sees the crash path on a real bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TestCrash {
    pub at_tick: u64,
    pub kind: CrashKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrashKind {
    /// A panic (unwinds in a debug build, aborts in a release build).
    Panic,
    /// `abort()`: SIGABRT, as a release build's panic or an allocation failure ends.
    Abort,
}

impl std::str::FromStr for TestCrash {
    type Err = String;
    fn from_str(s: &str) -> Result<TestCrash, String> {
        let (kind, tick) = s.split_once('@').ok_or_else(|| format!("`{s}`: KIND@TICK (panic@500, abort@500)"))?;
        let kind = match kind {
            "panic" => CrashKind::Panic,
            "abort" => CrashKind::Abort,
            _ => return Err(format!("`{kind}`: panic or abort")),
        };
        let at_tick = tick.parse().map_err(|e| format!("`{tick}`: a tick number ({e})"))?;
        Ok(TestCrash { at_tick, kind })
    }
}

impl TestCrash {
    /// Dies as asked when `k` is its tick.
    pub fn at(self, k: u64) {
        if k == self.at_tick {
            match self.kind {
                CrashKind::Panic => panic!("--test-crash: a panic at tick {k}, as asked"),
                CrashKind::Abort => std::process::abort(),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A closed gate lets no write begin; a write in progress is waited for (and `close` says
    /// when it did not end in time).
    #[test]
    fn the_gate_waits_for_the_write_in_flight_and_then_lets_none_begin() {
        let gate: &'static Gate = Box::leak(Box::new(Gate::new()));
        let w = gate.begin_write().expect("open");
        assert!(!gate.close(2_000_000), "a write in flight: not ended within 2 ms");
        assert!(gate.is_closed() && gate.begin_write().is_none());
        let done = Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let t = std::thread::spawn(move || {
            // the crash path waits here until the write below ends
            let ended = gate.close(10_000_000_000);
            (ended, d.load(SeqCst))
        });
        done.store(true, SeqCst);
        drop(w);
        let (ended, write_was_done) = t.join().unwrap();
        assert!(ended && write_was_done);
    }

    #[test]
    fn a_test_crash_parses_and_bad_ones_name_the_part() {
        assert_eq!("panic@500".parse(), Ok(TestCrash { at_tick: 500, kind: CrashKind::Panic }));
        assert_eq!("abort@1".parse(), Ok(TestCrash { at_tick: 1, kind: CrashKind::Abort }));
        assert!("boom@1".parse::<TestCrash>().unwrap_err().contains("boom"));
        assert!("panic".parse::<TestCrash>().unwrap_err().contains("KIND@TICK"));
        assert!("panic@x".parse::<TestCrash>().unwrap_err().contains("`x`"));
    }

    /// A write that cannot finish (a full pipe, as a stalled adapter's tty) gives up at its
    /// deadline instead of blocking.
    #[test]
    fn a_write_that_cannot_finish_gives_up_at_its_deadline() {
        let mut fds = [0i32; 2];
        // SAFETY: a non-blocking pipe of our own; closed below.
        assert_eq!(unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_NONBLOCK) }, 0);
        let big = vec![b'x'; 1 << 20];
        // fill it
        while write_all_until(fds[1], false, &big[..4096], now_ns()) {}
        assert!(!write_all_until(fds[1], false, b"\rframe\r", now_ns() + 3_000_000));
        // SAFETY: our own pipe.
        unsafe {
            libc::close(fds[0]);
            libc::close(fds[1]);
        }
    }
}
