//! The payloads of the contract: `State`, `Torque`, `Command` and `Status`, their flag bits and
//! codes. docs/contract.md is the human-readable form of this file; keep the two in step.
//!
//! Every payload is `#[repr(C)]`, fixed size, plain numbers only. The versioned payloads (state,
//! torque, command) have an iceoryx2 type name that ends in `.v<CONTRACT_VERSION>`, so iceoryx2
//! refuses to connect peers of different versions; `Status` is frozen and unversioned, so peers
//! can always tell each other which version they speak. Sizes and every field offset are pinned
//! at compile time: a layout change does not build until the version and the pins move together.

use iceoryx2::prelude::*;
use std::mem::{offset_of, size_of};
use std::sync::atomic::{AtomicU32, Ordering};

/// The contract version this build speaks.
pub const CONTRACT_VERSION: u32 = 1;

/// iceoryx2 type names. The `.v<N>` suffix must equal [`CONTRACT_VERSION`]: checked below at
/// compile time, so the two cannot drift apart.
pub const STATE_TYPE_NAME: &str = "wmr::State.v1";
pub const TORQUE_TYPE_NAME: &str = "wmr::Torque.v1";
pub const COMMAND_TYPE_NAME: &str = "wmr::Command.v1";
pub const INJECT_REQUEST_TYPE_NAME: &str = "wmr::InjectRequest.v1";
/// Unversioned on purpose (bump the suffix only if this layout ever changes).
pub const STATUS_TYPE_NAME: &str = "wmr::Status.s3";

/// The number after the last ".v" of a type name (0 if none). `const` so it runs at compile time.
pub const fn version_suffix(name: &str) -> u32 {
    let b = name.as_bytes();
    let mut i = b.len();
    let mut v = 0u32;
    let mut scale = 1u32;
    while i > 0 && b[i - 1].is_ascii_digit() {
        v += (b[i - 1] - b'0') as u32 * scale;
        scale *= 10;
        i -= 1;
    }
    if i >= 2 && b[i - 1] == b'v' && b[i - 2] == b'.' && i < b.len() {
        v
    } else {
        0
    }
}

const _: () = assert!(version_suffix(STATE_TYPE_NAME) == CONTRACT_VERSION);
const _: () = assert!(version_suffix(TORQUE_TYPE_NAME) == CONTRACT_VERSION);
const _: () = assert!(version_suffix(COMMAND_TYPE_NAME) == CONTRACT_VERSION);
const _: () = assert!(version_suffix(INJECT_REQUEST_TYPE_NAME) == CONTRACT_VERSION);

static SPOKEN_VERSION: AtomicU32 = AtomicU32::new(CONTRACT_VERSION);

/// The contract version this process speaks (normally [`CONTRACT_VERSION`]).
pub fn spoken_version() -> u32 {
    SPOKEN_VERSION.load(Ordering::Relaxed)
}

/// Test hook: make this process speak another contract version, exactly as a build with another
/// `CONTRACT_VERSION` would (the versioned type names change). Call before opening any service.
pub fn speak_version_for_test(v: u32) {
    SPOKEN_VERSION.store(v, Ordering::Relaxed);
}

macro_rules! versioned_type_name {
    ($t:ty, $name:expr, $other:literal) => {
        // SAFETY: the type is #[repr(C)], contains only plain numbers and fixed arrays, and its
        // layout is pinned (size and offsets, below) together with the version in its name.
        unsafe impl ZeroCopySend for $t {
            unsafe fn type_name() -> &'static str {
                if spoken_version() == CONTRACT_VERSION {
                    $name
                } else {
                    $other
                }
            }
        }
    };
}

/// State k, plant → controller and supervisor, published at t_k (real-time) or as soon as the
/// previous step is integrated (lockstep).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct State {
    /// Tick number k (0-based). The final message of a run has `seq = N` and [`state_flags::FINAL`].
    pub seq: u64,
    /// t_0 + k·h [ns, CLOCK_MONOTONIC] (0 in lockstep).
    pub t_nominal_ns: u64,
    /// When the plant woke for this tick [ns].
    pub t_wake_ns: u64,
    /// Just before publishing [ns].
    pub t_publish_ns: u64,
    /// Simulation time of the tick t_k = k·h [s]: the controller uses it for the PPF and reference.
    pub t_s: f64,
    /// Measurement: X, Y of T [m], Ẋ, Ẏ of T including skid [m/s], θ [rad]. A drive bridge
    /// sends its odometry, which cannot see skid.
    pub x_m: f64,
    pub y_m: f64,
    pub xdot_mps: f64,
    pub ydot_mps: f64,
    pub theta_rad: f64,
    /// Plant truth (or a bridge's best estimate), for the report: u [m/s], r [rad/s].
    pub u_mps: f64,
    pub r_radps: f64,
    /// Disturbances active at t_k: vˢ, v̇ˢ, u̇_lˢ, u̇_rˢ, P_x, P_y, M_d (zeros if unknown).
    pub disturbance: [f64; 7],
    /// Wheel torques [τ_L, τ_R] the plant applied over [t_{k−1}, t_k) [N·m].
    pub prev_applied_wheel_nm: [f64; 2],
    /// Time the plant spent integrating (or commanding) tick k−1 [ns].
    pub prev_step_ns: u64,
    /// [`state_flags`] bits.
    pub flags: u32,
    /// Reserved: 0.
    pub _pad: u32,
    /// Running totals since the start of the run.
    pub misses_total: u64,
    pub rejected_total: u64,
    pub late_total: u64,
    pub saturated_total: u64,
}
versioned_type_name!(State, STATE_TYPE_NAME, "wmr::State.v-other");

pub mod state_flags {
    /// τ_{k−1} missed its deadline (or was rejected) and the miss policy was applied.
    pub const PREV_MISSED: u32 = 1 << 0;
    /// τ_{k−1} arrived but was rejected (non-finite or out of range).
    pub const PREV_REJECTED: u32 = 1 << 1;
    /// Safe-stop is engaged: zero torque, brake applied.
    pub const SAFE_STOP: u32 = 1 << 2;
    /// Last message of the run (seq = N, or the tick a STOP's braking ended): the final state.
    pub const FINAL: u32 = 1 << 3;
    /// The run was stopped early by command.
    pub const STOPPED: u32 = 1 << 4;
    /// The robot is at rest (u = r = 0).
    pub const AT_REST: u32 = 1 << 5;
    /// The drive reported a fault (its read failed); the plant safe-stopped. The plant's
    /// `Status::detail` carries the drive's fault code.
    pub const DRIVE_FAULT: u32 = 1 << 6;
    /// The plant received a torque message that broke the contract and safe-stopped.
    pub const PEER_VIOLATION: u32 = 1 << 7;
    /// A live injection (command INJECT) takes effect from this tick: this state's feedback
    /// already includes it.
    pub const INJECTED: u32 = 1 << 8;
    /// A live injection was refused since the last state (the drive cannot apply it, or one was
    /// still pending, or its arguments were bad).
    pub const INJECT_REFUSED: u32 = 1 << 9;
    /// The plant is braking after a STOP (or the stop flag): torque is ignored, the robot is
    /// brought to rest, and FINAL|STOPPED follows at rest or after
    /// [`crate::timing::STOP_BRAKE_MAX_NS`]. Set on every state from the stop to FINAL.
    pub const STOPPING: u32 = 1 << 10;
    /// Every bit defined in this version; any other bit set is a contract violation.
    pub const KNOWN: u32 = (1 << 11) - 1;
}

/// Torque answering state `seq`, controller → plant and supervisor.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Torque {
    /// The `seq` of the state this torque answers.
    pub seq: u64,
    pub tau_l_nm: f64,
    pub tau_r_nm: f64,
    /// When the controller took state `seq` [ns].
    pub t_receive_ns: u64,
    /// Just before publishing [ns].
    pub t_send_ns: u64,
    /// Sliding variable per channel (diagnostic; may be NaN after a non-finite input).
    pub sigma: [f64; 2],
    /// [`torque_flags`] bits.
    pub flags: u32,
    /// Which controller answered (the controller side's own numbering; 0 = not said).
    pub controller_id: u32,
}
versioned_type_name!(Torque, TORQUE_TYPE_NAME, "wmr::Torque.v-other");

pub mod torque_flags {
    /// The funnel clamp acted on channel X / Y (the error reached the funnel edge).
    pub const CLAMP_X: u32 = 1 << 0;
    pub const CLAMP_Y: u32 = 1 << 1;
    /// The state given to the controller was not finite: τ = 0 was sent.
    pub const NONFINITE_INPUT: u32 = 1 << 2;
    /// The controller's own computation became non-finite: τ = 0 was sent.
    pub const NONFINITE_INTERNAL: u32 = 1 << 3;
    /// Every bit defined in this version.
    pub const KNOWN: u32 = (1 << 4) - 1;
}

/// Command, supervisor → plant and controller.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Command {
    /// Increments with every command the supervisor sends.
    pub seq: u64,
    /// [`command_kind`].
    pub kind: u32,
    pub _pad: u32,
    /// START: the common t_0 [ns, CLOCK_MONOTONIC].
    pub t0_ns: u64,
    /// START: number of ticks N.
    pub ticks: u64,
    /// Kind-specific arguments (reserved: 0).
    pub args: [f64; 8],
}
versioned_type_name!(Command, COMMAND_TYPE_NAME, "wmr::Command.v-other");

pub mod command_kind {
    pub const START: u32 = 1;
    /// End the run at the next tick: publish the final state and exit.
    pub const STOP: u32 = 2;
    /// Zero torque and brake to rest; keep publishing state.
    pub const SAFE_STOP: u32 = 3;
    /// A physical disturbance from tick `ticks` on (see [`crate::InjectCommand`] for `args`).
    /// A plant that cannot apply it flags the next state INJECT_REFUSED.
    pub const INJECT: u32 = 4;
}

/// The physical disturbances a live INJECT can carry (`Command::args[0]`).
pub mod inject_kind {
    /// args[3..6] = extra P_x [N], P_y [N], M_d [N·m].
    pub const FORCE: u32 = 1;
    /// args[3..5] = extra slip velocity of the left / right wheel [m/s].
    pub const SLIP: u32 = 2;
    /// args[3] = extra lateral skid velocity [m/s].
    pub const SKID: u32 = 3;
    /// args[3..5] = extra mass [kg], extra yaw inertia [kg·m²].
    pub const PAYLOAD: u32 = 4;
}

/// A live injection, as the INJECT command carries it: plain data (the plant maps it onto its
/// own disturbance model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectCommand {
    /// The tick it takes effect from (the plant applies a late one at its next tick).
    pub k: u64,
    /// [`inject_kind`].
    pub kind: u32,
    /// Duration [s]; None = a step to the end of the run.
    pub for_s: Option<f64>,
    /// Edge duration of the slip/skid ramps [s].
    pub ramp_s: f64,
    pub values: [f64; 3],
}

/// Why an INJECT command's arguments are not a valid injection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BadInject {
    #[error("args[0] = {0} is not an injection kind (1 force, 2 slip, 3 skid, 4 payload)")]
    Kind(u32),
    #[error("for_s must be NaN (a step) or finite and > 0")]
    Duration,
    #[error("ramp_s must be finite and ≥ 0")]
    Ramp,
    #[error("values must be finite and within ±1e6")]
    Values,
}

impl InjectCommand {
    /// The command that carries it.
    pub fn to_command(&self, seq: u64) -> Command {
        let v = self.values;
        Command {
            seq,
            kind: command_kind::INJECT,
            ticks: self.k,
            args: [f64::from(self.kind), self.for_s.unwrap_or(f64::NAN), self.ramp_s, v[0], v[1], v[2], 0.0, 0.0],
            ..Default::default()
        }
    }

    /// The injection an INJECT command carries (every argument checked: it is a peer's message).
    pub fn from_command(c: &Command) -> Result<InjectCommand, BadInject> {
        let a = c.args;
        let kind = a[0];
        let k = kind as u32;
        if kind.fract() != 0.0 || !(1.0..=4.0).contains(&kind) {
            return Err(BadInject::Kind(if kind.is_finite() { kind as u32 } else { u32::MAX }));
        }
        let for_s = if a[1].is_nan() { None } else { Some(a[1]) };
        if for_s.is_some_and(|d| !d.is_finite() || d <= 0.0) {
            return Err(BadInject::Duration);
        }
        if !a[2].is_finite() || a[2] < 0.0 {
            return Err(BadInject::Ramp);
        }
        let values = [a[3], a[4], a[5]];
        if values.iter().any(|v| !v.is_finite() || v.abs() > 1e6) {
            return Err(BadInject::Values);
        }
        Ok(InjectCommand { k: c.ticks, kind: k, for_s, ramp_s: a[2], values })
    }
}

/// A request for a live injection, `supervisor inject` → the supervisor of a run: the text of
/// one `--inject` spec (`"at=now kind=force px=20 for=0.5s"`), UTF-8, `len` bytes of `text`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct InjectRequest {
    pub seq: u64,
    pub len: u32,
    pub _pad: u32,
    pub text: [u8; INJECT_TEXT_MAX],
}

/// Bytes of an [`InjectRequest`]'s text.
pub const INJECT_TEXT_MAX: usize = 112;

impl Default for InjectRequest {
    fn default() -> Self {
        InjectRequest { seq: 0, len: 0, _pad: 0, text: [0; INJECT_TEXT_MAX] }
    }
}

impl InjectRequest {
    /// None if the text does not fit.
    pub fn new(seq: u64, text: &str) -> Option<InjectRequest> {
        let b = text.as_bytes();
        if b.len() > INJECT_TEXT_MAX {
            return None;
        }
        let mut r = InjectRequest { seq, len: b.len() as u32, ..Default::default() };
        r.text[..b.len()].copy_from_slice(b);
        Some(r)
    }

    /// The text, if `len` is in range and the bytes are UTF-8 (a peer's message: checked).
    pub fn text(&self) -> Option<&str> {
        let n = self.len as usize;
        std::str::from_utf8(self.text.get(..n)?).ok()
    }
}
versioned_type_name!(InjectRequest, INJECT_REQUEST_TYPE_NAME, "wmr::InjectRequest.v-other");

/// Status and heartbeat, each process → supervisor (and peers).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Status {
    /// [`role`].
    pub role: u32,
    /// [`phase`].
    pub phase: u32,
    pub pid: u32,
    /// The contract version the sender speaks.
    pub contract_version: u32,
    /// Heartbeat counter: increments with every status sent.
    pub beat: u64,
    /// When this status was sent [ns].
    pub t_ns: u64,
    /// Last tick handled.
    pub last_seq: u64,
    /// Heap allocations the process's own code made inside its tick loop since the run started.
    pub loop_allocations: u64,
    /// Heap allocations iceoryx2 made inside the tick loop (its loan creates one per sample).
    pub loop_allocations_ipc: u64,
    /// Real-time settings in effect ([`rt_flags`]).
    pub rt_flags: u32,
    /// Phase detail ([`detail`]); for a drive fault the drive's own code.
    pub detail: u32,
    /// What the sender runs, stated with every status (the supervisor compares them before
    /// START and refuses a mismatch).
    pub settings: Settings,
}

/// A peer's settings as it runs them: what must agree between the peers and the supervisor
/// before START ([`stated`] says which fields the sender filled in; a peer that states
/// nothing, e.g. an outside peer written to an older text, is reported as unverified).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Settings {
    /// SHA-256 of the scenario's model as the sender parsed it (robot, nominal, trajectory,
    /// disturbances, controller gains: the run's length, initial pose, injections and `[rig]`
    /// left out, as they are stated or overridden on their own).
    pub scenario_sha256: [u8; 32],
    /// Period h [ns].
    pub h_ns: u64,
    /// Deadline D after t_k [ns].
    pub deadline_ns: u64,
    /// The plant's own watchdog [ticks].
    pub watchdog_ticks: u64,
    /// The initial pose of T [m, m, rad].
    pub initial_pose: [f64; 3],
    /// 1 warn, 2 hold, 3 zero.
    pub miss_policy: u32,
    /// The controller's id (`Torque::controller_id`); 0 from a plant.
    pub controller_id: u32,
    /// A drive bridge's drives' firmware line, NUL-padded ("0.6"); zeros otherwise.
    pub firmware: [u8; 16],
    /// [`stated`] bits.
    pub stated: u32,
    pub _pad: u32,
}

/// Which [`Settings`] fields a sender filled in.
pub mod stated {
    pub const SCENARIO: u32 = 1 << 0;
    /// The period h.
    pub const STEP: u32 = 1 << 1;
    /// The deadline D (a plant's: a controller answers as soon as it can, D is not its).
    pub const DEADLINE: u32 = 1 << 2;
    pub const WATCHDOG: u32 = 1 << 3;
    pub const INITIAL: u32 = 1 << 4;
    pub const MISS_POLICY: u32 = 1 << 5;
    pub const CONTROLLER: u32 = 1 << 6;
    pub const FIRMWARE: u32 = 1 << 7;
}
// SAFETY: as for the versioned payloads; the layout is frozen (pinned below).
unsafe impl ZeroCopySend for Status {
    unsafe fn type_name() -> &'static str {
        STATUS_TYPE_NAME
    }
}

pub mod role {
    pub const PLANT: u32 = 1;
    pub const CONTROLLER: u32 = 2;
    pub const SUPERVISOR: u32 = 3;
    pub fn name(r: u32) -> &'static str {
        match r {
            PLANT => "plant",
            CONTROLLER => "controller",
            SUPERVISOR => "supervisor",
            _ => "unknown",
        }
    }
}

pub mod phase {
    /// Services open, real-time set-up done, waiting for START.
    pub const READY: u32 = 1;
    pub const RUNNING: u32 = 2;
    pub const DONE: u32 = 3;
    pub const SAFE_STOP: u32 = 4;
    /// Failed (e.g. contract mismatch, drive fault); `detail` says why.
    pub const FAILED: u32 = 5;
    pub fn name(p: u32) -> &'static str {
        match p {
            READY => "ready",
            RUNNING => "running",
            DONE => "done",
            SAFE_STOP => "safe_stop",
            FAILED => "failed",
            _ => "unknown",
        }
    }
}

/// `Status::detail` codes below 0x1_0000; a drive fault is `DRIVE_FAULT_BASE | drive code`.
pub mod detail {
    pub const NONE: u32 = 0;
    /// The plant's watchdog engaged safe-stop (no valid torque for too long).
    pub const WATCHDOG: u32 = 1;
    /// A torque message broke the contract; the plant safe-stopped.
    pub const PEER_VIOLATION: u32 = 2;
    /// Safe-stop on the supervisor's command.
    pub const COMMANDED: u32 = 3;
    /// A STOP or SAFE_STOP (or state) could not be sent and had to be retried.
    pub const SEND_RETRIED: u32 = 4;
    /// The plant refused a START it read more than one period after its t_0 (the host stalled
    /// through the START lead) and stays READY: the supervisor names this, not a silent plant.
    pub const START_LATE: u32 = 5;
    /// Drive faults: the low 16 bits are the drive's own code.
    pub const DRIVE_FAULT_BASE: u32 = 0x1_0000;
}

pub mod rt_flags {
    pub const SCHED_FIFO: u32 = 1 << 0;
    pub const MLOCKALL: u32 = 1 << 1;
    pub const AFFINITY: u32 = 1 << 2;
    pub const TIMER_SLACK: u32 = 1 << 3;
    pub const DMA_LATENCY: u32 = 1 << 4;
    pub const KNOWN: u32 = (1 << 5) - 1;
}

// Layout pins: size and every field offset. A change here is a change of the contract.
macro_rules! pin {
    ($t:ty, $size:expr, $($f:ident = $o:expr),+ $(,)?) => {
        const _: () = assert!(size_of::<$t>() == $size);
        $(const _: () = assert!(offset_of!($t, $f) == $o);)+
    };
}
pin!(
    State,
    216,
    seq = 0,
    t_nominal_ns = 8,
    t_wake_ns = 16,
    t_publish_ns = 24,
    t_s = 32,
    x_m = 40,
    y_m = 48,
    xdot_mps = 56,
    ydot_mps = 64,
    theta_rad = 72,
    u_mps = 80,
    r_radps = 88,
    disturbance = 96,
    prev_applied_wheel_nm = 152,
    prev_step_ns = 168,
    flags = 176,
    _pad = 180,
    misses_total = 184,
    rejected_total = 192,
    late_total = 200,
    saturated_total = 208
);
pin!(
    Torque,
    64,
    seq = 0,
    tau_l_nm = 8,
    tau_r_nm = 16,
    t_receive_ns = 24,
    t_send_ns = 32,
    sigma = 40,
    flags = 56,
    controller_id = 60
);
pin!(Command, 96, seq = 0, kind = 8, _pad = 12, t0_ns = 16, ticks = 24, args = 32);
pin!(
    Status,
    176,
    role = 0,
    phase = 4,
    pid = 8,
    contract_version = 12,
    beat = 16,
    t_ns = 24,
    last_seq = 32,
    loop_allocations = 40,
    loop_allocations_ipc = 48,
    rt_flags = 56,
    detail = 60,
    settings = 64
);
pin!(
    Settings,
    112,
    scenario_sha256 = 0,
    h_ns = 32,
    deadline_ns = 40,
    watchdog_ticks = 48,
    initial_pose = 56,
    miss_policy = 80,
    controller_id = 84,
    firmware = 88,
    stated = 104,
    _pad = 108
);

pin!(InjectRequest, 128, seq = 0, len = 8, _pad = 12, text = 16);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_carry_the_version() {
        assert_eq!(unsafe { <State as ZeroCopySend>::type_name() }, "wmr::State.v1");
        assert_eq!(unsafe { <Torque as ZeroCopySend>::type_name() }, "wmr::Torque.v1");
        assert_eq!(unsafe { <Command as ZeroCopySend>::type_name() }, "wmr::Command.v1");
        assert_eq!(unsafe { <Status as ZeroCopySend>::type_name() }, "wmr::Status.s3");
    }

    #[test]
    fn version_suffix_parses_only_a_trailing_dot_v_number() {
        assert_eq!(version_suffix("wmr::State.v1"), 1);
        assert_eq!(version_suffix("wmr::State.v12"), 12);
        assert_eq!(version_suffix("wmr::State.s2"), 0);
        assert_eq!(version_suffix("wmr::State.v"), 0);
        assert_eq!(version_suffix("v1"), 0);
    }

    #[test]
    fn known_flag_masks_cover_every_named_bit() {
        use state_flags::*;
        let all = PREV_MISSED
            | PREV_REJECTED
            | SAFE_STOP
            | FINAL
            | STOPPED
            | AT_REST
            | DRIVE_FAULT
            | PEER_VIOLATION
            | INJECTED
            | INJECT_REFUSED
            | STOPPING;
        assert_eq!(all, KNOWN);
        use torque_flags as t;
        assert_eq!(t::CLAMP_X | t::CLAMP_Y | t::NONFINITE_INPUT | t::NONFINITE_INTERNAL, t::KNOWN);
    }
}
