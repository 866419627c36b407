//! The tick join: state k, torque k and state k+1 brought together for tick k, in tick order,
//! in a fixed ring — so nothing of a run is held per tick for the whole run.
//!
//! States and torques are drained separately (and a recording may hold them in either order), so
//! torque k may come after state k+1. Tick k is joined once state k + `lag` has been seen (or at
//! [`TickJoin::finish`]); a torque whose tick is already joined is counted, never stored. The
//! monitor's online analysis, the recorder's `/wmr/timing` and `supervisor export` all join
//! through this one type, so the three agree tick for tick.
//!
//! Nothing a peer sends sizes anything here: the ring is sized by `lag`, and a message outside
//! the window [joined, joined + ring) is refused (counted), never indexed.

use contract::{State, Torque};

/// Tick k is joined once state k + this many has arrived: torque k, drained after the states,
/// may come after state k+1, and one later than this is far past any deadline.
pub const JOIN_LAG: u64 = 256;

/// Tick k with what is known of it (each part may be missing).
#[derive(Debug, Clone, Copy)]
pub struct Joined {
    pub k: u64,
    pub state: Option<State>,
    pub torque: Option<Torque>,
    pub next: Option<State>,
}

pub struct TickJoin {
    states: Vec<Option<State>>,
    torques: Vec<Option<Torque>>,
    /// The next tick to join.
    next: u64,
    /// The newest state seen (None before the first).
    newest: Option<u64>,
    lag: u64,
    /// Torques that came after their tick was joined, or too far ahead of the states.
    pub torques_unjoined: u64,
}

impl TickJoin {
    /// A join that holds tick k until state k + `lag` has been seen (`lag` ≥ 1).
    pub fn new(lag: u64) -> Self {
        let lag = lag.max(1);
        let ring = (4 * lag + 4) as usize;
        TickJoin {
            states: vec![None; ring],
            torques: vec![None; ring],
            next: 0,
            newest: None,
            lag,
            torques_unjoined: 0,
        }
    }

    fn ring(&self) -> u64 {
        self.states.len() as u64
    }

    fn slot(&self, k: u64) -> usize {
        (k % self.ring()) as usize
    }

    /// The newest state seen.
    pub fn newest_state(&self) -> Option<u64> {
        self.newest
    }

    /// State `s`: joins every tick that is now complete, handing each to `out` in order.
    pub fn push_state(&mut self, s: State, out: impl FnMut(&Joined)) {
        // older than the window: its tick is joined (the collectors' checks refuse a state
        // that goes back, so only a hostile or replayed stream gets here)
        if s.seq < self.next {
            return;
        }
        let mut out = out;
        // make room: a jump of more than the ring joins the ticks in between as missing
        if s.seq >= self.next + self.ring() - 1 {
            self.join_below(s.seq + 1 - (self.ring() - 1), &mut out);
        }
        let i = self.slot(s.seq);
        self.states[i] = Some(s);
        self.newest = Some(self.newest.map_or(s.seq, |n| n.max(s.seq)));
        if let Some(upto) = self.newest.and_then(|n| n.checked_sub(self.lag)) {
            self.join_below(upto, &mut out);
        }
    }

    /// Torque `t`: stored for its tick, or counted if that tick is joined or out of the window.
    pub fn push_torque(&mut self, t: Torque) -> bool {
        if t.seq < self.next || t.seq >= self.next + self.ring() {
            self.torques_unjoined += 1;
            return false;
        }
        let i = self.slot(t.seq);
        self.torques[i] = Some(t);
        true
    }

    /// Joins every tick below `upto`.
    fn join_below(&mut self, upto: u64, out: &mut impl FnMut(&Joined)) {
        while self.next < upto {
            let k = self.next;
            let (i, i1) = (self.slot(k), self.slot(k + 1));
            let state = self.states[i].filter(|s| s.seq == k);
            let torque = self.torques[i].filter(|t| t.seq == k);
            let next = self.states[i1].filter(|s| s.seq == k + 1);
            self.states[i] = None;
            self.torques[i] = None;
            self.next += 1;
            out(&Joined { k, state, torque, next });
        }
    }

    /// The end: joins every tick below the newest state (tick N − 1 when state N is the last).
    pub fn finish(&mut self, mut out: impl FnMut(&Joined)) {
        if let Some(n) = self.newest {
            self.join_below(n, &mut out);
        }
    }

    /// The end, the newest state's tick included (without its next state): what a replay of a
    /// run that ended early steps on.
    pub fn finish_all(&mut self, mut out: impl FnMut(&Joined)) {
        if let Some(n) = self.newest {
            self.join_below(n + 1, &mut out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn st(k: u64) -> State {
        State { seq: k, t_s: k as f64 * 1e-3, ..Default::default() }
    }
    fn tq(k: u64) -> Torque {
        Torque { seq: k, tau_l_nm: k as f64, ..Default::default() }
    }

    proptest! {
        /// Against a join over whole-run maps (the batch definition): for any arrival order that
        /// keeps each torque within `lag` states of its own, every tick is joined once, in order,
        /// with exactly the parts the maps have.
        #[test]
        fn agrees_with_the_batch_join(
            n in 1u64..400,
            lag in 1u64..40,
            missing_states in proptest::collection::btree_set(0u64..400, 0..40),
            missing_torques in proptest::collection::btree_set(0u64..400, 0..40),
            delays in proptest::collection::vec(0u64..40, 400),
        ) {
            let states: Vec<u64> = (0..=n).filter(|k| *k == n || !missing_states.contains(k)).collect();
            // torque k arrives after state k + delay (delay < lag), in that order
            let mut events: Vec<(u64, u8, u64)> = states.iter().map(|&k| (k, 0, k)).collect();
            for k in (0..n).filter(|k| !missing_torques.contains(k)) {
                let d = delays[k as usize] % lag;
                events.push((k + d, 1, k));
            }
            events.sort();
            let mut j = TickJoin::new(lag);
            let mut got = Vec::new();
            for (_, kind, k) in &events {
                if *kind == 0 {
                    j.push_state(st(*k), |x| got.push(*x));
                } else {
                    j.push_torque(tq(*k));
                }
            }
            j.finish(|x| got.push(*x));
            prop_assert_eq!(got.len() as u64, n);
            for (i, x) in got.iter().enumerate() {
                let k = i as u64;
                prop_assert_eq!(x.k, k);
                prop_assert_eq!(x.state.map(|s| s.seq), states.contains(&k).then_some(k));
                prop_assert_eq!(x.next.map(|s| s.seq), states.contains(&(k + 1)).then_some(k + 1));
                prop_assert_eq!(x.torque.map(|t| t.seq), (!missing_torques.contains(&k)).then_some(k));
            }
            prop_assert_eq!(j.torques_unjoined, 0);
        }

        /// Arbitrary seqs (a hostile peer) never panic and never index outside the ring; every
        /// joined tick comes once, in order.
        #[test]
        fn arbitrary_seqs_never_panic(msgs in proptest::collection::vec((any::<bool>(), 0u64..5_000), 0..300)) {
            let mut j = TickJoin::new(8);
            let mut last = None;
            let mut ok = true;
            let mut check = |x: &Joined| {
                ok &= last.is_none_or(|l: u64| x.k == l + 1) && (last.is_some() || x.k == 0);
                last = Some(x.k);
            };
            for (is_state, k) in msgs {
                if is_state { j.push_state(st(k), &mut check) } else { j.push_torque(tq(k)); }
            }
            j.finish(&mut check);
            prop_assert!(ok);
        }
    }

    #[test]
    fn a_torque_after_its_tick_is_counted_not_joined() {
        let mut j = TickJoin::new(2);
        let mut got = Vec::new();
        for k in 0..5 {
            j.push_state(st(k), |x| got.push(*x));
        }
        assert_eq!(j.next, 2);
        assert!(!j.push_torque(tq(1)));
        assert_eq!(j.torques_unjoined, 1);
        assert!(j.push_torque(tq(3)));
        j.finish(|x| got.push(*x));
        assert_eq!(got.len(), 4);
        assert!(got[1].torque.is_none() && got[3].torque.is_some());
    }
}
