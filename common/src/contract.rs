//! The IPC contract between plant (or a real drive bridge), controller and supervisor:
//! service names, payload layouts and their versioned type names, flags and commands.
//! docs/contract.md is the human-readable form of this file; keep the two in step.
//!
//! Every payload is `#[repr(C)]`, fixed size, and carries `seq` and CLOCK_MONOTONIC timestamps
//! in nanoseconds. The versioned payloads (state, torque, command) have a type name that ends in
//! `.v<CONTRACT_VERSION>`, so iceoryx2 refuses to connect peers of different versions; the status
//! payload is frozen and unversioned, so peers can always tell each other which version they speak.

use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};

/// The contract version this build speaks.
pub const CONTRACT_VERSION: u32 = 1;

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
    ($t:ty, $base:literal) => {
        // SAFETY: the type is #[repr(C)], contains only plain numbers and fixed arrays, and its
        // layout is pinned by the version in its name.
        unsafe impl ZeroCopySend for $t {
            unsafe fn type_name() -> &'static str {
                if spoken_version() == CONTRACT_VERSION {
                    concat!($base, ".v1")
                } else {
                    concat!($base, ".v-other")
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
    /// Measurement: X, Y of T [m], Ẋ, Ẏ of T including skid [m/s], θ [rad].
    pub x_m: f64,
    pub y_m: f64,
    pub xdot_mps: f64,
    pub ydot_mps: f64,
    pub theta_rad: f64,
    /// Plant-only truth, for the report: u [m/s], r [rad/s].
    pub u_mps: f64,
    pub r_radps: f64,
    /// Disturbances active at t_k: vˢ, v̇ˢ, u̇_lˢ, u̇_rˢ, P_x, P_y, M_d.
    pub disturbance: [f64; 7],
    /// Wheel torques [τ_L, τ_R] the plant integrated over [t_{k−1}, t_k) [N·m].
    pub prev_applied_wheel_nm: [f64; 2],
    /// Time the plant spent integrating tick k−1 [ns].
    pub prev_step_ns: u64,
    /// [`state_flags`] bits.
    pub flags: u32,
    pub _pad: u32,
    /// Running totals since the start of the run.
    pub misses_total: u64,
    pub rejected_total: u64,
    pub late_total: u64,
    pub saturated_total: u64,
}
versioned_type_name!(State, "wmr::State");

pub mod state_flags {
    /// τ_{k−1} missed its deadline (or was rejected) and the miss policy was applied.
    pub const PREV_MISSED: u32 = 1 << 0;
    /// τ_{k−1} arrived but was rejected (non-finite or out of range).
    pub const PREV_REJECTED: u32 = 1 << 1;
    /// Safe-stop is engaged: zero torque, brake applied.
    pub const SAFE_STOP: u32 = 1 << 2;
    /// Last message of the run (seq = N): carries the final state.
    pub const FINAL: u32 = 1 << 3;
    /// The run was stopped early by command.
    pub const STOPPED: u32 = 1 << 4;
    /// The robot is at rest (u = r = 0).
    pub const AT_REST: u32 = 1 << 5;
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
    /// Sliding variable per channel (diagnostic).
    pub sigma: [f64; 2],
    /// Controller event bits ([`crate::control::flags`]).
    pub flags: u32,
    /// [`crate::control::ControllerKind::id`].
    pub controller_id: u32,
}
versioned_type_name!(Torque, "wmr::Torque");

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
    /// Kind-specific arguments.
    pub args: [f64; 8],
}
versioned_type_name!(Command, "wmr::Command");

pub mod command_kind {
    pub const START: u32 = 1;
    /// End the run at the next tick: publish the final state and exit.
    pub const STOP: u32 = 2;
    /// Zero torque and brake to rest; keep publishing state.
    pub const SAFE_STOP: u32 = 3;
}

/// Status and heartbeat, each process → supervisor. Unversioned type name (`wmr::Status.s2`:
/// bump the suffix only if this layout ever changes; it is what lets two contract versions still
/// tell each other apart).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("wmr::Status.s2")]
pub struct Status {
    /// [`role`].
    pub role: u32,
    /// [`phase`].
    pub phase: u32,
    pub pid: u32,
    /// The contract version the sender speaks.
    pub contract_version: u32,
    /// Heartbeat counter.
    pub beat: u64,
    pub t_ns: u64,
    /// Last tick handled.
    pub last_seq: u64,
    /// Heap allocations the process's own code made inside its tick loop since the run started.
    pub loop_allocations: u64,
    /// Heap allocations iceoryx2 made inside the tick loop (its loan creates one per sample).
    pub loop_allocations_ipc: u64,
    /// Real-time settings in effect ([`rt_flags`]).
    pub rt_flags: u32,
    /// Exit/phase detail code (0 = none).
    pub detail: u32,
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
    /// Services open, waiting for START.
    pub const READY: u32 = 1;
    pub const RUNNING: u32 = 2;
    pub const DONE: u32 = 3;
    pub const SAFE_STOP: u32 = 4;
    /// Failed to connect (e.g. contract mismatch); `detail` says why.
    pub const FAILED: u32 = 5;
}

pub mod rt_flags {
    pub const SCHED_FIFO: u32 = 1 << 0;
    pub const MLOCKALL: u32 = 1 << 1;
    pub const AFFINITY: u32 = 1 << 2;
    pub const TIMER_SLACK: u32 = 1 << 3;
    pub const DMA_LATENCY: u32 = 1 << 4;
}

/// Service names, all below the run's own iceoryx2 prefix.
pub mod service {
    pub const STATE: &str = "wmr/state";
    pub const STATE_EVENT: &str = "wmr/state/event";
    pub const TORQUE: &str = "wmr/torque";
    pub const TORQUE_EVENT: &str = "wmr/torque/event";
    pub const COMMAND: &str = "wmr/command";
    pub const COMMAND_EVENT: &str = "wmr/command/event";
    pub const STATUS_PLANT: &str = "wmr/status/plant";
    pub const STATUS_CONTROLLER: &str = "wmr/status/controller";
    pub const STATUS_SUPERVISOR: &str = "wmr/status/supervisor";
}

/// Buffer of the supervisor's state and torque subscribers: it polls every few ms and must not
/// lose a sample to overflow even when it is descheduled for a while (4 s at 1 kHz).
pub const MONITOR_BUFFER: usize = 4096;

/// A run id: 1–40 characters of [A-Za-z0-9-]. It names the run's iceoryx2 prefix `wmr_<id>_`;
/// no `_` inside, so the prefix of one run is never the start of another's.
pub fn validate_run_id(id: &str) -> Result<(), String> {
    if !id.is_empty() && id.len() <= 40 && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-') {
        Ok(())
    } else {
        Err(format!("run id `{id}`: expected 1–40 characters of A-Z a-z 0-9 -"))
    }
}

/// The iceoryx2 file prefix of a run: every shared-memory file and every node and service of the
/// run carries it, so runs never see each other, and cleaning up a run is removing its prefix.
pub fn prefix(run_id: &str) -> String {
    format!("wmr_{run_id}_")
}

/// The iceoryx2 config of a run (default config with the run's prefix).
pub fn config(run_id: &str) -> Result<Config, String> {
    validate_run_id(run_id)?;
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(prefix(run_id).as_bytes())
        .map_err(|e| format!("run id `{run_id}`: not a valid file-name prefix: {e:?}"))?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids() {
        assert!(validate_run_id("t-1x").is_ok());
        assert!(validate_run_id("a_b").is_err());
        assert!(validate_run_id("").is_err());
        assert!(validate_run_id("a/b").is_err());
        assert!(validate_run_id(&"x".repeat(41)).is_err());
        assert!(config("abc").is_ok());
    }

    #[test]
    fn type_names_carry_the_version() {
        assert_eq!(unsafe { <State as ZeroCopySend>::type_name() }, "wmr::State.v1");
        assert_eq!(unsafe { <Torque as ZeroCopySend>::type_name() }, "wmr::Torque.v1");
        assert_eq!(unsafe { <Status as ZeroCopySend>::type_name() }, "wmr::Status.s2");
    }

    /// Layout is part of the contract: a change of size must come with a version bump.
    #[test]
    fn payload_sizes_are_pinned() {
        assert_eq!(std::mem::size_of::<State>(), 8 * 4 + 8 * 8 + 8 * 7 + 8 * 2 + 8 + 4 + 4 + 8 * 4);
        assert_eq!(std::mem::size_of::<Torque>(), 8 + 16 + 16 + 16 + 8);
        assert_eq!(std::mem::size_of::<Command>(), 8 + 8 + 8 + 8 + 64);
        assert_eq!(std::mem::size_of::<Status>(), 16 + 40 + 8);
    }
}
