//! The two threads of a bus and what they touch: the receive loop (SLCAN lines or SocketCAN
//! frames → [`deliver`]) and the send loop (the priority lane first, then the torque lane, whose
//! frames from before a latched stop are discarded; nothing once the crash path has begun,
//! [`super::crash`]).

use super::crash::{Gate, GATE};
use super::shared::{deliver, AxisShared};
use super::BusCounters;
use crate::cansimple::{Firmware, Frame};
use crate::slcan;
use contract::rt::now_ns;
use std::io::Read;
use std::sync::atomic::Ordering::{Acquire, Relaxed};
use std::sync::atomic::{AtomicBool, AtomicU32};
use std::sync::Arc;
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
/// With the frame: whether it came from the priority lane (a stop frame: [`STOP_WRITE_TRIES`]).
pub(super) fn try_next(l: &mut Lanes, c: &BusCounters) -> Option<(Frame, bool)> {
    if let Ok(f) = l.urgent.pop() {
        return Some((f, true));
    }
    while let Ok((e, f)) = l.normal.pop() {
        if e == l.epoch.load(Acquire) {
            return Some((f, false));
        }
        c.discarded_stale.fetch_add(1, Relaxed);
    }
    None
}

/// Tries a priority-lane frame (Estop, the stop's zero torque and IDLE) gets before it counts as
/// a write error, [`STOP_RETRY_PAUSE`] apart: a stop frame is worth the wait a torque frame is
/// not (the next tick's torque replaces a lost one; nothing replaces a lost IDLE). With the
/// port's 5 ms write timeout, at most ~60 ms.
pub const STOP_WRITE_TRIES: u32 = 10;
const STOP_RETRY_PAUSE: Duration = Duration::from_millis(1);

/// The next frame to send; parks until one is queued. None once the producer is gone and both
/// lanes are drained (rtrb keeps what was pushed before it was abandoned: it must still be
/// popped, or the last frames of a close are lost).
pub(super) fn next_frame(l: &mut Lanes, c: &BusCounters) -> Option<(Frame, bool)> {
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
/// order, counted as written or failed. Once the crash path has closed `gate`, nothing more is
/// written: the frames still queued are drained and counted as suppressed.
pub(super) fn transmit_with(gate: &Gate, mut write: impl FnMut(&Frame) -> bool, mut lanes: Lanes, c: Arc<BusCounters>) {
    while let Some((f, stop_frame)) = next_frame(&mut lanes, &c) {
        let Some(_writing) = gate.begin_write() else {
            c.suppressed_after_estop.fetch_add(1, Relaxed);
            continue;
        };
        let mut written = write(&f);
        let mut tries = 1;
        while !written && stop_frame && tries < STOP_WRITE_TRIES && !gate.is_closed() {
            c.stop_write_retries.fetch_add(1, Relaxed);
            std::thread::sleep(STOP_RETRY_PAUSE);
            written = write(&f);
            tries += 1;
        }
        if written {
            c.frames_tx.fetch_add(1, Relaxed);
        } else {
            c.write_errors.fetch_add(1, Relaxed);
        }
    }
}

pub(super) fn transmit(port: Port, lanes: Lanes, c: Arc<BusCounters>) {
    match port {
        Port::Serial(mut p) => {
            // led by `\r` when the line before was cut (a write timed out part way): the
            // adapter drops the broken line instead of reading it into the next frame
            let (mut line, mut out) = ([0u8; 23], [0u8; 22]);
            let mut dirty = false;
            transmit_with(
                &GATE,
                |f| {
                    let lead = usize::from(dirty);
                    line[0] = b'\r';
                    let n = slcan::encode(f, &mut out);
                    line[1..=n].copy_from_slice(&out[..n]);
                    dirty = p.write_all(&line[1 - lead..=n]).is_err();
                    !dirty
                },
                lanes,
                c,
            );
            if let Some(_writing) = GATE.begin_write() {
                let _ = p.write_all(if dirty { b"\rC\r".as_slice() } else { b"C\r".as_slice() });
            }
        }
        Port::Socket(s) => transmit_with(&GATE, |f| write_socket_frame(&s, f), lanes, c),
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
