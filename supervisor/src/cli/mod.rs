//! The subcommands, one module each, named as the subcommand (`report` is `supervisor report`).
//! A command module is no library for another: what two share lives below them (`crate::run`,
//! `crate::output::results`, `crate::runfile`, `crate::scenario`).

pub mod bench;
pub mod check;
pub mod conform;
pub mod export;
pub mod fmu;
pub mod inject;
pub mod replay;
pub mod report;
pub mod run;
pub mod runs;
pub mod simulate;
pub mod sweep;
pub mod test;
