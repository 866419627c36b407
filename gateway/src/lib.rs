//! The gateway's pure parts, as a library: the checked envelope of what crosses the link
//! ([`wire`]) and its order check ([`order`]). The `wmr-gateway` binary uses them; so do the fuzz
//! targets (`fuzz/`).

pub mod order;
pub mod wire;
