//! The monitor's own overrun, told from the plant's gap. The supervisor reads states through a
//! subscriber of [`contract::names::MONITOR_BUFFER`] samples with safe overflow: a monitor
//! held up long enough (a stall of the supervisor, a machine that starves it) loses the oldest,
//! and the next state it reads skips ticks. That is the monitor's loss, not a plant that skipped
//! them (`state_seq_gap`, exit 6): it is counted here and reported as a monitor overrun. The
//! gap is the monitor's only when the buffer can have overflowed: at least MONITOR_BUFFER states
//! from the gap's on were published by now (real-time: state k is published at t_0 + k·h, never
//! before; lockstep: at the run's own rate so far, with a factor 2 to spare, since the last
//! drain). Otherwise the plant skipped them and it stays a violation.

use contract::check::RunShape;
use contract::names::MONITOR_BUFFER;

/// The overruns counted, and what they need to know.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Overruns {
    /// Drains that found the buffer had overflowed.
    pub events: u64,
    /// States the monitor lost (so the trace is incomplete; the robot was not affected).
    pub states_lost: u64,
    #[serde(skip)]
    last_drain_end_ns: u64,
}

impl Overruns {
    /// A drain ended at `now_ns`.
    pub fn drained(&mut self, now_ns: u64) {
        self.last_drain_end_ns = now_ns;
    }

    /// Whether a gap from `prev_seq` to `seq` (arrived at `now_ns`) can be the monitor's own
    /// loss; if so it is counted. `accepted` states arrived since `first_ns`.
    pub fn excuse(&mut self, shape: &RunShape, prev_seq: u64, seq: u64, now_ns: u64, accepted: (u64, u64)) -> bool {
        let buffer = MONITOR_BUFFER as u64;
        let possible = match shape.t0_ns {
            Some(t0) => now_ns >= t0.saturating_add(seq.saturating_add(buffer - 1).saturating_mul(shape.h_ns)),
            None => {
                let (n, first_ns) = accepted;
                let elapsed = now_ns.saturating_sub(first_ns);
                let held = now_ns.saturating_sub(self.last_drain_end_ns);
                // states per ns so far × how long the monitor was away
                n > 0 && elapsed > 0 && 2 * (held as u128) * (n as u128) >= (buffer as u128) * (elapsed as u128)
            }
        };
        if possible {
            self.events += 1;
            self.states_lost += seq.saturating_sub(prev_seq).saturating_sub(1);
        }
        possible
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: u64 = 1_000_000;

    fn rt() -> RunShape {
        RunShape { ticks: 100_000, h_ns: H, t0_ns: Some(1_000 * H), max_torque_nm: 10.0 }
    }

    /// Real time: a gap is the monitor's only once MONITOR_BUFFER states from it on can have
    /// been published (state k at t_0 + k·h).
    #[test]
    fn a_gap_is_the_monitors_only_when_the_buffer_can_have_filled() {
        let mut o = Overruns::default();
        let (prev, seq) = (10, 5_000);
        let full_at = 1_000 * H + (seq + MONITOR_BUFFER as u64 - 1) * H;
        assert!(!o.excuse(&rt(), prev, seq, full_at - 1, (0, 0)), "the plant skipped: the buffer could not be full");
        assert_eq!((o.events, o.states_lost), (0, 0));
        assert!(o.excuse(&rt(), prev, seq, full_at, (0, 0)));
        assert_eq!((o.events, o.states_lost), (1, seq - prev - 1));
    }

    /// Lockstep: by the run's own rate, against how long the monitor was away.
    #[test]
    fn in_lockstep_the_rate_so_far_decides() {
        let ls = RunShape { t0_ns: None, ..rt() };
        let mut o = Overruns::default();
        // 100 000 states in 1 s: 4 096 fill in ~41 ms; away 10 ms is not enough, 30 ms is (×2)
        o.drained(2_000 * H);
        assert!(!o.excuse(&ls, 1, 9_000, 2_010 * H, (100_000, 1_010 * H)));
        assert!(o.excuse(&ls, 1, 9_000, 2_030 * H, (100_000, 1_030 * H)));
        assert_eq!(o.states_lost, 8_998);
    }
}
