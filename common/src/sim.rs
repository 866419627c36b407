//! The in-process, deterministic simulator: plant, controller and reference in one loop with a
//! zero-order hold, exactly the per-tick calls the three-process rig makes (so both give the
//! same `trace_sha256`).

use crate::control::{flags, AnyController, Controller, ControllerKind};
use crate::metrics::{self, Metrics};
use crate::nominal::NominalModel;
use crate::plant::{tick_time, wheel_to_body, DisturbanceSource, Plant};
use crate::scenario::Scenario;
use crate::trace::{trace_sha256, Sample};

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
    pub fn metrics(&self, scn: &Scenario) -> Metrics {
        metrics::compute(
            &self.samples,
            &scn.controller.fpp_nftsmc.ppf(),
            self.counters.clamp_events,
            self.counters.saturation_events,
        )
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

/// Runs `kind` on `scn` from `pose` with the scenario's own disturbances.
pub fn simulate(scn: &Scenario, kind: ControllerKind, pose: [f64; 3]) -> SimRun {
    simulate_with(scn, kind, pose, &scn.disturbance)
}

/// As [`simulate`] with any disturbance source (scenario plus injections, for example).
pub fn simulate_with<D: DisturbanceSource>(scn: &Scenario, kind: ControllerKind, pose: [f64; 3], dist: &D) -> SimRun {
    let h = scn.sim.step_s;
    let n = scn.ticks();
    let traj = scn.trajectory.build();
    let ppf = scn.controller.fpp_nftsmc.ppf();
    let mut plant = Plant::new(scn.robot, pose, scn.sim.plant_substeps);
    let mut ctrl = build_controller(scn, kind);
    let mut counters = Counters::default();
    let mut samples = Vec::with_capacity(n as usize);
    for k in 0..n {
        let t = tick_time(k, h);
        let meas = plant.measure(dist.skid_mps(t));
        let r = traj.eval(t);
        let out = ctrl.step(t, &meas, &r);
        let z = plant.state();
        let info = plant.step(t, h, out.wheel_torques_nm(), dist);
        counters.count(out.flags, info.saturated);
        let body = wheel_to_body(info.applied_wheel_nm);
        samples.push(Sample {
            t_s: t,
            xd_m: [r.pos.x, r.pos.y],
            z: z.into(),
            tau_wheel_nm: info.applied_wheel_nm,
            tau_body_nm: [body.x, body.y],
            sigma: [out.sigma.x, out.sigma.y],
            p_m: ppf.eval(t).p,
        });
    }
    SimRun { controller: kind, initial: pose, samples, final_state: plant.state().into(), counters }
}
