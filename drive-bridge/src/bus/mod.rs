//! The CAN buses: one transport per `[[bus]]` (SLCAN over a serial port, or SocketCAN), a
//! receive thread and a send thread each. The tick thread never touches the port: it reads the
//! latest feedback from seqlocked atomics ([`AxisShared`]) and hands frames to the send thread
//! through wait-free single-producer rings (`rtrb`; a full ring is a counted bus error, never a
//! wait), then unparks it (a futex wake, no lock).
//!
//! Two lanes per bus: the torque lane (Set_Input_Torque of every tick, braking) and a priority
//! lane (Estop, the stop's zero torque and IDLE) that the send thread always serves first. A
//! latched fault or stop also bumps the bus's epoch: torque frames queued before it are
//! discarded by the send thread, so no stale torque reaches a drive after its Estop.

pub mod crash;
pub mod port;
pub mod shared;

pub use shared::{floats, AxisShared, Encoder, Heartbeat};

use crate::cansimple::{Firmware, Frame};
use crate::config::{BusConfig, Transport};
use crate::slcan;
use port::{Lanes, Port};
use std::io::Write;
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::Relaxed, Ordering::Release};
use std::sync::Arc;
use std::thread::{JoinHandle, Thread};
use std::time::Duration;
use thiserror::Error;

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
    /// Torque frames discarded by the send thread: queued before a latched fault or stop.
    pub discarded_stale: AtomicU64,
    /// Frames never written because the crash path had begun ([`crash::GATE`]).
    pub suppressed_after_estop: AtomicU64,
    /// Writes of priority-lane frames tried again after a failure ([`port::STOP_WRITE_TRIES`]).
    pub stop_write_retries: AtomicU64,
    /// The most bytes found still waiting in the serial port after a read, since the tick
    /// last took it (SLCAN only: a backlog on the host side of the adapter).
    pub pending_max_bytes: AtomicU64,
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
    #[error("bus `{bus}`: the crash path's Estop cannot be set up for {device}")]
    Crash {
        bus: String,
        device: String,
        #[source]
        source: crash::RegisterError,
    },
}

/// The producer ends of a bus's two lanes (the tick's, or start-up's and shutdown's).
struct Senders {
    urgent: rtrb::Producer<Frame>,
    normal: rtrb::Producer<(u32, Frame)>,
}

/// One open bus with its two threads.
pub struct Bus {
    pub name: String,
    tx: Option<Senders>,
    tx_thread: Thread,
    /// The epoch torque frames are queued in; bumped by [`Bus::discard_queued`].
    epoch: Arc<AtomicU32>,
    pub counters: Arc<BusCounters>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

/// Frames the torque lane holds: 256 ticks of 4 axes. A stall of the send thread, or of the
/// whole machine (after which the tick catches up on the overdue ticks back to back while the
/// send thread still waits for a CPU; this VM stalls for up to ~165 ms), is ridden out at the
/// price of late frames. A queue that fills anyway is a bus fault. (With 64 ticks, a 150 ms
/// stop of the whole rig, SIGSTOP then SIGCONT, overflowed it in 2 of 4 trials; with 256 ticks
/// 0 of 3, and 0 of 2 for 200 ms.)
const SEND_QUEUE: usize = 1024;

/// Frames the priority lane holds: Estop, zero torque and IDLE of up to 16 axes, twice over.
const URGENT_QUEUE: usize = 128;

/// How long an off-tick send waits for room before it counts the frame as an overflow
/// (the send thread drains a full lane in well under this at any CAN bitrate).
const SEND_WAIT: Duration = Duration::from_millis(500);

fn lanes(epoch: &Arc<AtomicU32>) -> (Senders, Lanes) {
    let (urgent, urgent_rx) = rtrb::RingBuffer::<Frame>::new(URGENT_QUEUE);
    let (normal, normal_rx) = rtrb::RingBuffer::<(u32, Frame)>::new(SEND_QUEUE);
    (Senders { urgent, normal }, Lanes { urgent: urgent_rx, normal: normal_rx, epoch: epoch.clone() })
}

impl Bus {
    /// Opens the transport of `cfg`; `axes` are (node id, shared feedback) of the axes on it.
    /// The port is registered for the crash path's Estop ([`crash::estop_now`]).
    pub fn open(cfg: &BusConfig, fw: Firmware, axes: Vec<(u8, Arc<AxisShared>)>) -> Result<Bus, BusError> {
        let nodes: Vec<u8> = axes.iter().map(|(n, _)| *n).collect();
        let (reader, writer) = open_port(cfg, &nodes)?;
        let counters = Arc::new(BusCounters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let epoch = Arc::new(AtomicU32::new(0));
        let (tx, rx) = lanes(&epoch);
        let (c1, s1) = (counters.clone(), stop.clone());
        let t_rx = std::thread::Builder::new()
            .name(format!("can-rx-{}", cfg.name))
            .spawn(move || {
                contract::alloc_count::mark_aux_thread();
                port::receive(reader, fw, axes, c1, s1)
            })
            .expect("spawning the receive thread");
        let c2 = counters.clone();
        let t_tx = std::thread::Builder::new()
            .name(format!("can-tx-{}", cfg.name))
            .spawn(move || {
                contract::alloc_count::mark_aux_thread();
                port::transmit(writer, rx, c2)
            })
            .expect("spawning the send thread");
        let tx_thread = t_tx.thread().clone();
        Ok(Bus { name: cfg.name.clone(), tx: Some(tx), tx_thread, epoch, counters, stop, threads: vec![t_rx, t_tx] })
    }

    /// A bus whose send thread writes through `write` (a test's recorder) and that has no
    /// receive thread.
    pub fn with_writer(name: &str, write: impl FnMut(&Frame) -> bool + Send + 'static) -> Bus {
        Bus::with_writer_and_gate(name, write, &crash::GATE)
    }

    /// [`Bus::with_writer`] behind a gate of the test's own (closing the process's gate would
    /// close every test's bus).
    pub fn with_writer_and_gate(
        name: &str,
        write: impl FnMut(&Frame) -> bool + Send + 'static,
        gate: &'static crash::Gate,
    ) -> Bus {
        let counters = Arc::new(BusCounters::default());
        let epoch = Arc::new(AtomicU32::new(0));
        let (tx, rx) = lanes(&epoch);
        let c = counters.clone();
        let t_tx = std::thread::spawn(move || port::transmit_with(gate, write, rx, c));
        Bus {
            name: name.into(),
            tx: Some(tx),
            tx_thread: t_tx.thread().clone(),
            epoch,
            counters,
            stop: Arc::new(AtomicBool::new(false)),
            threads: vec![t_tx],
        }
    }

    /// Hands a torque frame to the send thread without waiting; false (and counted) if the
    /// lane is full.
    #[inline]
    pub fn try_send(&mut self, f: Frame) -> bool {
        let e = self.epoch.load(Relaxed);
        self.push(|s| s.normal.push((e, f)).is_ok())
    }

    /// A frame on the priority lane without waiting (Estop, stop frames on the tick path).
    #[inline]
    pub fn try_urgent(&mut self, f: Frame) -> bool {
        self.push(|s| s.urgent.push(f).is_ok())
    }

    #[inline]
    fn push(&mut self, p: impl FnOnce(&mut Senders) -> bool) -> bool {
        let ok = self.tx.as_mut().is_some_and(p);
        if ok {
            self.tx_thread.unpark();
        } else {
            self.counters.send_overflow.fetch_add(1, Relaxed);
        }
        ok
    }

    /// Every torque frame queued so far is stale: the send thread discards it instead of
    /// sending it (a latched fault or stop). Frames queued after this call go out.
    #[inline]
    pub fn discard_queued(&mut self) {
        // the tick is the only writer; Release pairs with the send thread's Acquire, so a
        // frame pushed after this carries the new epoch and is seen with it
        let e = self.epoch.load(Relaxed).wrapping_add(1);
        self.epoch.store(e, Release);
        self.tx_thread.unpark();
    }

    /// Off the tick path (start-up): a torque-lane frame, waiting for room, at most
    /// [`SEND_WAIT`] (then counted as an overflow, as on the tick).
    pub fn send(&mut self, f: Frame) {
        let e = self.epoch.load(Relaxed);
        self.send_waiting(|s| s.normal.push((e, f)).is_ok());
    }

    /// Off the tick path (shutdown, start-up's refusal): a priority-lane frame, waiting for
    /// room at most [`SEND_WAIT`].
    pub fn send_urgent(&mut self, f: Frame) {
        self.send_waiting(|s| s.urgent.push(f).is_ok());
    }

    fn send_waiting(&mut self, mut p: impl FnMut(&mut Senders) -> bool) {
        let until = std::time::Instant::now() + SEND_WAIT;
        while let Some(s) = self.tx.as_mut() {
            if p(s) {
                self.tx_thread.unpark();
                return;
            }
            self.tx_thread.unpark();
            if std::time::Instant::now() > until {
                self.counters.send_overflow.fetch_add(1, Relaxed);
                return;
            }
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

    /// A bus with no port and no threads: the test holds the lanes' consumer ends and so
    /// decides when they are full ([`TestLanes::drain`] pops as the send thread would).
    #[cfg(test)]
    pub fn detached(name: &str) -> (Bus, TestLanes) {
        let epoch = Arc::new(AtomicU32::new(0));
        let (tx, rx) = lanes(&epoch);
        let bus = Bus {
            name: name.into(),
            tx: Some(tx),
            tx_thread: std::thread::current(),
            epoch,
            counters: Arc::new(BusCounters::default()),
            stop: Arc::new(AtomicBool::new(false)),
            threads: Vec::new(),
        };
        (bus, TestLanes { lanes: rx, counters: BusCounters::default() })
    }

    /// Sends everything queued and stops both threads (the send thread drains both lanes,
    /// then ends).
    pub fn close(&mut self) {
        self.tx = None;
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

/// A detached bus's consumer ends, for tests.
#[cfg(test)]
pub struct TestLanes {
    lanes: Lanes,
    pub counters: BusCounters,
}

#[cfg(test)]
impl TestLanes {
    /// What the send thread would send now, in its order (stale torque frames dropped).
    pub fn drain(&mut self) -> Vec<Frame> {
        let mut v = Vec::new();
        while let Some((f, _)) = port::try_next(&mut self.lanes, &self.counters) {
            v.push(f);
        }
        v
    }
}

/// The transport of `cfg`, as the receive thread's and the send thread's ends.
fn open_port(cfg: &BusConfig, nodes: &[u8]) -> Result<(Port, Port), BusError> {
    let serial_err = |source| BusError::Serial { bus: cfg.name.clone(), device: cfg.device.clone(), source };
    let crash_err = |source| BusError::Crash { bus: cfg.name.clone(), device: cfg.device.clone(), source };
    match cfg.transport {
        Transport::Slcan => {
            // the crash path's own descriptor first: the serial port's exclusive mode refuses a
            // second open (but root's) once it is open
            crash::register_tty(&cfg.device, nodes).map_err(crash_err)?;
            let mut p = serialport::new(&cfg.device, 115_200)
                .timeout(Duration::from_millis(5))
                .open_native()
                .map_err(serial_err)?;
            let code = slcan::bitrate_code(cfg.bitrate).unwrap_or(8);
            let init = format!("C\rS{code}\rO\r");
            p.write_all(init.as_bytes()).map_err(|source| BusError::Init {
                bus: cfg.name.clone(),
                device: cfg.device.clone(),
                source,
            })?;
            let r = serialport::SerialPort::try_clone(&p).map_err(serial_err)?;
            Ok((Port::Serial(r), Port::Serial(Box::new(p))))
        }
        Transport::Socketcan => {
            use socketcan::Socket;
            let s = socketcan::CanSocket::open(&cfg.device).map_err(|source| BusError::Socket {
                bus: cfg.name.clone(),
                device: cfg.device.clone(),
                source,
            })?;
            // without it the receive thread's read blocks for ever and the close, which joins
            // it, with it
            s.set_read_timeout(Duration::from_millis(5)).map_err(|source| BusError::Socket {
                bus: cfg.name.clone(),
                device: cfg.device.clone(),
                source,
            })?;
            crash::register_socket(s.as_raw_fd(), nodes).map_err(crash_err)?;
            let s = Arc::new(s);
            Ok((Port::Socket(s.clone()), Port::Socket(s)))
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

    /// The close path with a real send thread: the tick's last frames (zero torque and IDLE on
    /// the priority lane) are pushed and the producer dropped while the send thread may be
    /// between finding the lanes empty and seeing the producer gone. Every frame arrives in
    /// every one of the trials, with a third thread contending for the CPUs.
    #[test]
    fn the_last_frames_of_a_close_always_arrive() {
        use crate::cansimple::{set_axis_state, set_input_torque};
        use std::sync::Mutex;
        let busy = Arc::new(AtomicBool::new(true));
        let b2 = busy.clone();
        let hog = std::thread::spawn(move || {
            while b2.load(Relaxed) {
                std::hint::spin_loop();
            }
        });
        for trial in 0..500u32 {
            let got = Arc::new(Mutex::new(Vec::new()));
            let g = got.clone();
            let mut bus = Bus::with_writer("t", move |f| {
                g.lock().unwrap().push(*f);
                true
            });
            let n = trial % 7;
            for i in 0..n {
                bus.try_send(set_input_torque(0, i as f32));
            }
            if trial % 2 == 0 {
                // let the send thread reach its empty lanes and park
                std::thread::yield_now();
            }
            bus.send_urgent(set_input_torque(0, 0.0));
            bus.send_urgent(set_axis_state(0, 1));
            bus.close();
            let got = got.lock().unwrap();
            assert_eq!(got.len() as u32, n + 2, "trial {trial}: {got:?}");
            // the priority lane jumps the torques still queued: zero, then IDLE, wherever
            let at = |f: Frame| got.iter().position(|g| *g == f);
            let (zero, idle) = (at(set_input_torque(0, 0.0)), at(set_axis_state(0, 1)));
            assert!(zero.is_some() && idle > zero, "trial {trial}: {got:?}");
        }
        busy.store(false, Relaxed);
        hog.join().unwrap();
    }

    /// With a real send thread stuck in a write (a slow adapter) and a full torque lane
    /// behind it, a latched fault's Estop is the next frame on the wire and no queued torque
    /// follows it.
    #[test]
    fn estop_is_the_next_frame_after_the_one_in_flight() {
        use crate::cansimple::{estop, set_input_torque};
        use std::sync::{mpsc, Mutex};
        let (release, gate) = mpsc::channel::<()>();
        let (in_flight_tx, in_flight) = mpsc::channel::<()>();
        let (gate, in_flight_tx) = (Mutex::new(gate), Mutex::new(in_flight_tx));
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        let mut bus = Bus::with_writer("t", move |f| {
            if g.lock().unwrap().is_empty() {
                // the first write says it is in flight, then blocks until the test has
                // filled the lanes
                let _ = in_flight_tx.lock().unwrap().send(());
                let _ = gate.lock().unwrap().recv();
            }
            g.lock().unwrap().push(*f);
            true
        });
        let stale = set_input_torque(0, 0.8);
        assert!(bus.try_send(stale));
        in_flight.recv().unwrap();
        let mut queued = 1u64;
        while bus.try_send(stale) {
            queued += 1;
        }
        bus.discard_queued();
        assert!(bus.try_urgent(estop(0)));
        release.send(()).unwrap();
        bus.close();
        let got = got.lock().unwrap();
        // the frame in flight, then the Estop; nothing else
        assert_eq!(got.as_slice(), [stale, estop(0)]);
        assert_eq!(bus.counters.discarded_stale.load(Relaxed), queued - 1);
    }

    /// A stop frame whose write fails is tried again (up to STOP_WRITE_TRIES), a torque frame is
    /// not: the next tick's replaces it, nothing replaces a lost IDLE.
    #[test]
    fn a_stop_frame_is_written_again_after_a_failed_write_and_a_torque_frame_is_not() {
        use crate::cansimple::{set_axis_state, set_input_torque};
        use std::sync::Mutex;
        let attempts = Arc::new(Mutex::new(Vec::new()));
        let a = attempts.clone();
        let mut bus = Bus::with_writer("t", move |f| {
            let mut v = a.lock().unwrap();
            v.push(*f);
            // each frame's first three writes fail
            v.iter().filter(|g| *g == f).count() > 3
        });
        bus.send(set_input_torque(0, 0.5));
        bus.send_urgent(set_axis_state(0, 1));
        bus.close();
        let v = attempts.lock().unwrap();
        assert_eq!(v.iter().filter(|f| **f == set_input_torque(0, 0.5)).count(), 1, "a torque frame once: {v:?}");
        assert_eq!(v.iter().filter(|f| **f == set_axis_state(0, 1)).count(), 4, "IDLE until it went: {v:?}");
        assert_eq!(bus.counters.stop_write_retries.load(Relaxed), 3);
        assert_eq!(bus.counters.write_errors.load(Relaxed), 1, "the torque frame");
        assert_eq!(bus.counters.frames_tx.load(Relaxed), 1, "IDLE");
    }

    /// The panic hook's path: the Estop of every registered axis written straight to the port
    /// (here a pipe standing for the adapter's serial line), parsed back as SLCAN frames.
    #[test]
    fn the_panic_estop_writes_every_axis_estop_to_its_port() {
        use crate::cansimple::estop;
        let mut fds = [0i32; 2];
        // SAFETY: a pipe of our own; both ends closed below.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        crash::register_fd(fds[1], &[4, 5]).unwrap();
        // one round, as the crash path writes it (estop_now would close this process's gate,
        // which the other tests' send threads share)
        assert!(crash::estop_round() >= 2);
        let mut buf = [0u8; 256];
        // SAFETY: reads into our buffer from our pipe.
        let n = unsafe { libc::read(fds[0], buf.as_mut_ptr().cast(), buf.len()) };
        assert!(n > 0);
        let mut frames = Vec::new();
        let mut split = slcan::Splitter::default();
        split.feed(&buf[..n as usize], |l| {
            if let slcan::Line::Frame(f) = l {
                frames.push(f)
            }
        });
        assert!(frames.contains(&estop(4)) && frames.contains(&estop(5)), "{frames:?}");
        // SAFETY: closing our pipe's ends (the registered dup stays open, as in the bridge).
        unsafe {
            libc::close(fds[0]);
            libc::close(fds[1]);
        }
    }
}
