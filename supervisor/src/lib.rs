//! The supervisor's modules, as a library: the `supervisor` binary (`main.rs`) dispatches to
//! `cli`, and the fuzz targets (`fuzz/`) reach the readers of outside input through it (a run
//! folder read back: `runfile`).

pub mod cases;
pub mod cli;
pub mod exit;
pub mod index;
pub mod output;
pub mod run;
pub mod runfile;
pub mod scenario;
pub mod shard;
