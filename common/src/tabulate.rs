//! The disturbance and the reference of a run, evaluated once for many simulations of it (the
//! sweep).
//!
//! Both depend on time alone, and every simulation of a scenario asks for them at the same
//! instants: the reference at t_k, the measurement's skid at t_k and the RK4 stage times of each
//! step. A
//! [`Table`] records those answers once, in call order, by driving the plant's own step with
//! the source behind it (so the instants are the very floats the plant computes, not a
//! re-derivation); a [`Replay`] hands them back in that order. Every answer is checked against
//! the time asked (its bits): a mismatch computes from the source instead, so a replayed run is
//! bit-identical to a computed one whatever happens.

use crate::disturbance::BodyInputs;
use crate::plant::{tick_time, DisturbanceSource, Plant};
use crate::scenario::Scenario;
use crate::trajectory::Reference;
use std::cell::{Cell, RefCell};

#[derive(Debug, Clone, Copy)]
enum Answer {
    Skid(f64),
    Inputs(BodyInputs),
}

/// The answers of one run of a scenario, in the order the simulation loop asks.
#[derive(Debug, Clone)]
pub struct Table {
    entries: Vec<(u64, Answer)>,
    /// x_d(t_k) for tick k, with t_k's bits.
    references: Vec<(u64, Reference)>,
}

/// Records what the plant asks of the source.
struct Recorder<'a, D> {
    inner: &'a D,
    log: RefCell<Vec<(u64, Answer)>>,
}

impl<D: DisturbanceSource> DisturbanceSource for Recorder<'_, D> {
    fn inputs(&self, t_s: f64) -> BodyInputs {
        let v = self.inner.inputs(t_s);
        self.log.borrow_mut().push((t_s.to_bits(), Answer::Inputs(v)));
        v
    }
    fn skid_mps(&self, t_s: f64) -> f64 {
        let v = self.inner.skid_mps(t_s);
        self.log.borrow_mut().push((t_s.to_bits(), Answer::Skid(v)));
        v
    }
}

impl Table {
    /// The answers `dist` gives a simulation of `scn`, asked exactly as `sim::simulate_into`
    /// asks (the skid for the measurement, then the plant step; the step's times do not depend
    /// on the state or the torque).
    pub fn record<D: DisturbanceSource>(scn: &Scenario, dist: &D) -> Table {
        let n = scn.ticks();
        let h = scn.sim.step_s;
        let stages = 1 + 2 * scn.sim.plant_substeps.max(1) as usize;
        let rec = Recorder { inner: dist, log: RefCell::new(Vec::with_capacity(n as usize * (1 + stages))) };
        let mut plant = Plant::new(scn.robot, scn.initial.pose, scn.sim.plant_substeps);
        let traj = scn.trajectory.build();
        let mut references = Vec::with_capacity(n as usize);
        for k in 0..n {
            let t = tick_time(k, h);
            references.push((t.to_bits(), traj.eval(t)));
            let _ = rec.skid_mps(t);
            plant.step(t, h, [0.0, 0.0], &rec);
        }
        Table { entries: rec.log.into_inner(), references }
    }

    /// x_d of tick k, if recorded for this very t.
    #[inline]
    pub fn reference(&self, k: u64, t_s: f64) -> Option<Reference> {
        match self.references.get(k as usize) {
            Some(&(bits, r)) if bits == t_s.to_bits() => Some(r),
            _ => None,
        }
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// A replay for one simulation (cheap; one per thread and run).
    pub fn replay<'a, D: DisturbanceSource>(&'a self, source: &'a D) -> Replay<'a, D> {
        Replay { table: self, source, next: Cell::new(0), misses: Cell::new(0) }
    }
}

/// The table's answers in order, each checked against the time asked.
pub struct Replay<'a, D> {
    table: &'a Table,
    source: &'a D,
    next: Cell<usize>,
    misses: Cell<u64>,
}

impl<D> Replay<'_, D> {
    /// Questions the table could not answer (computed from the source instead).
    pub fn misses(&self) -> u64 {
        self.misses.get()
    }

    #[inline]
    fn take(&self, t_s: f64) -> Option<Answer> {
        let i = self.next.get();
        match self.table.entries.get(i) {
            Some(&(bits, a)) if bits == t_s.to_bits() => {
                self.next.set(i + 1);
                Some(a)
            }
            _ => {
                self.misses.set(self.misses.get() + 1);
                None
            }
        }
    }
}

impl<D: DisturbanceSource> DisturbanceSource for Replay<'_, D> {
    #[inline]
    fn inputs(&self, t_s: f64) -> BodyInputs {
        match self.take(t_s) {
            Some(Answer::Inputs(v)) => v,
            _ => self.source.inputs(t_s),
        }
    }
    #[inline]
    fn skid_mps(&self, t_s: f64) -> f64 {
        match self.take(t_s) {
            Some(Answer::Skid(v)) => v,
            _ => self.source.skid_mps(t_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControllerKind;
    use crate::inject::WithInjections;
    use crate::sim::{simulate, simulate_into, simulate_metrics};

    fn scenario(substeps: u32, duration_s: f64) -> Scenario {
        let mut scn =
            Scenario::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/u-shape.toml")))
                .unwrap();
        scn.sim.plant_substeps = substeps;
        scn.sim.duration_s = duration_s;
        scn
    }

    /// A replayed simulation equals the computed one bit for bit, with no question unanswered,
    /// for one and for several RK4 sub-steps, every controller and a pose off the start.
    #[test]
    fn replay_is_bit_identical_to_computing() {
        for substeps in [1, 3] {
            let scn = scenario(substeps, 6.0);
            let inj = scn.physical_injections();
            let dist = WithInjections { base: &scn.disturbance, injections: &inj };
            let table = Table::record(&scn, &dist);
            for kind in ControllerKind::ALL {
                let pose = [1.3, 0.9, 0.7];
                let replay = table.replay(&dist);
                let (m, c) = simulate_metrics(&scn, kind, pose, &table, &dist, &inj);
                // the same questions again through a replay of our own: all answered
                let _ = simulate_into(&scn, kind, pose, &replay, &inj, |_, t| scn.trajectory.build().eval(t), |_| {});
                assert_eq!(replay.misses(), 0, "{kind:?} substeps {substeps}");
                let full = simulate(&scn, kind, pose);
                assert_eq!(format!("{m:?}"), format!("{:?}", full.metrics()));
                assert_eq!(c, full.counters);
            }
        }
    }

    /// A replay asked at other times than recorded computes them: still exact, misses counted.
    #[test]
    fn a_table_of_another_run_falls_back_to_the_source() {
        let scn = scenario(1, 2.0);
        let inj = scn.physical_injections();
        let dist = WithInjections { base: &scn.disturbance, injections: &inj };
        let mut other = scn.clone();
        other.sim.step_s = 0.002;
        let table = Table::record(&other, &dist);
        let replay = table.replay(&dist);
        let _ = simulate_into(
            &scn,
            ControllerKind::FppNftsmc,
            [1.1, 1.1, 0.0],
            &replay,
            &inj,
            |_, t| scn.trajectory.build().eval(t),
            |_| {},
        );
        assert!(replay.misses() > 0);
        assert!(table.reference(1, 0.001).is_none(), "tick 1 of the other run is at 2 ms");
        let (m, _) = simulate_metrics(&scn, ControllerKind::FppNftsmc, [1.1, 1.1, 0.0], &table, &dist, &inj);
        let full = simulate(&scn, ControllerKind::FppNftsmc, [1.1, 1.1, 0.0]);
        assert_eq!(format!("{m:?}"), format!("{:?}", full.metrics()));
    }
}
