//! drive-bridge: a plant-side peer of the wmr-hil contract for ODrive motor drives over CAN
//! Simple. The contract's plant endpoint owns the timing rules; this crate is the [`drive`]
//! behind it: the CAN Simple codec of both firmwares ([`cansimple`], the `odrive-cansimple`
//! crate), the transports ([`slcan`] framing over a
//! serial port, SocketCAN) with their receive threads ([`bus`]), odometry ([`odometry`]),
//! start-up ([`startup`]) and the config file ([`config`]).

pub mod bus;
pub use odrive_cansimple as cansimple;
pub mod config;
pub mod drive;
pub mod odometry;
pub mod slcan;
pub mod stamped;
pub mod startup;
pub mod watchdog;
