//! Two machines, two clocks: what the plant side does to the controller's timestamps.
//!
//! CLOCK_MONOTONIC of another host is unrelated to ours (it counts from that host's boot), so a
//! remote `t_send_ns` would fail every "not in the future" rule of the plant and the supervisor.
//! The plant-side gateway therefore restamps what it delivers from the controller's host onto
//! the plant's clock, keeping what is a duration on the far clock:
//! - a torque's `t_send_ns` becomes the time it arrived at this gateway (so the rig's loop
//!   latency, t_send − the state's t_publish, is state publish → torque arrival at the plant,
//!   on the plant's clock only), and `t_receive_ns` that minus the controller's own compute time
//!   (`t_send_ns − t_receive_ns` on its clock, clamped at 0);
//! - a controller status' `t_ns` becomes its arrival time.
//!
//! `seq` and every other field are delivered as sent. The controller side restamps nothing: the
//! controller does not judge the plant's timestamps, and the states it answers keep theirs, so
//! the supervisor joins them on the plant's clock.

use contract::{Status, Torque};

/// A torque from the far host, on our clock (`arrived_ns`).
pub fn torque_here(t: &Torque, arrived_ns: u64) -> Torque {
    let compute = t.t_send_ns.saturating_sub(t.t_receive_ns);
    Torque { t_send_ns: arrived_ns, t_receive_ns: arrived_ns.saturating_sub(compute), ..*t }
}

/// A status from the far host, on our clock.
pub fn status_here(s: &Status, arrived_ns: u64) -> Status {
    Status { t_ns: arrived_ns, ..*s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torque_keeps_its_compute_time_on_our_clock() {
        let t = Torque { seq: 9, t_receive_ns: 1_000, t_send_ns: 1_250, tau_l_nm: 3.0, ..Default::default() };
        let h = torque_here(&t, 5_000_000);
        assert_eq!((h.seq, h.tau_l_nm, h.t_send_ns, h.t_receive_ns), (9, 3.0, 5_000_000, 4_999_750));
        // a far clock that reads backwards gives 0 compute, never an underflow
        let bad = Torque { t_receive_ns: 10, t_send_ns: 5, ..t };
        assert_eq!(torque_here(&bad, 7).t_receive_ns, 7);
        assert_eq!(torque_here(&t, 100).t_receive_ns, 0);
    }
}
