//! A 64-bit value and the time it arrived, written by one thread (a bus's receive thread) and
//! read by another (the tick, start-up) without a lock: a sequence lock. Each pair is read
//! whole, so a reader never pairs a fresh timestamp with an old value (or the reverse), on any
//! memory model: the value and its time are plain relaxed atomics between a Release and an
//! Acquire fence on the sequence word, the scheme of Boehm's "Can seqlocks get along with
//! programming language memory models?" (MSPC 2012). x86 would hide a missing fence; AArch64,
//! a likely robot computer, does not.
//!
//! The reader never waits: it retries a torn read a bounded number of times and then says so
//! ([`Stamped::read`] gives `None`), and the caller keeps the reading it had (the tick then
//! sees the value as old, which its staleness and silence checks already judge).
//!
//! Generic over the atomic word ([`Word`]) so that the loom model check of the tests runs the
//! same code with loom's atomics.

use std::sync::atomic::Ordering::{Acquire, Relaxed, Release};
use std::sync::atomic::{AtomicU64, Ordering};

/// The atomic word the lock is made of: the standard one, or loom's in the model check.
pub trait Word {
    fn new(v: u64) -> Self;
    fn load(&self, o: Ordering) -> u64;
    fn store(&self, v: u64, o: Ordering);
    fn fence(o: Ordering);
}

impl Word for AtomicU64 {
    fn new(v: u64) -> Self {
        AtomicU64::new(v)
    }
    #[inline]
    fn load(&self, o: Ordering) -> u64 {
        AtomicU64::load(self, o)
    }
    #[inline]
    fn store(&self, v: u64, o: Ordering) {
        AtomicU64::store(self, v, o)
    }
    #[inline]
    fn fence(o: Ordering) {
        std::sync::atomic::fence(o)
    }
}

/// How often a reader retries a read that a write tore before it gives up for this call.
pub const READ_TRIES: u32 = 64;

/// A value with its arrival time [ns]; time 0 = never written.
#[derive(Debug)]
pub struct Stamped<W: Word = AtomicU64> {
    /// Even: stable; odd: a write is under way.
    seq: W,
    bits: W,
    at_ns: W,
}

impl<W: Word> Default for Stamped<W> {
    fn default() -> Self {
        Stamped { seq: W::new(0), bits: W::new(0), at_ns: W::new(0) }
    }
}

impl<W: Word> Stamped<W> {
    /// Writes a value and its time. One writer only (the bus's receive thread).
    #[inline]
    pub fn store(&self, bits: u64, at_ns: u64) {
        let s = self.seq.load(Relaxed);
        self.seq.store(s.wrapping_add(1), Relaxed);
        // the odd sequence is visible before either word changes
        W::fence(Release);
        self.bits.store(bits, Relaxed);
        self.at_ns.store(at_ns, Relaxed);
        self.seq.store(s.wrapping_add(2), Release);
    }

    /// The value and its time, read whole; `None` if writes tore every one of
    /// [`READ_TRIES`] attempts (never waits).
    #[inline]
    pub fn read(&self) -> Option<(u64, u64)> {
        self.read_tries(READ_TRIES)
    }

    #[inline]
    fn read_tries(&self, tries: u32) -> Option<(u64, u64)> {
        for _ in 0..tries {
            let s1 = self.seq.load(Acquire);
            if s1 & 1 == 1 {
                core::hint::spin_loop();
                continue;
            }
            let bits = self.bits.load(Relaxed);
            let at = self.at_ns.load(Relaxed);
            // both words are read before the sequence is read again
            W::fence(Acquire);
            if self.seq.load(Relaxed) == s1 {
                return Some((bits, at));
            }
        }
        None
    }

    /// When the last value arrived [ns] (0: never, or a write under way for every try).
    #[inline]
    pub fn at_ns(&self) -> u64 {
        self.read().map_or(0, |(_, t)| t)
    }

    /// A value has arrived.
    pub fn seen(&self) -> bool {
        self.at_ns() != 0
    }
}

/// Two 32-bit words in one value (the two signals of one CAN frame).
pub fn join(a: u32, b: u32) -> u64 {
    (u64::from(a) << 32) | u64::from(b)
}

/// The two 32-bit words of a value.
pub fn split(v: u64) -> (u32, u32) {
    ((v >> 32) as u32, v as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    impl Word for loom::sync::atomic::AtomicU64 {
        fn new(v: u64) -> Self {
            loom::sync::atomic::AtomicU64::new(v)
        }
        fn load(&self, o: Ordering) -> u64 {
            loom::sync::atomic::AtomicU64::load(self, o)
        }
        fn store(&self, v: u64, o: Ordering) {
            loom::sync::atomic::AtomicU64::store(self, v, o)
        }
        fn fence(o: Ordering) {
            loom::sync::atomic::fence(o)
        }
    }

    /// Every interleaving loom can build of one writer storing two pairs (value k with time
    /// 10·k) against a reader reading twice: whatever the reader gets is a pair that was
    /// written together, and a later read never goes back in time. (Two tries a read keep the
    /// model small; each try is the same code.)
    #[test]
    fn a_reader_never_pairs_a_value_with_another_values_time() {
        // bounded search (a preemption bound of 3): the unbounded one did not end in 5 minutes.
        // Checked to fail when the reader skips its second look at the sequence word.
        let mut b = loom::model::Builder::new();
        b.preemption_bound = Some(3);
        b.check(|| {
            let p = loom::sync::Arc::new(Stamped::<loom::sync::atomic::AtomicU64>::default());
            let w = p.clone();
            let writer = loom::thread::spawn(move || {
                w.store(1, 10);
                w.store(2, 20);
            });
            let mut last = 0;
            for _ in 0..2 {
                if let Some((v, t)) = p.read_tries(2) {
                    assert_eq!(t, v * 10, "value {v} read with time {t}");
                    assert!(t >= last, "time went back from {last} to {t}");
                    last = t;
                }
            }
            writer.join().unwrap();
            assert_eq!(p.read(), Some((2, 20)), "after the writer is done the last pair is read");
        });
    }

    #[test]
    fn words_join_and_split() {
        assert_eq!(split(join(0xDEAD_BEEF, 7)), (0xDEAD_BEEF, 7));
        let s = Stamped::<AtomicU64>::default();
        assert!(!s.seen());
        s.store(join(1, 2), 5);
        assert_eq!(s.read(), Some((join(1, 2), 5)));
        assert!(s.seen());
    }
}
