//! The connect phase's rules, pure: from what the shell sees while the peers come up, whether
//! to go on waiting, START, or give up — and why. The shell ([`super`]) observes (statuses,
//! ports, children) and carries the decision out; time is what the observation says, so every
//! path is a unit test on a virtual clock.
//!
//! Precedence, within one period: a contract mismatch names itself first (a peer of another
//! version may also exit, or never show a port); then a peer's refusal of its configuration
//! (`contract::refusal`: it exits too, and an attached one is never seen to); then a peer that
//! exited; then SIGINT/SIGTERM; then START once nothing is missing; then the connect timeout.

/// One period's observation while connecting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConnectObs {
    pub now_ns: u64,
    /// Endpoints still missing (READY statuses, publishers, subscribers).
    pub missing: usize,
    /// A peer's status speaks another contract version.
    pub mismatch: bool,
    /// A peer left its refusal of its configuration for this run.
    pub refused: bool,
    /// A child of ours exited.
    pub peer_exited: bool,
    /// SIGINT/SIGTERM received so far.
    pub interrupts: u32,
}

/// What the shell does next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConnectStep {
    /// Beat READY and look again in a period.
    Wait,
    /// Everything is there: START.
    Start,
    Mismatch,
    Refused,
    PeerExited,
    Interrupted,
    TimedOut,
}

/// The connect phase: started at `t0_ns`, gives up `timeout_ns` later.
#[derive(Debug, Clone, Copy)]
pub struct Connect {
    give_up_ns: u64,
}

impl Connect {
    pub fn new(t0_ns: u64, timeout_ns: u64) -> Connect {
        Connect { give_up_ns: t0_ns.saturating_add(timeout_ns) }
    }

    pub fn step(&self, o: &ConnectObs) -> ConnectStep {
        if o.mismatch {
            ConnectStep::Mismatch
        } else if o.refused {
            ConnectStep::Refused
        } else if o.peer_exited {
            ConnectStep::PeerExited
        } else if o.interrupts > 0 {
            ConnectStep::Interrupted
        } else if o.missing == 0 {
            ConnectStep::Start
        } else if o.now_ns > self.give_up_ns {
            ConnectStep::TimedOut
        } else {
            ConnectStep::Wait
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MS: u64 = 1_000_000;

    fn obs(now_ms: u64, missing: usize) -> ConnectObs {
        ConnectObs { now_ns: now_ms * MS, missing, ..Default::default() }
    }

    #[test]
    fn start_once_nothing_is_missing() {
        let c = Connect::new(0, 10_000 * MS);
        assert_eq!(c.step(&obs(1, 3)), ConnectStep::Wait);
        assert_eq!(c.step(&obs(2, 0)), ConnectStep::Start);
    }

    #[test]
    fn the_connect_timeout_ends_it_and_not_before() {
        let c = Connect::new(5 * MS, 10_000 * MS);
        assert_eq!(c.step(&obs(10_005, 1)), ConnectStep::Wait, "at the limit itself it still waits");
        assert_eq!(c.step(&obs(10_006, 1)), ConnectStep::TimedOut);
        // a rig that is complete in the last period starts
        assert_eq!(c.step(&obs(10_006, 0)), ConnectStep::Start);
    }

    #[test]
    fn a_mismatch_names_itself_before_the_exit_it_causes() {
        let c = Connect::new(0, 10 * MS);
        let o =
            ConnectObs { mismatch: true, refused: true, peer_exited: true, interrupts: 1, missing: 2, now_ns: 99 * MS };
        assert_eq!(c.step(&o), ConnectStep::Mismatch);
    }

    /// A refusal is named before the exit it comes with, and before a signal or the timeout.
    #[test]
    fn a_refusal_names_itself_before_the_exit_and_the_timeout() {
        let c = Connect::new(0, 10 * MS);
        let o = ConnectObs {
            refused: true,
            peer_exited: true,
            interrupts: 1,
            missing: 2,
            now_ns: 99 * MS,
            ..Default::default()
        };
        assert_eq!(c.step(&o), ConnectStep::Refused);
    }

    #[test]
    fn a_peer_that_exits_while_connecting_ends_it() {
        let c = Connect::new(0, 10 * MS);
        let o = ConnectObs { peer_exited: true, missing: 1, now_ns: MS, ..Default::default() };
        assert_eq!(c.step(&o), ConnectStep::PeerExited);
    }

    #[test]
    fn a_signal_while_connecting_ends_it_even_as_the_rig_completes() {
        let c = Connect::new(0, 10 * MS);
        assert_eq!(c.step(&ConnectObs { interrupts: 1, missing: 2, ..Default::default() }), ConnectStep::Interrupted);
        assert_eq!(c.step(&ConnectObs { interrupts: 1, missing: 0, ..Default::default() }), ConnectStep::Interrupted);
    }

    proptest! {
        /// Whatever is seen, Start needs nothing missing and nothing wrong, and a wait never
        /// outlives the timeout.
        #[test]
        fn start_and_wait_are_only_what_they_say(
            now_ms in 0u64..30_000, missing in 0usize..7, mismatch: bool, refused: bool, peer_exited: bool,
            interrupts in 0u32..3,
        ) {
            let c = Connect::new(0, 10_000 * MS);
            let o = ConnectObs { now_ns: now_ms * MS, missing, mismatch, refused, peer_exited, interrupts };
            let wrong = mismatch || refused || peer_exited || interrupts > 0;
            match c.step(&o) {
                ConnectStep::Start => prop_assert!(missing == 0 && !wrong),
                ConnectStep::Wait => prop_assert!(now_ms <= 10_000 && missing > 0 && !wrong),
                ConnectStep::TimedOut => prop_assert!(now_ms > 10_000 && missing > 0 && !wrong),
                ConnectStep::Refused => prop_assert!(refused && !mismatch),
                _ => prop_assert!(wrong),
            }
        }
    }
}
