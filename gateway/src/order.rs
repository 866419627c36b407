//! The order check on what arrives from the far gateway: per kind, `gw_seq` increases by one a
//! message. A step back (a duplicate, a reordering) is dropped; a gap (messages the link lost) is
//! counted and the stream goes on from the new seq — but only a gap the link could have made:
//! at most one message per [`MIN_PERIOD_NS`] of the time since the last one delivered, plus
//! [`SLACK`]. A seq further ahead is refused, counted, and never becomes the floor, so one forged
//! sample cannot blind the link to every genuine message after it (issue: a `gw_seq` far ahead
//! was adopted and every genuine torque after it dropped as a step back). The first message of
//! a kind sets the floor, and is kept as `first`: what the link lost before it is not a gap.

/// The fastest a far gateway sends one kind: 10 kHz, ten times the rig's rate.
pub const MIN_PERIOD_NS: u64 = 100_000;
/// Messages a gap may hold beyond what the time since the last one explains.
pub const SLACK: u64 = 64;

/// What becomes of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Deliver,
    /// seq at or below the last delivered: a duplicate or a reordering.
    StepBack,
    /// seq further ahead than the link could have lost.
    JumpRefused,
}

/// Per kind: the last `gw_seq` delivered and what was counted.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Order {
    /// The `gw_seq` the stream began with here: 0 when nothing was lost before the first
    /// message (a sender that waited for the route), more if its first messages never came.
    pub first: Option<u64>,
    pub last: Option<u64>,
    #[serde(skip)]
    last_ns: u64,
    pub delivered: u64,
    pub lost: u64,
    pub out_of_order: u64,
    pub jumps_refused: u64,
}

impl Order {
    /// The verdict on the message with this `gw_seq`, arrived at `arrived_ns` (our clock).
    pub fn admit(&mut self, gw_seq: u64, arrived_ns: u64) -> Verdict {
        if let Some(l) = self.last {
            if gw_seq <= l {
                self.out_of_order += 1;
                return Verdict::StepBack;
            }
            let gap = gw_seq - l - 1;
            let plausible = arrived_ns.saturating_sub(self.last_ns) / MIN_PERIOD_NS + SLACK;
            if gap > plausible {
                self.jumps_refused += 1;
                return Verdict::JumpRefused;
            }
            self.lost += gap;
        }
        self.first.get_or_insert(gw_seq);
        self.last = Some(gw_seq);
        self.last_ns = arrived_ns;
        self.delivered += 1;
        Verdict::Deliver
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_forged_jump_is_refused_and_the_genuine_stream_goes_on() {
        let mut o = Order::default();
        for k in 0..100 {
            assert_eq!(o.admit(k, k * MS), Verdict::Deliver);
        }
        // the attack of the issue: one sample far ahead, then the genuine ones
        assert_eq!(o.admit(1_000_000_000, 100 * MS), Verdict::JumpRefused);
        for k in 100..200 {
            assert_eq!(o.admit(k, k * MS), Verdict::Deliver, "genuine {k}");
        }
        assert_eq!((o.delivered, o.lost, o.jumps_refused, o.out_of_order), (200, 0, 1, 0));
    }

    #[test]
    fn a_real_outage_is_a_gap_the_stream_resumes_after() {
        let mut o = Order::default();
        o.admit(0, 0);
        // 2 s without messages (a cut link) at 1 kHz: 1999 lost, then it resumes
        assert_eq!(o.admit(2000, 2000 * MS), Verdict::Deliver);
        assert_eq!(o.lost, 1999);
        // right after, a jump of more than SLACK in 1 ms is not what a link does
        assert_eq!(o.admit(2001 + SLACK + 11, 2001 * MS), Verdict::JumpRefused);
        assert_eq!(o.admit(2001, 2001 * MS), Verdict::Deliver);
        assert_eq!(o.first, Some(0));
    }

    /// A stream whose first messages never came (a lockstep run's state 0 dropped at the
    /// sender) begins later: `first` says where, and it is not counted as a gap.
    #[test]
    fn the_first_seq_delivered_is_kept() {
        let mut o = Order::default();
        assert_eq!(o.first, None);
        for k in 1..5 {
            assert_eq!(o.admit(k, k * MS), Verdict::Deliver);
        }
        assert_eq!((o.first, o.last, o.lost, o.delivered), (Some(1), Some(4), 0, 4));
    }

    proptest! {
        /// Whatever arrives, in whatever order and at whatever time: delivered seqs strictly
        /// increase, every message is counted once, every delivered gap is one the elapsed
        /// time explains, and the counts add up.
        #[test]
        fn order_delivers_increasing_plausible_seqs_only(
            msgs in proptest::collection::vec((0u64..1_000_000, 0u64..10_000_000), 0..200)
        ) {
            let mut o = Order::default();
            let mut now = 0u64;
            let mut out: Vec<(u64, u64)> = Vec::new();
            for (seq, dt) in &msgs {
                now += dt;
                if o.admit(*seq, now) == Verdict::Deliver {
                    out.push((*seq, now));
                }
            }
            prop_assert!(out.windows(2).all(|w| w[0].0 < w[1].0));
            for w in out.windows(2) {
                let gap = w[1].0 - w[0].0 - 1;
                prop_assert!(gap <= (w[1].1 - w[0].1) / MIN_PERIOD_NS + SLACK);
            }
            prop_assert_eq!(o.delivered as usize, out.len());
            prop_assert_eq!((o.delivered + o.out_of_order + o.jumps_refused) as usize, msgs.len());
            if let (Some(f), Some(l)) = (out.first(), out.last()) {
                prop_assert_eq!(o.lost, l.0 - f.0 + 1 - out.len() as u64);
            }
        }
    }
}
