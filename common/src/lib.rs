//! wmr-hil control core: the mathematics of SPEC.md as a pure library — no IPC, no clock, no I/O
//! on the per-tick path — plus the IPC contract ([`contract`]) and real-time plumbing ([`rt`], [`alloc_count`]) shared
//! by the three processes, kept in modules of their own.
//!
//! Modules follow SPEC: [`params`] (Table 2), [`plant`] (§1.1–1.2), [`nominal`] (§1.4),
//! [`ppf`] (§3), [`control`] (§4–6), [`trajectory`] and [`disturbance`] (§7), [`scenario`]
//! (the TOML files), [`metrics`] and [`trace`] (§9), [`sim`] (the in-process simulator).

pub mod alloc_count;
pub mod contract;
pub mod control;
pub mod disturbance;
pub mod error;
pub mod inject;
pub mod ipc;
pub mod math;
pub mod metrics;
pub mod nominal;
pub mod params;
pub mod plant;
pub mod ppf;
pub mod rt;
pub mod scenario;
pub mod sim;
pub mod trace;
pub mod trajectory;

pub use error::ConfigError;
