//! Reading a run folder back: run.mcap ([`mcap`]) and the folder's other files ([`folder`]), for
//! `replay`, `export`, `report` and `simulate --injections-from`.

pub mod folder;
pub mod mcap;
pub mod recover;
pub mod signals;

#[cfg(test)]
mod catalogue_tests;
