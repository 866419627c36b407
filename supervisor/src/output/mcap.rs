//! Record: the run as `run.mcap`, written while it goes, on a thread of its own.
//!
//! The monitor hands every message it accepted to a [`Tap`] (a bounded channel: a full channel
//! drops the record and counts it, it never blocks the monitor); the recorder thread turns them
//! into Foxglove channels through the `foxglove` SDK's MCAP writer (LZ4-compressed chunks):
//! the contract's own messages with their field names and units (protobuf schemas derived from
//! the structs below), the per-tick timing, the tracking error inside the funnel ±P(t), events,
//! and Foxglove's well-known schemas for the 3D panel (`foxglove.PoseInFrame` for the robot and
//! the reference, `foxglove.SceneUpdate` for the reference and driven paths).
//!
//! With `supervisor run --live [ADDR:PORT]` the same channels are served while the run goes
//! over the Foxglove WebSocket protocol (the SDK's server, on runtime threads this normal-priority
//! thread starts; a slow client loses messages, it never slows the recorder).
//!
//! Log times: every message is logged at the CLOCK_MONOTONIC time of its own source (a state at
//! its `t_publish_ns`, a torque at its `t_send_ns`, a status and an event when the supervisor
//! saw it), shifted once per run by (CLOCK_REALTIME − CLOCK_MONOTONIC) measured when the
//! recording starts, so Foxglove shows wall-clock times and every channel shares one clock.

use crate::output::mcap_msgs::*;
use crate::run::join::{Joined, TickJoin};
use crate::run::ticks::{tick_timing, TickTiming};
use anyhow::Context as _;
use common::scenario::Scenario;
use common::trajectory::Trajectory;
use contract::{State, Status, Torque};
use foxglove::schemas::{
    Color, LinePrimitive, Log, Point3, Pose, PoseInFrame, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector3,
};
use foxglove::{Channel, Context};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Records in flight between the monitor and the recorder (≈ 16 s of a 1 kHz run).
const TAP_CAPACITY: usize = 1 << 15;
/// The driven path is logged as a new scene entity every this many states.
const PATH_SEGMENT_STATES: u64 = 100;
/// `/wmr/pose` and `/wmr/reference/pose` every this many states (100 Hz at 1 kHz).
const POSE_EVERY: u64 = 10;

/// What the monitor hands the recorder.
#[derive(Debug, Clone, Copy)]
pub enum Rec {
    State(State, u64),
    Torque(Torque, u64),
    Status { plant: bool, status: Status, seen_ns: u64 },
    Event { seen_ns: u64, kind: &'static str, detail: [u8; 48], len: u8 },
    Drive(contract::telemetry::DriveSample, u64),
}

/// The monitor's end: never blocks, counts what it had to drop.
#[derive(Clone)]
pub struct Tap {
    tx: SyncSender<Rec>,
    dropped: Arc<AtomicU64>,
}

impl Tap {
    #[inline]
    pub fn send(&self, r: Rec) {
        if self.tx.try_send(r).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// An event (a fault applied, safe-stop commanded, a peer lost): `detail` is cut to 48 bytes.
    pub fn event(&self, seen_ns: u64, kind: &'static str, detail: &str) {
        let mut d = [0u8; 48];
        let n = detail.len().min(48);
        d[..n].copy_from_slice(&detail.as_bytes()[..n]);
        self.send(Rec::Event { seen_ns, kind, detail: d, len: n as u8 });
    }
}

/// How the recording loop ended.
#[derive(Default)]
struct Stopped {
    error: Option<String>,
    stopped_at_s: Option<f64>,
    last_tick: Option<u64>,
    lost: u64,
}

/// Records until the monitor closes the tap, flushing every [`FLUSH_PERIOD_MS`]. A flush that
/// fails stops the recording for good (what a full disk or a failing device does to a file is
/// not worth writing after): every later record is counted as lost, never written, and the
/// monitor, which only ever `try_send`s, does not notice.
fn record_until_closed<W: std::io::Write + std::io::Seek + Send + 'static>(
    rx: &std::sync::mpsc::Receiver<Rec>,
    w: &mut Writer,
    writer: &foxglove::McapWriterHandle<W>,
    t_start_ns: u64,
    path: &Path,
) -> Stopped {
    use std::sync::mpsc::RecvTimeoutError;
    let period = std::time::Duration::from_millis(FLUSH_PERIOD_MS);
    let mut next_flush = std::time::Instant::now() + period;
    let mut st = Stopped::default();
    loop {
        let wait = next_flush.saturating_duration_since(std::time::Instant::now());
        match rx.recv_timeout(wait) {
            Ok(_) if st.stopped_at_s.is_some() => st.lost += 1,
            Ok(r) => {
                if let Rec::State(s, _) = r {
                    st.last_tick = Some(s.seq);
                }
                w.record(r);
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return st,
        }
        if std::time::Instant::now() >= next_flush && st.stopped_at_s.is_none() {
            next_flush += period;
            let free = path.parent().and_then(free_bytes);
            let failed = match writer.flush() {
                Err(e) => Some(format!("writing run.mcap: {e}")),
                Ok(()) => free.filter(|f| *f < DISK_RESERVE_BYTES).map(|f| {
                    format!(
                        "the disk holding run.mcap has {:.2} MiB free (< {} MiB kept for the report): recording stopped",
                        f as f64 / (1u64 << 20) as f64,
                        DISK_RESERVE_BYTES >> 20
                    )
                }),
            };
            if let Some(why) = failed {
                crate::say!("supervisor: warning: {why} (the run goes on; the report says what was lost)");
                st.error = Some(why);
                st.stopped_at_s = Some(contract::rt::now_ns().saturating_sub(t_start_ns) as f64 / 1e9);
            }
        }
    }
}

/// What was recorded, for the report.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RecordingSummary {
    pub file: String,
    pub bytes: u64,
    /// Messages per channel, in topic order.
    pub messages: std::collections::BTreeMap<String, u64>,
    /// Records the monitor could not hand over (the recorder fell behind): 0 in a healthy run.
    pub dropped: u64,
    pub error: Option<String>,
    /// A write failed (a full disk, an I/O error): the recording stopped there. When, in seconds
    /// since the recording started, the newest tick it holds, and the records not written after.
    pub stopped_at_s: Option<f64>,
    pub last_tick_written: Option<u64>,
    pub records_lost: u64,
}

/// `run.mcap` is flushed (the open chunk finished and written to the file) this often: a
/// recording cut at any byte (the supervisor killed, the power gone) holds every record up to at
/// most this long before the cut, plus what was still queued in the tap.
pub const FLUSH_PERIOD_MS: u64 = 250;

/// The recording stops when the disk that holds it has less than this free, to keep room for
/// report.json, the CSV files and the plots written at the end [bytes].
pub const DISK_RESERVE_BYTES: u64 = 8 << 20;

/// Free bytes for an unprivileged writer on the file system of `path` (None: unknown).
fn free_bytes(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a valid C string and a statvfs we own.
    (unsafe { libc::statvfs(c.as_ptr(), &mut st) } == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

/// The recorder thread and the monitor's tap into it.
pub struct Recorder {
    pub tap: Tap,
    handle: JoinHandle<anyhow::Result<RecordingSummary>>,
    dropped: Arc<AtomicU64>,
}

/// The run's settings the recorder needs.
#[derive(Debug, Clone, Copy)]
pub struct RunClock {
    pub lockstep: bool,
    pub h_ns: u64,
}

/// How run.mcap is written. LZ4 chunks: zstd (the SDK's default, at its default level, with
/// a pool of compression threads) took a third of the machine's CPU in a lockstep run here and
/// held the rig below 100 000 ticks/s on two cores; LZ4 compresses this data about half as well
/// at a fraction of the cost, on the recorder's own thread.
fn write_options() -> foxglove::McapWriteOptions {
    foxglove::McapWriteOptions::new().compression(Some(foxglove::McapCompression::Lz4))
}

/// The live view's server on `addr`, serving the recorder's channels (None, with a warning, when
/// it cannot start: `run::deliverable` has checked the port before START).
#[cfg(feature = "live-view")]
fn serve_live(ctx: &Arc<Context>, addr: std::net::SocketAddr) -> Option<foxglove::WebSocketServerHandle> {
    match ctx.websocket_server().name("wmr-hil").bind(addr.ip().to_string(), addr.port()).start_blocking() {
        Ok(h) => {
            crate::say!(
                "supervisor: live view on ws://{}:{} (Foxglove: Open connection → Foxglove WebSocket)",
                addr.ip(),
                h.port()
            );
            Some(h)
        }
        Err(e) => {
            crate::say!("supervisor: warning: no live view on {addr}: {e}");
            None
        }
    }
}

#[cfg(feature = "live-view")]
fn stop_live(h: foxglove::WebSocketServerHandle) {
    h.stop().wait_blocking();
}

/// A build without the `live-view` feature never gets here with an address: `--live` is refused
/// before START (`run::deliverable`).
#[cfg(not(feature = "live-view"))]
fn serve_live(_ctx: &Arc<Context>, _addr: std::net::SocketAddr) -> Option<std::convert::Infallible> {
    None
}

#[cfg(not(feature = "live-view"))]
fn stop_live(h: std::convert::Infallible) {
    match h {}
}

impl Recorder {
    /// Starts recording to `path` (which must not exist), and with `live` serves the same
    /// channels over the Foxglove WebSocket protocol on that address.
    pub fn start(
        path: &Path,
        scn: &Scenario,
        clock: RunClock,
        live: Option<std::net::SocketAddr>,
    ) -> anyhow::Result<Recorder> {
        let (tx, rx) = sync_channel(TAP_CAPACITY);
        let dropped = Arc::new(AtomicU64::new(0));
        let ctx = Context::new();
        let writer = ctx
            .mcap_writer_with_options(write_options())
            .create_new_buffered_file(path)
            .with_context(|| format!("creating {}", path.display()))?;
        let traj = scn.trajectory.build();
        let ppf = scn.controller.fpp_nftsmc.ppf();
        let path_buf = path.to_path_buf();
        let duration_s = scn.sim.duration_s;
        // before START: the reference path is logged ahead of every state
        let t_start_ns = contract::rt::now_ns();
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                // normal priority whatever the monitor runs at (a thread inherits its creator's,
                // and so do the WebSocket server's runtime threads this thread starts)
                contract::rt::set_normal();
                let server = live.and_then(|addr| serve_live(&ctx, addr));
                let mut w = Writer::new(&ctx, traj, ppf, clock);
                w.reference_path(duration_s, t_start_ns);
                let stop = record_until_closed(&rx, &mut w, &writer, t_start_ns, &path_buf);
                if stop.stopped_at_s.is_none() {
                    w.finish_timing();
                }
                let messages = w.counts();
                drop(w);
                if let Some(h) = server {
                    stop_live(h);
                }
                let closed = writer.close().map_err(|e| format!("closing the MCAP file: {e}"));
                let bytes = std::fs::metadata(&path_buf).map(|m| m.len()).unwrap_or(0);
                Ok(RecordingSummary {
                    file: path_buf.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
                    bytes,
                    messages,
                    dropped: 0,
                    error: stop.error.or(closed.err()),
                    stopped_at_s: stop.stopped_at_s,
                    last_tick_written: stop.last_tick,
                    records_lost: stop.lost,
                })
            })
            .context("starting the recorder thread")?;
        Ok(Recorder { tap: Tap { tx, dropped: dropped.clone() }, handle, dropped })
    }

    /// Closes the tap (every clone of it must be dropped first), waits for the file to be
    /// finished and returns what was written.
    pub fn finish(self) -> RecordingSummary {
        let Recorder { tap, handle, dropped } = self;
        drop(tap);
        let mut s = match handle.join() {
            Ok(Ok(s)) => s,
            Ok(Err(e)) => RecordingSummary { error: Some(format!("{e:#}")), ..Default::default() },
            Err(_) => RecordingSummary { error: Some("the recorder thread panicked".into()), ..Default::default() },
        };
        s.dropped = dropped.load(Ordering::Relaxed);
        s
    }
}

struct Writer {
    state: Channel<StateMsg>,
    torque: Channel<TorqueMsg>,
    status_plant: Channel<StatusMsg>,
    status_controller: Channel<StatusMsg>,
    timing: Channel<TimingMsg>,
    tracking: Channel<TrackingMsg>,
    pose: Channel<PoseInFrame>,
    reference_pose: Channel<PoseInFrame>,
    paths: Channel<SceneUpdate>,
    events: Channel<Log>,
    drive: Channel<DriveMsg>,
    counts: [u64; 11],
    traj: Trajectory,
    ppf: common::ppf::Ppf,
    clock: RunClock,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC at the start [ns].
    wall_offset_ns: i128,
    /// The timing join (the monitor's, on the records it handed over).
    join: TickJoin,
    joined: Vec<Joined>,
    driven: Vec<Point3>,
    segment: u64,
}

fn monotonic_to_wall_offset() -> i128 {
    let wall = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i128);
    wall - contract::rt::now_ns() as i128
}

fn stamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn pose(x: f64, y: f64, theta: f64, t_ns: u64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(stamp(t_ns)),
        frame_id: "world".into(),
        pose: Some(Pose {
            position: Some(Vector3 { x, y, z: 0.0 }),
            orientation: Some(Quaternion { x: 0.0, y: 0.0, z: (theta / 2.0).sin(), w: (theta / 2.0).cos() }),
        }),
    }
}

fn line(id: &str, t_ns: u64, points: Vec<Point3>, color: Color) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(stamp(t_ns)),
            frame_id: "world".into(),
            id: id.into(),
            frame_locked: true,
            lines: vec![LinePrimitive {
                r#type: 0, // LINE_STRIP
                pose: Some(Pose {
                    position: Some(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
                    orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
                }),
                thickness: 0.01,
                scale_invariant: false,
                points,
                color: Some(color),
                ..Default::default()
            }],
            ..Default::default()
        }],
    }
}

/// Topics, in the order of `Writer::counts`.
pub const TOPICS: [&str; 11] = [
    "/wmr/state",
    "/wmr/torque",
    "/wmr/status/plant",
    "/wmr/status/controller",
    "/wmr/timing",
    "/wmr/tracking",
    "/wmr/pose",
    "/wmr/reference/pose",
    "/wmr/paths",
    "/wmr/events",
    "/wmr/drive",
];

impl Writer {
    fn new(ctx: &Arc<Context>, traj: Trajectory, ppf: common::ppf::Ppf, clock: RunClock) -> Self {
        Writer {
            state: ctx.channel_builder(TOPICS[0]).build(),
            torque: ctx.channel_builder(TOPICS[1]).build(),
            status_plant: ctx.channel_builder(TOPICS[2]).build(),
            status_controller: ctx.channel_builder(TOPICS[3]).build(),
            timing: ctx.channel_builder(TOPICS[4]).build(),
            tracking: ctx.channel_builder(TOPICS[5]).build(),
            pose: ctx.channel_builder(TOPICS[6]).build(),
            reference_pose: ctx.channel_builder(TOPICS[7]).build(),
            paths: ctx.channel_builder(TOPICS[8]).build(),
            events: ctx.channel_builder(TOPICS[9]).build(),
            drive: ctx.channel_builder(TOPICS[10]).build(),
            counts: [0; 11],
            traj,
            ppf,
            clock,
            wall_offset_ns: monotonic_to_wall_offset(),
            join: TickJoin::new(crate::run::join::JOIN_LAG),
            joined: Vec::new(),
            driven: Vec::with_capacity(PATH_SEGMENT_STATES as usize + 1),
            segment: 0,
        }
    }

    fn wall(&self, mono_ns: u64) -> u64 {
        (mono_ns as i128 + self.wall_offset_ns).max(0) as u64
    }

    fn counts(&self) -> std::collections::BTreeMap<String, u64> {
        TOPICS.iter().zip(self.counts).map(|(t, n)| (t.to_string(), n)).collect()
    }

    /// The whole reference path, once, at the start.
    fn reference_path(&mut self, duration_s: f64, t_start_ns: u64) {
        let n = (duration_s / 0.01).ceil() as u64;
        let points =
            (0..=n).map(|i| self.traj.eval(i as f64 * 0.01).pos).map(|p| Point3 { x: p.x, y: p.y, z: 0.0 }).collect();
        let t = self.wall(t_start_ns);
        self.paths.log_with_time(&line("reference", t, points, Color { r: 0.2, g: 0.5, b: 1.0, a: 1.0 }), t);
        self.counts[8] += 1;
    }

    fn record(&mut self, r: Rec) {
        match r {
            Rec::State(s, seen) => self.state_msg(&s, seen),
            Rec::Drive(d, seen) => {
                self.drive.log_with_time(&DriveMsg::of(&d, seen), self.wall(d.t_ns));
                self.counts[10] += 1;
            }
            Rec::Torque(t, seen) => {
                let at = self.wall(t.t_send_ns);
                let m = TorqueMsg::of(&t, seen);
                self.torque.log_with_time(&m, at);
                self.counts[1] += 1;
                self.join.push_torque(t);
            }
            Rec::Status { plant, status: s, seen_ns } => {
                let m = StatusMsg::of(&s);
                let at = self.wall(seen_ns);
                if plant {
                    self.status_plant.log_with_time(&m, at);
                    self.counts[2] += 1;
                } else {
                    self.status_controller.log_with_time(&m, at);
                    self.counts[3] += 1;
                }
            }
            Rec::Event { seen_ns, kind, detail, len } => {
                let text = String::from_utf8_lossy(&detail[..len as usize]);
                let at = self.wall(seen_ns);
                let m = Log {
                    timestamp: Some(stamp(at)),
                    level: 3, // WARNING
                    message: format!("{kind}: {text}"),
                    name: "supervisor".into(),
                    file: String::new(),
                    line: 0,
                };
                self.events.log_with_time(&m, at);
                self.counts[9] += 1;
            }
        }
    }

    fn state_msg(&mut self, s: &State, seen: u64) {
        let at = self.wall(s.t_publish_ns);
        let m = StateMsg::of(s, seen);
        self.state.log_with_time(&m, at);
        self.counts[0] += 1;
        let r = self.traj.eval(s.t_s);
        let p = self.ppf.eval(s.t_s).p;
        let (ex, ey) = (s.x_m - r.pos.x, s.y_m - r.pos.y);
        let tr = TrackingMsg {
            seq: s.seq,
            t_s: s.t_s,
            x_m: s.x_m,
            y_m: s.y_m,
            xd_m: r.pos.x,
            yd_m: r.pos.y,
            e_x_m: ex,
            e_y_m: ey,
            e_norm_m: ex.hypot(ey),
            p_m: p,
            minus_p_m: -p,
            e_to_p: ex.abs().max(ey.abs()) / p,
        };
        self.tracking.log_with_time(&tr, at);
        self.counts[5] += 1;
        // the 3D panel's two arrows at POSE_EVERY states (and the last): a display needs no
        // more, and each record costs the recorder (every state is in /wmr/state)
        if s.seq.is_multiple_of(POSE_EVERY) || s.flags & contract::state_flags::FINAL != 0 {
            self.pose.log_with_time(&pose(s.x_m, s.y_m, s.theta_rad, at), at);
            let heading = r.vel.y.atan2(r.vel.x);
            self.reference_pose.log_with_time(&pose(r.pos.x, r.pos.y, heading, at), at);
            self.counts[6] += 1;
            self.counts[7] += 1;
        }
        // the driven path, a segment entity at a time (each new one starts where the last ended)
        self.driven.push(Point3 { x: s.x_m, y: s.y_m, z: 0.0 });
        if self.driven.len() as u64 > PATH_SEGMENT_STATES {
            let last = self.driven[self.driven.len() - 1];
            let pts = std::mem::replace(&mut self.driven, vec![last]);
            let id = format!("driven-{}", self.segment);
            self.segment += 1;
            self.paths.log_with_time(&line(&id, at, pts, Color { r: 1.0, g: 0.4, b: 0.1, a: 1.0 }), at);
            self.counts[8] += 1;
        }
        let mut joined = std::mem::take(&mut self.joined);
        self.join.push_state(*s, |j| joined.push(*j));
        joined.drain(..).for_each(|j| self.timing_msg(&j));
        self.joined = joined;
    }

    /// The end: the timing of every tick still held.
    fn finish_timing(&mut self) {
        let mut joined = std::mem::take(&mut self.joined);
        self.join.finish(|j| joined.push(*j));
        joined.drain(..).for_each(|j| self.timing_msg(&j));
    }

    /// Tick k's timing, logged at state k's publish time (a tick without state k is not logged).
    fn timing_msg(&mut self, j: &Joined) {
        let t: TickTiming = tick_timing(j.k as usize, self.clock.lockstep, self.clock.h_ns, j.state, j.torque, j.next);
        let Some(s) = j.state else { return };
        let us = |v: Option<u64>| v.map(|x| x as f64 / 1000.0);
        let m = TimingMsg {
            seq: j.k,
            t_s: t.t_s,
            wake_lateness_us: us(t.lateness_ns),
            loop_latency_us: us(t.loop_ns),
            controller_compute_us: us(t.compute_ns),
            plant_step_us: us(t.step_ns),
            missed: t.missed,
            rejected: t.rejected,
            safe_stop: t.safe_stop,
            clamp: t.clamp,
            nonfinite: t.nonfinite,
        };
        let at = self.wall(s.t_publish_ns);
        self.timing.log_with_time(&m, at);
        self.counts[4] += 1;
    }
}

/// Where the recording of a run goes.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join("run.mcap")
}
