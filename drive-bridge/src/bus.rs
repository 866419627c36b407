//! The CAN buses: one transport per `[[bus]]` (SLCAN over a serial port, or SocketCAN), a
//! receive thread and a send thread each. The tick thread never touches the port: it reads the
//! latest feedback from atomics ([`AxisShared`]) and hands frames to the send thread through a
//! wait-free single-producer ring (`rtrb`; a full ring is a counted bus error, never a wait), then
//! unparks it (a futex wake, no lock).

use crate::cansimple::{self, Firmware, Frame, Msg};
use crate::config::{BusConfig, Transport};
use crate::slcan;
use contract::rt::now_ns;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};
use std::time::Duration;
use thiserror::Error;

/// Two 32-bit values in one atomic word, with the time they arrived: what the receive thread
/// hands the tick (which never waits for it). Each value pair is written at once, so the tick
/// never sees half of one frame and half of another.
#[derive(Debug, Default)]
pub struct Pair {
    bits: AtomicU64,
    /// When the last one arrived [ns]; 0 = never.
    pub at_ns: AtomicU64,
}

impl Pair {
    pub fn store(&self, a: u32, b: u32, now_ns: u64) {
        self.bits.store((u64::from(a) << 32) | u64::from(b), Relaxed);
        self.at_ns.store(now_ns, Relaxed);
    }
    pub fn words(&self) -> (u32, u32) {
        let v = self.bits.load(Relaxed);
        ((v >> 32) as u32, v as u32)
    }
    pub fn floats(&self) -> (f32, f32) {
        let (a, b) = self.words();
        (f32::from_bits(a), f32::from_bits(b))
    }
    pub fn seen(&self) -> bool {
        self.at_ns.load(Relaxed) != 0
    }
}

/// The latest feedback of one axis, written by the receive thread, read by the tick.
#[derive(Debug, Default)]
pub struct AxisShared {
    /// f32 position [rev] << 32 | f32 velocity [rev/s], as bits.
    pub encoder: AtomicU64,
    /// When the last encoder estimate arrived [ns]; 0 = never.
    pub encoder_ns: AtomicU64,
    /// Procedure result << 40 | axis error << 8 | axis state, from the last heartbeat (the
    /// procedure result is 0.6's; 0 on 0.5.6).
    pub heartbeat: AtomicU64,
    pub heartbeat_ns: AtomicU64,
    /// 0.6 Get_Version: the frame's 8 bytes as the two words (bytes 0–3, 4–7).
    pub version: Pair,
    /// 0.6 Get_Error: active errors, disarm reason.
    pub error: Pair,
    /// 0.6 Get_Torques: target, estimate [N·m] as f32 bits.
    pub torques: Pair,
    /// Get_Bus_Voltage_Current: [V], [A].
    pub bus: Pair,
    /// 0.6 Get_Temperature: FET, motor [°C].
    pub temperature: Pair,
}

impl AxisShared {
    pub fn encoder(&self) -> (f32, f32) {
        let v = self.encoder.load(Relaxed);
        (f32::from_bits((v >> 32) as u32), f32::from_bits(v as u32))
    }
    /// (axis error, axis state).
    pub fn heartbeat(&self) -> (u32, u8) {
        let v = self.heartbeat.load(Relaxed);
        ((v >> 8) as u32, v as u8)
    }
    /// The procedure result of the last 0.6 heartbeat.
    pub fn procedure_result(&self) -> u8 {
        (self.heartbeat.load(Relaxed) >> 40) as u8
    }
    /// The Get_Version answer, once one came.
    pub fn version(&self) -> Option<cansimple::Version> {
        if !self.version.seen() {
            return None;
        }
        let (a, b) = self.version.words();
        let [p, h0, h1, h2] = a.to_le_bytes();
        let [f0, f1, f2, u] = b.to_le_bytes();
        Some(cansimple::Version { protocol: p, hw: [h0, h1, h2], fw: [f0, f1, f2], fw_unreleased: u })
    }
}

/// Counters of one bus (all monotonic).
#[derive(Debug, Default)]
pub struct BusCounters {
    pub frames_rx: AtomicU64,
    pub frames_tx: AtomicU64,
    /// Lines the adapter sent that were no frame (garbage, extended ids, corrupted frames).
    pub bad_lines: AtomicU64,
    /// BEL: the adapter refused something.
    pub adapter_errors: AtomicU64,
    /// The send channel was full (the tick did not wait).
    pub send_overflow: AtomicU64,
    pub write_errors: AtomicU64,
    pub read_errors: AtomicU64,
}

impl BusCounters {
    /// Errors that make the bus unusable: write/read failures and a full send channel.
    pub fn hard_errors(&self) -> u64 {
        self.write_errors.load(Relaxed) + self.read_errors.load(Relaxed) + self.send_overflow.load(Relaxed)
    }
}

#[derive(Debug, Error)]
pub enum BusError {
    #[error("bus `{bus}`: opening serial device {device}")]
    Serial {
        bus: String,
        device: String,
        #[source]
        source: serialport::Error,
    },
    #[error("bus `{bus}`: SocketCAN interface {device} (no such interface? this machine has no vcan module)")]
    Socket {
        bus: String,
        device: String,
        #[source]
        source: std::io::Error,
    },
    #[error("bus `{bus}`: initialising the SLCAN adapter on {device}")]
    Init {
        bus: String,
        device: String,
        #[source]
        source: std::io::Error,
    },
}

enum Port {
    Serial(Box<dyn serialport::SerialPort>),
    Socket(Arc<socketcan::CanSocket>),
}

/// One open bus with its two threads.
pub struct Bus {
    pub name: String,
    tx: Option<rtrb::Producer<Frame>>,
    tx_thread: Thread,
    pub counters: Arc<BusCounters>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

/// Frames the send channel holds: 256 ticks of 4 axes. A stall of the send thread, or of the
/// whole machine (after which the tick catches up on the overdue ticks back to back while the
/// send thread still waits for a CPU; this VM stalls for up to ~165 ms), is ridden out at the
/// price of late frames. A queue that fills anyway is a bus fault. (With 64 ticks, a 150 ms
/// stop of the whole rig, SIGSTOP then SIGCONT, overflowed it in 2 of 4 trials; with 256 ticks
/// 0 of 3, and 0 of 2 for 200 ms.)
const SEND_QUEUE: usize = 1024;

impl Bus {
    /// Opens the transport of `cfg`; `axes` are (node id, shared feedback) of the axes on it.
    pub fn open(cfg: &BusConfig, fw: Firmware, axes: Vec<(u8, Arc<AxisShared>)>) -> Result<Bus, BusError> {
        let (reader, writer) = match cfg.transport {
            Transport::Slcan => {
                let mut p = serialport::new(&cfg.device, 115_200)
                    .timeout(Duration::from_millis(5))
                    .open()
                    .map_err(|source| BusError::Serial { bus: cfg.name.clone(), device: cfg.device.clone(), source })?;
                let code = slcan::bitrate_code(cfg.bitrate).unwrap_or(8);
                let init = format!("C\rS{code}\rO\r");
                p.write_all(init.as_bytes()).map_err(|source| BusError::Init {
                    bus: cfg.name.clone(),
                    device: cfg.device.clone(),
                    source,
                })?;
                let r = p.try_clone().map_err(|source| BusError::Serial {
                    bus: cfg.name.clone(),
                    device: cfg.device.clone(),
                    source,
                })?;
                (Port::Serial(r), Port::Serial(p))
            }
            Transport::Socketcan => {
                use socketcan::Socket;
                let s = socketcan::CanSocket::open(&cfg.device).map_err(|source| BusError::Socket {
                    bus: cfg.name.clone(),
                    device: cfg.device.clone(),
                    source,
                })?;
                let _ = s.set_read_timeout(Duration::from_millis(5));
                let s = Arc::new(s);
                (Port::Socket(s.clone()), Port::Socket(s))
            }
        };
        let counters = Arc::new(BusCounters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = rtrb::RingBuffer::<Frame>::new(SEND_QUEUE);
        let (c1, s1) = (counters.clone(), stop.clone());
        let t_rx = std::thread::Builder::new()
            .name(format!("can-rx-{}", cfg.name))
            .spawn(move || {
                contract::alloc_count::mark_aux_thread();
                receive(reader, fw, axes, c1, s1)
            })
            .expect("spawning the receive thread");
        let c2 = counters.clone();
        let t_tx = std::thread::Builder::new()
            .name(format!("can-tx-{}", cfg.name))
            .spawn(move || {
                contract::alloc_count::mark_aux_thread();
                transmit(writer, rx, c2)
            })
            .expect("spawning the send thread");
        let tx_thread = t_tx.thread().clone();
        Ok(Bus { name: cfg.name.clone(), tx: Some(tx), tx_thread, counters, stop, threads: vec![t_rx, t_tx] })
    }

    /// Hands a frame to the send thread without waiting; false (and counted) if the queue is full.
    #[inline]
    pub fn try_send(&mut self, f: Frame) -> bool {
        match self.tx.as_mut().map(|t| t.push(f)) {
            Some(Ok(())) => {
                self.tx_thread.unpark();
                true
            }
            _ => {
                self.counters.send_overflow.fetch_add(1, Relaxed);
                false
            }
        }
    }

    /// Off the tick path (start-up, shutdown): waits for room in the queue.
    pub fn send(&mut self, f: Frame) {
        while let Some(t) = self.tx.as_mut() {
            if t.push(f).is_ok() {
                self.tx_thread.unpark();
                return;
            }
            self.tx_thread.unpark();
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// SCHED_FIFO at `priority` for this bus's receive and send threads (`--rt`): the tick
    /// hands its frames to them and reads the feedback they deliver, so a frame waiting behind a
    /// normal-priority process is a late tick just as a late tick thread is.
    pub fn set_fifo(&self, priority: u8) -> Result<(), String> {
        use std::os::unix::thread::JoinHandleExt;
        for t in &self.threads {
            contract::rt::set_fifo_of(t.as_pthread_t(), priority)?;
        }
        Ok(())
    }

    /// A bus with no port and no threads: the test holds the send queue's consumer end and so
    /// decides when it is full.
    #[cfg(test)]
    pub fn detached(name: &str) -> (Bus, rtrb::Consumer<Frame>) {
        let (tx, rx) = rtrb::RingBuffer::<Frame>::new(SEND_QUEUE);
        let bus = Bus {
            name: name.into(),
            tx: Some(tx),
            tx_thread: std::thread::current(),
            counters: Arc::new(BusCounters::default()),
            stop: Arc::new(AtomicBool::new(false)),
            threads: Vec::new(),
        };
        (bus, rx)
    }

    /// Flushes the send queue and stops both threads.
    pub fn close(&mut self) {
        self.tx = None; // the send thread drains what is queued, then ends
        self.tx_thread.unpark();
        self.stop.store(true, Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Bus {
    fn drop(&mut self) {
        self.close();
    }
}

fn deliver(fw: Firmware, f: &Frame, axes: &[(u8, Arc<AxisShared>)]) {
    let now = now_ns();
    let Some((_, a)) = axes.iter().find(|(n, _)| *n == f.node()) else { return };
    let bits = |x: f32| x.to_bits();
    match cansimple::decode(fw, f) {
        Msg::Encoder { pos_rev, vel_revps, .. } => {
            a.encoder.store((u64::from(pos_rev.to_bits()) << 32) | u64::from(vel_revps.to_bits()), Relaxed);
            a.encoder_ns.store(now, Relaxed);
        }
        Msg::Heartbeat { axis_error, state, procedure_result, .. } => {
            let pr = u64::from(procedure_result.unwrap_or(0));
            a.heartbeat.store((pr << 40) | (u64::from(axis_error) << 8) | u64::from(state), Relaxed);
            a.heartbeat_ns.store(now, Relaxed);
        }
        Msg::Version { version: v, .. } => a.version.store(
            u32::from_le_bytes([v.protocol, v.hw[0], v.hw[1], v.hw[2]]),
            u32::from_le_bytes([v.fw[0], v.fw[1], v.fw[2], v.fw_unreleased]),
            now,
        ),
        Msg::Error { active_errors, disarm_reason, .. } => a.error.store(active_errors, disarm_reason, now),
        Msg::Torques { target_nm, estimate_nm, .. } => a.torques.store(bits(target_nm), bits(estimate_nm), now),
        Msg::BusVoltageCurrent { voltage_v, current_a, .. } => a.bus.store(bits(voltage_v), bits(current_a), now),
        Msg::Temperature { fet_c, motor_c, .. } => a.temperature.store(bits(fet_c), bits(motor_c), now),
        _ => {}
    }
}

fn receive(port: Port, fw: Firmware, axes: Vec<(u8, Arc<AxisShared>)>, c: Arc<BusCounters>, stop: Arc<AtomicBool>) {
    match port {
        Port::Serial(mut p) => {
            let mut split = slcan::Splitter::default();
            let mut buf = [0u8; 512];
            while !stop.load(Relaxed) {
                match p.read(&mut buf) {
                    Ok(0) => {}
                    Ok(n) => split.feed(&buf[..n], |l| match l {
                        slcan::Line::Frame(f) => {
                            c.frames_rx.fetch_add(1, Relaxed);
                            deliver(fw, &f, &axes);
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
        Port::Socket(s) => {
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
                            deliver(fw, &fr, &axes);
                        }
                        Id::Extended(_) => {
                            c.bad_lines.fetch_add(1, Relaxed);
                        }
                    },
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::TimedOut
                                | std::io::ErrorKind::Interrupted
                        ) => {}
                    Err(_) => {
                        c.read_errors.fetch_add(1, Relaxed);
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            }
        }
    }
}

/// The next frame to send; parks until one is queued. None once the producer is gone and the
/// ring is drained.
fn next_frame(rx: &mut rtrb::Consumer<Frame>) -> Option<Frame> {
    loop {
        if let Ok(f) = rx.pop() {
            return Some(f);
        }
        if rx.is_abandoned() {
            return None;
        }
        // woken by the producer's unpark; the timeout only bounds a missed wake-up
        std::thread::park_timeout(Duration::from_millis(5));
    }
}

fn transmit(port: Port, mut rx: rtrb::Consumer<Frame>, c: Arc<BusCounters>) {
    let mut out = [0u8; 22];
    match port {
        Port::Serial(mut p) => {
            while let Some(f) = next_frame(&mut rx) {
                let n = slcan::encode(&f, &mut out);
                if p.write_all(&out[..n]).is_ok() {
                    c.frames_tx.fetch_add(1, Relaxed);
                } else {
                    c.write_errors.fetch_add(1, Relaxed);
                }
            }
            let _ = p.write_all(b"C\r");
        }
        Port::Socket(s) => {
            use socketcan::{EmbeddedFrame, Socket, StandardId};
            while let Some(f) = next_frame(&mut rx) {
                let ok = StandardId::new(f.id)
                    .and_then(|id| {
                        if f.rtr {
                            socketcan::CanFrame::new_remote(id, usize::from(f.len))
                        } else {
                            socketcan::CanFrame::new(id, &f.data[..usize::from(f.len)])
                        }
                    })
                    .is_some_and(|frame| s.write_frame(&frame).is_ok());
                if ok {
                    c.frames_tx.fetch_add(1, Relaxed);
                } else {
                    c.write_errors.fetch_add(1, Relaxed);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SocketCAN is built and opened here; this machine has no CAN interface (no vcan module),
    /// so opening one fails with an error that says so.
    #[test]
    fn a_missing_socketcan_interface_is_a_clear_error() {
        let cfg = BusConfig {
            name: "left".into(),
            transport: Transport::Socketcan,
            device: "nocan7".into(),
            bitrate: 1_000_000,
        };
        match Bus::open(&cfg, Firmware::V0_6, Vec::new()) {
            Err(e @ BusError::Socket { .. }) => assert!(e.to_string().contains("nocan7")),
            Err(e) => panic!("unexpected error {e}"),
            Ok(_) => panic!("a CAN interface named nocan7 exists?"),
        }
    }

    #[test]
    fn a_missing_serial_device_is_a_clear_error() {
        let cfg = BusConfig {
            name: "left".into(),
            transport: Transport::Slcan,
            device: "/nonexistent/tty".into(),
            bitrate: 1_000_000,
        };
        let e = Bus::open(&cfg, Firmware::V0_6, Vec::new()).err().expect("no such device");
        assert!(e.to_string().contains("/nonexistent/tty"), "{e}");
    }
}
