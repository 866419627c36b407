//! Hidden test modes (`--test-misbehave MODE`): a plant that breaks one rule of the contract on
//! purpose, so tests can check that the supervisor and `supervisor conform` catch exactly that.
//! A wrapper around the real transport; the endpoint itself stays correct.

use contract::endpoint::PlantTransport;
use contract::{state_flags, Command, State, Status, Torque};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// At tick 50, publish a state with FINAL and seq = 10¹² (the Python-plant bug of the issue).
    FinalSeq1e12,
    /// Report `prev_applied_wheel_nm` at half of what was applied.
    EchoWrong,
    /// Renumber every torque to the newest state, so a late torque is applied.
    AcceptLate,
}

pub struct Misbehaving<T: PlantTransport> {
    pub inner: T,
    pub mode: Mode,
    last_seq: u64,
    /// AcceptLate: the seq a late torque was renumbered to; the genuine one is swallowed.
    swallow: Option<u64>,
}

impl<T: PlantTransport> Misbehaving<T> {
    pub fn new(inner: T, mode: Mode) -> Self {
        Misbehaving { inner, mode, last_seq: 0, swallow: None }
    }
}

impl<T: PlantTransport> PlantTransport for Misbehaving<T> {
    fn send_state(&mut self, s: &State) -> bool {
        self.last_seq = s.seq;
        let mut s = *s;
        match self.mode {
            Mode::FinalSeq1e12 if s.seq == 50 => {
                s.seq = 1_000_000_000_000;
                s.flags |= state_flags::FINAL;
            }
            Mode::EchoWrong => s.prev_applied_wheel_nm = s.prev_applied_wheel_nm.map(|t| 0.5 * t),
            _ => {}
        }
        self.inner.send_state(&s)
    }
    fn recv_torque(&mut self) -> Option<Torque> {
        let mut t = self.inner.recv_torque()?;
        if self.mode == Mode::AcceptLate {
            // the genuine torques a renumbered late one stands in for are dropped
            while self.swallow.is_some_and(|s| t.seq <= s) {
                t = self.inner.recv_torque()?;
            }
            if t.seq < self.last_seq {
                t.seq = self.last_seq;
                self.swallow = Some(t.seq);
            }
        }
        Some(t)
    }
    fn recv_command(&mut self) -> Option<Command> {
        self.inner.recv_command()
    }
    fn send_status(&mut self, s: &Status) -> bool {
        self.inner.send_status(s)
    }
    fn wait_torque(&mut self, timeout_ns: u64) {
        self.inner.wait_torque(timeout_ns)
    }
    fn arm_deadline(&mut self, t_ns: u64) {
        self.inner.arm_deadline(t_ns)
    }
    fn wait_torque_until(&mut self, t_ns: u64) {
        self.inner.wait_torque_until(t_ns)
    }
}
