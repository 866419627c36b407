//! wmr-hil contract: what a peer of the rig needs, and nothing more.
//!
//! - [`payload`]: the message types, their flag bits, versions and pinned layouts;
//! - [`names`]: service names, run ids and the per-run iceoryx2 prefix;
//! - [`timing`]: every timing rule as a named constant;
//! - [`check`]: the rules a reader applies to what a peer sent (contract violations);
//! - [`telemetry`]: what a plant's drives measure (optional service `wmr/drive`);
//! - [`ipc`]: the iceoryx2 plumbing with typed errors;
//! - [`endpoint`]: the plant side of the contract as a state machine over a [`endpoint::Drive`];
//! - [`controller`]: the controller side as a state machine over a [`controller::ControlLaw`];
//! - [`rt`]: the real-time profile (SCHED_FIFO, mlockall, affinity), [`alloc_count`]: the
//!   counting allocator the loop processes install.
//!
//! It does not know the control core (`common`) and `common` does not know it: a drive bridge
//! depends on this crate alone for the IPC. docs/contract.md is the prose form of this crate.

pub mod alloc_count;
pub mod check;
pub mod controller;
pub mod endpoint;
pub mod ipc;
pub mod names;
pub mod payload;
pub mod refusal;
pub mod rt;
pub mod telemetry;
pub mod timing;

pub use names::service;
pub use payload::*;
