//! The commands a plant takes at each tick (STOP, SAFE_STOP, INJECT; a START is a violation),
//! a live injection's tick, and the stop's braking after FINAL: the parts of the endpoint's
//! tick that a stop and an injection change.

use super::*;

impl<D: Drive, C: Clock, T: PlantTransport> PlantEndpoint<D, C, T> {
    /// The commands waiting at tick k; returns whether a STOP was among them.
    pub(super) fn take_commands(&mut self, k: u64) -> bool {
        let mut stopped = false;
        for _ in 0..DRAIN_MAX {
            let Some(c) = self.transport.recv_command() else { break };
            match c.kind {
                command_kind::STOP => stopped = true,
                command_kind::SAFE_STOP => self.engage(k, SafeStopCause::Commanded),
                command_kind::START => self.violation(Violation::CommandBadStart, Some(k), Example::Command(c)),
                command_kind::INJECT => match InjectCommand::from_command(&c) {
                    Ok(inj) if self.pending_inject.is_none() => self.pending_inject = Some(inj),
                    Ok(_) => self.next_flags |= state_flags::INJECT_REFUSED,
                    Err(_) => {
                        self.next_flags |= state_flags::INJECT_REFUSED;
                        self.violation(Violation::CommandBadInject, Some(k), Example::Command(c));
                    }
                },
                _ => self.violation(Violation::CommandUnknownKind, Some(k), Example::Command(c)),
            }
        }
        stopped
    }

    /// A live injection for tick j takes effect at that tick boundary: the drive is told before
    /// the step that ends at t_j (its last RK4 stage evaluates t_j, as it does for a scheduled
    /// one), so state j is the first to show it, and is flagged. A late one goes in for the
    /// next tick, the first it can still reach. Returns the flag for state k+1's (0: none).
    pub(super) fn take_injection(&mut self, k: u64, ticks: u64) -> u32 {
        let Some(inj) = self.pending_inject.filter(|p| p.k <= k + 1 && k < ticks) else {
            return 0;
        };
        self.pending_inject = None;
        let j = k + 1;
        let applied = !self.braking() && self.drive.inject(j, j as f64 * self.cfg.h_s, &inj);
        if applied {
            state_flags::INJECTED
        } else {
            state_flags::INJECT_REFUSED
        }
    }

    /// After FINAL with the robot still moving (the run's last tick came first, or the stop's
    /// braking ran into N): the brake goes on, on the same schedule, without states (the run's
    /// record ends at FINAL), until at rest or tick `until`. Returns (ticks braked, at rest).
    pub(super) fn brake_after_final(&mut self, start: Start, k_final: u64, until: u64) -> (u64, bool) {
        let faulted = |s: &Self| matches!(s.safe_stop, Some((_, SafeStopCause::DriveFault(_))));
        let mut k = k_final;
        // a faulted drive has no braking to trust (it was sent to Estop): nothing to wait for
        while !self.drive.at_rest() && k < until && !faulted(self) {
            k += 1;
            if !self.cfg.lockstep {
                self.clock.sleep_until_ns(start.t0_ns + k * self.cfg.h_ns);
            }
            let t_s = k as f64 * self.cfg.h_s;
            let now = self.clock.now_ns();
            self.drive.tick_time(now);
            if let Err(fault) = self.drive.read(k, t_s).and_then(|f| judge_feedback(&f).map_or(Ok(f), Err)) {
                self.engage(k, SafeStopCause::DriveFault(fault));
            }
            self.drive.safe_stop(k, t_s);
        }
        (k - k_final, self.drive.at_rest())
    }

    /// A STOP's braking is over at tick `k`: at rest, or at the bound counted from the first
    /// tick that braked (a safe-stop's, when the STOP came during one), or at once after a drive
    /// fault (Estop was sent: there is no braking to wait for).
    pub(super) fn stop_done(&self, k: u64, brake_ticks: u64) -> bool {
        self.stop_tick.is_some_and(|s| {
            let faulted = matches!(self.safe_stop, Some((_, SafeStopCause::DriveFault(_))));
            let from = if self.stop_in_safe_stop { self.safe_stop.map_or(s, |x| x.0) } else { s };
            faulted || self.drive.at_rest() || k >= from.saturating_add(brake_ticks)
        })
    }

    /// Safe-stopped, or stopping: the drive brakes, the controller's torques are not applied.
    #[inline]
    pub(super) fn braking(&self) -> bool {
        self.safe_stop.is_some() || self.stop_tick.is_some()
    }
}
