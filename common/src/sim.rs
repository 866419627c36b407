//! The in-process, deterministic simulator: plant, controller and reference in one loop with a
//! zero-order hold, exactly the per-tick calls the three-process rig makes (so both give the
//! same `trace_sha256`).

use crate::control::{flags, AnyController, Controller, ControllerKind};
use crate::inject::{robot_params_at, Inject, InjectKind, WithInjections};
use crate::metrics::{self, Metrics};
use crate::nominal::NominalModel;
use crate::plant::{tick_time, wheel_to_body, DisturbanceSource, Plant};
use crate::scenario::Scenario;
use crate::tabulate::Table;
use crate::trace::{trace_sha256, Sample};
use crate::trajectory::Reference;

/// Event counts of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Samples on which either channel hit the funnel clamp.
    pub clamp_events: u64,
    pub saturation_events: u64,
    /// Samples on which the controller returned its non-finite safe output.
    pub nonfinite_events: u64,
}

impl Counters {
    pub fn count(&mut self, control_flags: u32, saturated: bool) {
        if control_flags & (flags::CLAMP_X | flags::CLAMP_Y) != 0 {
            self.clamp_events += 1;
        }
        if control_flags & (flags::NONFINITE_INPUT | flags::NONFINITE_INTERNAL) != 0 {
            self.nonfinite_events += 1;
        }
        if saturated {
            self.saturation_events += 1;
        }
    }
}

/// A finished simulation.
#[derive(Debug, Clone)]
pub struct SimRun {
    pub controller: ControllerKind,
    pub initial: [f64; 3],
    pub samples: Vec<Sample>,
    pub final_state: [f64; 5],
    pub counters: Counters,
}

impl SimRun {
    pub fn metrics(&self) -> Metrics {
        metrics::compute(&self.samples, self.counters.clamp_events, self.counters.saturation_events)
    }

    pub fn trace_sha256(&self) -> String {
        trace_sha256(&self.samples)
    }
}

/// The controller a scenario asks for, with its nominal model.
pub fn build_controller(scn: &Scenario, kind: ControllerKind) -> AnyController {
    let model = NominalModel::new(&scn.nominal.apply(&scn.robot));
    AnyController::new(kind, &scn.controller, model, scn.sim.step_s)
}

/// Runs `kind` on `scn` from `pose` with the scenario's disturbances and physical injections
/// (faults are the rig's business and are ignored here).
pub fn simulate(scn: &Scenario, kind: ControllerKind, pose: [f64; 3]) -> SimRun {
    let injections = scn.physical_injections();
    simulate_with(scn, kind, pose, &WithInjections { base: &scn.disturbance, injections: &injections }, &injections)
}

/// Sets the plant's true parameters for tick time t (payload injections); shared by the
/// simulator and plant-proc so both change the plant at the same tick.
#[inline]
pub fn apply_payload(plant: &mut Plant, base: &crate::params::RobotParams, injections: &[Inject], t_s: f64) {
    if injections.iter().any(|i| i.kind == InjectKind::Payload) {
        let p = robot_params_at(base, injections, t_s);
        if p != plant.params {
            plant.set_params(p);
        }
    }
}

/// As [`simulate`] with any disturbance source and payload schedule.
pub fn simulate_with<D: DisturbanceSource>(
    scn: &Scenario,
    kind: ControllerKind,
    pose: [f64; 3],
    dist: &D,
    injections: &[Inject],
) -> SimRun {
    let mut samples = Vec::with_capacity(scn.ticks() as usize);
    let traj = scn.trajectory.build();
    let (final_state, counters) =
        simulate_into(scn, kind, pose, dist, injections, |_, t| traj.eval(t), |s| samples.push(*s));
    SimRun { controller: kind, initial: pose, samples, final_state, counters }
}

/// The metrics of a simulation, folded as it runs: nothing per tick is kept (the sweep), with
/// the disturbance and the reference from `table` (recorded for `scn`). Equal, bit for bit, to
/// `simulate_with(..).metrics()`.
pub fn simulate_metrics<D: DisturbanceSource>(
    scn: &Scenario,
    kind: ControllerKind,
    pose: [f64; 3],
    table: &Table,
    dist: &D,
    injections: &[Inject],
) -> (Metrics, Counters) {
    let mut m = metrics::Online::new();
    let replay = table.replay(dist);
    let traj = scn.trajectory.build();
    let reference = |k: u64, t: f64| table.reference(k, t).unwrap_or_else(|| traj.eval(t));
    let (_, c) = simulate_into(scn, kind, pose, &replay, injections, reference, |s| m.push(s));
    (m.finish(c.clamp_events, c.saturation_events), c)
}

/// The simulation loop: the reference of tick k at t from `reference`, every sample to `sink`
/// in order. Returns the final plant state and
/// the event counts.
pub fn simulate_into<D: DisturbanceSource>(
    scn: &Scenario,
    kind: ControllerKind,
    pose: [f64; 3],
    dist: &D,
    injections: &[Inject],
    reference: impl Fn(u64, f64) -> Reference,
    mut sink: impl FnMut(&Sample),
) -> ([f64; 5], Counters) {
    let h = scn.sim.step_s;
    let n = scn.ticks();
    let ppf = scn.controller.fpp_nftsmc.ppf();
    let mut plant = Plant::new(scn.robot, pose, scn.sim.plant_substeps);
    let mut ctrl = build_controller(scn, kind);
    let mut counters = Counters::default();
    for k in 0..n {
        let t = tick_time(k, h);
        apply_payload(&mut plant, &scn.robot, injections, t);
        let meas = plant.measure(dist.skid_mps(t));
        let r = reference(k, t);
        let out = ctrl.step(t, &meas, &r);
        let z = plant.state();
        let info = plant.step(t, h, out.wheel_torques_nm(), dist);
        counters.count(out.flags, info.saturated);
        let body = wheel_to_body(info.applied_wheel_nm);
        sink(&Sample {
            t_s: t,
            xd_m: [r.pos.x, r.pos.y],
            z: z.into(),
            tau_wheel_nm: info.applied_wheel_nm,
            tau_body_nm: [body.x, body.y],
            sigma: [out.sigma.x, out.sigma.y],
            p_m: ppf.eval(t).p,
        });
    }
    (plant.state().into(), counters)
}
