//! wmr-hil control core: the mathematics of SPEC.md as a pure library — no IPC, no clock, no
//! libc, no I/O on the per-tick path. The IPC contract lives in the `contract` crate, which this
//! crate never reaches (and which never reaches this one): the processes map between the two.
//!
//! Modules follow SPEC: [`params`] (Table 2), [`plant`] (§1.1–1.2), [`nominal`] (§1.4),
//! [`ppf`] (§3), [`control`] (§4–6), [`trajectory`] and [`disturbance`] (§7), [`scenario`]
//! (the TOML files), [`metrics`] and [`trace`] (§9), [`sim`] (the in-process simulator).

pub mod control;
pub mod disturbance;
pub mod error;
pub mod inject;
pub mod math;
pub mod metrics;
pub mod nominal;
pub mod params;
pub mod plant;
pub mod ppf;
pub mod scenario;
pub mod sim;
pub mod tabulate;
pub mod trace;
pub mod trajectory;

pub use error::ConfigError;
