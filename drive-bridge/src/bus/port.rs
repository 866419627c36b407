//! The two threads of a bus and what they touch: the receive loop (SLCAN lines or SocketCAN
//! frames → [`deliver`]), the send loop (the priority lane first, then the torque lane, whose
//! frames from before a latched stop are discarded), and the panic path: Estop frames written
//! straight to each port from the panic hook, with no queue and no thread in between.

use super::shared::{deliver, AxisShared};
use super::BusCounters;
use crate::cansimple::{self, Firmware, Frame};
use crate::slcan;
use contract::rt::now_ns;
use std::io::Read;
use std::os::fd::RawFd;
use std::sync::atomic::Ordering::{Acquire, Relaxed};
use std::sync::atomic::{AtomicBool, AtomicU32};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

pub(super) enum Port {
    Serial(Box<dyn serialport::SerialPort>),
    Socket(Arc<socketcan::CanSocket>),
}

/// What the send thread reads: the priority lane (Estop, the stop's zero torque and IDLE) and
/// the torque lane, each frame of which carries the epoch it was queued in.
pub(super) struct Lanes {
    pub urgent: rtrb::Consumer<Frame>,
    pub normal: rtrb::Consumer<(u32, Frame)>,
    /// Torque frames of an older epoch than this are stale: discarded, never sent.
    pub epoch: Arc<AtomicU32>,
}

/// The next frame to send now, the priority lane first; stale torque frames are discarded
/// (counted) on the way. None: both lanes are empty.
pub(super) fn try_next(l: &mut Lanes, c: &BusCounters) -> Option<Frame> {
    if let Ok(f) = l.urgent.pop() {
        return Some(f);
    }
    while let Ok((e, f)) = l.normal.pop() {
        if e == l.epoch.load(Acquire) {
            return Some(f);
        }
        c.discarded_stale.fetch_add(1, Relaxed);
    }
    None
}

/// The next frame to send; parks until one is queued. None once the producer is gone and both
/// lanes are drained (rtrb keeps what was pushed before it was abandoned: it must still be
/// popped, or the last frames of a close are lost).
pub(super) fn next_frame(l: &mut Lanes, c: &BusCounters) -> Option<Frame> {
    loop {
        if let Some(f) = try_next(l, c) {
            return Some(f);
        }
        if l.urgent.is_abandoned() && l.normal.is_abandoned() {
            // rtrb reads the abandonment with Acquire: what the producer pushed before it
            // went is visible now, and is popped before the thread ends
            if l.urgent.is_empty() && l.normal.is_empty() {
                return None;
            }
            continue;
        }
        // woken by the producer's unpark; the timeout only bounds a missed wake-up
        std::thread::park_timeout(Duration::from_millis(5));
    }
}

/// The send loop over any writer (a port, or a test's recorder): every frame of the lanes in
/// order, counted as written or failed.
pub(super) fn transmit_with(mut write: impl FnMut(&Frame) -> bool, mut lanes: Lanes, c: Arc<BusCounters>) {
    while let Some(f) = next_frame(&mut lanes, &c) {
        if write(&f) {
            c.frames_tx.fetch_add(1, Relaxed);
        } else {
            c.write_errors.fetch_add(1, Relaxed);
        }
    }
}

pub(super) fn transmit(port: Port, lanes: Lanes, c: Arc<BusCounters>) {
    match port {
        Port::Serial(mut p) => {
            let mut out = [0u8; 22];
            transmit_with(
                |f| {
                    let n = slcan::encode(f, &mut out);
                    p.write_all(&out[..n]).is_ok()
                },
                lanes,
                c,
            );
            let _ = p.write_all(b"C\r");
        }
        Port::Socket(s) => transmit_with(|f| write_socket_frame(&s, f), lanes, c),
    }
}

fn write_socket_frame(s: &socketcan::CanSocket, f: &Frame) -> bool {
    use socketcan::{EmbeddedFrame, Socket, StandardId};
    StandardId::new(f.id)
        .and_then(|id| {
            if f.rtr {
                socketcan::CanFrame::new_remote(id, usize::from(f.len))
            } else {
                socketcan::CanFrame::new(id, &f.data[..usize::from(f.len)])
            }
        })
        .is_some_and(|frame| s.write_frame(&frame).is_ok())
}

pub(super) fn receive(
    port: Port,
    fw: Firmware,
    axes: Vec<(u8, Arc<AxisShared>)>,
    c: Arc<BusCounters>,
    stop: Arc<AtomicBool>,
) {
    match port {
        Port::Serial(mut p) => {
            let mut split = slcan::Splitter::default();
            let mut buf = [0u8; 512];
            while !stop.load(Relaxed) {
                let got = p.read(&mut buf);
                if matches!(got, Ok(n) if n > 0) {
                    // what is still waiting behind this read: a backlog makes every value
                    // read old, however fresh its arrival time looks
                    if let Ok(waiting) = p.bytes_to_read() {
                        c.pending_max_bytes.fetch_max(u64::from(waiting), Relaxed);
                    }
                }
                match got {
                    Ok(0) => {}
                    Ok(n) => split.feed(&buf[..n], |l| match l {
                        slcan::Line::Frame(f) => {
                            c.frames_rx.fetch_add(1, Relaxed);
                            deliver(fw, &f, &axes, now_ns());
                        }
                        slcan::Line::Ack => {}
                        slcan::Line::Error => {
                            c.adapter_errors.fetch_add(1, Relaxed);
                        }
                        slcan::Line::Bad => {
                            c.bad_lines.fetch_add(1, Relaxed);
                        }
                    }),
                    Err(e)
                        if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(_) => {
                        c.read_errors.fetch_add(1, Relaxed);
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            }
        }
        Port::Socket(s) => receive_socket(&s, fw, &axes, &c, &stop),
    }
}

fn receive_socket(
    s: &socketcan::CanSocket,
    fw: Firmware,
    axes: &[(u8, Arc<AxisShared>)],
    c: &BusCounters,
    stop: &AtomicBool,
) {
    use socketcan::{EmbeddedFrame, Id, Socket};
    while !stop.load(Relaxed) {
        match s.read_frame() {
            Ok(f) => match f.id() {
                Id::Standard(id) => {
                    c.frames_rx.fetch_add(1, Relaxed);
                    let mut fr = Frame::new(id.as_raw(), f.data());
                    if f.is_remote_frame() {
                        fr = Frame::remote(id.as_raw(), f.dlc() as u8);
                    }
                    deliver(fw, &fr, axes, now_ns());
                }
                Id::Extended(_) => {
                    c.bad_lines.fetch_add(1, Relaxed);
                }
            },
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                ) => {}
            Err(_) => {
                c.read_errors.fetch_add(1, Relaxed);
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

/// The bytes that Estop every axis of one port, ready to write from the panic hook: a port's
/// own descriptor (a dup, never closed, so its number is never reused) and one write per frame.
struct EstopTarget {
    fd: RawFd,
    /// One buffer per write: an SLCAN line (led by `\r`, which ends whatever half line the send
    /// thread left) or a SocketCAN `struct can_frame`.
    writes: Vec<Vec<u8>>,
}

fn targets() -> &'static Mutex<Vec<EstopTarget>> {
    static T: OnceLock<Mutex<Vec<EstopTarget>>> = OnceLock::new();
    T.get_or_init(|| Mutex::new(Vec::new()))
}

/// Registers the Estop frames of `nodes` on the port `fd` (duplicated here) for the panic hook.
pub(super) fn register_estop(fd: RawFd, socket: bool, nodes: &[u8]) -> std::io::Result<()> {
    // SAFETY: dup of a descriptor the caller holds open; the copy is ours and never closed.
    let dup = unsafe { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, 0) };
    if dup < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let writes = nodes
        .iter()
        .map(|&n| {
            let f = cansimple::estop(n);
            if socket {
                can_frame_bytes(&f)
            } else {
                let mut out = [0u8; 22];
                let len = slcan::encode(&f, &mut out);
                [b"\r".as_slice(), &out[..len]].concat()
            }
        })
        .collect();
    targets().lock().unwrap_or_else(|p| p.into_inner()).push(EstopTarget { fd: dup, writes });
    Ok(())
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

/// Writes every registered Estop frame to its port at once (from the panic hook: no queue, no
/// thread, no allocation). Each is one write(2), which a tty or a CAN socket never interleaves
/// with the send thread's own writes. Returns the frames written.
pub fn estop_now() -> usize {
    // try_lock: a panic while registering must not deadlock its own hook
    let Ok(t) = targets().try_lock() else { return 0 };
    let mut n = 0;
    for target in t.iter() {
        for w in &target.writes {
            // SAFETY: our own descriptor and a buffer we own.
            if unsafe { libc::write(target.fd, w.as_ptr().cast(), w.len()) } == w.len() as isize {
                n += 1;
            }
        }
    }
    n
}

/// Installs the panic hook that Estops every registered axis before the process ends (release
/// builds abort on panic: no Drop runs, so nothing else would disarm the drives).
pub fn install_panic_estop() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let n = estop_now();
        peer::say!("drive-bridge: panic: Estop written to the ports ({n} frames)");
        previous(info);
    }));
}
