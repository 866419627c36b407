//! The two models behind the C API, in plain Rust (no pointers): the paper's plant and one of
//! its controllers, built from the scenario the FMU carries in its resources, stepped exactly as
//! `supervisor simulate` steps them (common::sim::simulate_into), so a master that wires them
//! the same way reproduces its trace bit for bit.

use crate::vars;
use common::control::{AnyController, Controller, ControllerKind, ControllerSnapshot, Measurement};
use common::inject::{Inject, WithInjections};
use common::plant::{DisturbanceSource, Plant};
use common::scenario::Scenario;
use common::trajectory::{Reference, Trajectory};
use nalgebra::Vector2;

/// Why a call was refused (the C API logs it and returns fmi2Error).
pub type Refusal = String;

/// The communication point after [t, t + h]: on the grid k·h of `step_s` when h is that step
/// and t is on it (t_k = k·h as `common::plant::tick_time` computes it, so the time a model sees is
/// the simulator's bit for bit: t_k + h is not always (k + 1)·h in floating point); t + h else.
pub fn next_time(t_s: f64, h_s: f64, step_s: f64) -> f64 {
    if h_s == step_s {
        let k = (t_s / h_s).round();
        if common::plant::tick_time(k as u64, h_s) == t_s && k >= 0.0 {
            return common::plant::tick_time(k as u64 + 1, h_s);
        }
    }
    t_s + h_s
}

/// The plant FMU's model.
pub struct PlantModel {
    scn: Scenario,
    injections: Vec<Inject>,
    traj: Trajectory,
    plant: Plant,
    pose0: [f64; 3],
    tau_in_nm: [f64; 2],
    applied_nm: [f64; 2],
    brake: bool,
    /// The braking limits (decel [m/s²], yaw [rad/s²]): the rig's, from the FMU's wmr.toml.
    brake_limits: [f64; 2],
    t_s: f64,
}

impl PlantModel {
    pub fn new(scn: Scenario, brake_limits: [f64; 2]) -> PlantModel {
        let pose0 = scn.initial.pose;
        let plant = Plant::new(scn.robot, pose0, scn.sim.plant_substeps);
        PlantModel {
            injections: scn.physical_injections(),
            traj: scn.trajectory.build(),
            plant,
            pose0,
            tau_in_nm: [0.0; 2],
            applied_nm: [0.0; 2],
            brake: false,
            brake_limits,
            t_s: 0.0,
            scn,
        }
    }

    fn dist(&self) -> WithInjections<'_, common::disturbance::Disturbance> {
        WithInjections { base: &self.scn.disturbance, injections: &self.injections }
    }

    /// Start of the run at `t0_s` (the end of initialisation: the pose parameters are final).
    pub fn start(&mut self, t0_s: f64) {
        self.plant = Plant::new(self.scn.robot, self.pose0, self.scn.sim.plant_substeps);
        self.t_s = t0_s;
        common::sim::apply_payload(&mut self.plant, &self.scn.robot, &self.injections, t0_s);
    }

    pub fn set(&mut self, vr: u32, v: f64) -> Result<(), Refusal> {
        match vr {
            20 => self.tau_in_nm[0] = v,
            21 => self.tau_in_nm[1] = v,
            22 => self.brake = v > 0.5,
            30..=32 => self.pose0[(vr - 30) as usize] = v,
            _ => return Err(format!("value reference {vr} is not an input or parameter of the plant")),
        }
        Ok(())
    }

    pub fn get(&self, vr: u32) -> Result<f64, Refusal> {
        let z = self.plant.state();
        let m = self.plant.measure(self.dist().skid_mps(self.t_s));
        let r = self.traj.eval(self.t_s);
        Ok(match vr {
            0..=4 => z[vr as usize],
            5 => m.vel.x,
            6 => m.vel.y,
            7 => r.pos.x,
            8 => r.pos.y,
            9 => r.vel.x,
            10 => r.vel.y,
            11 => r.acc.x,
            12 => r.acc.y,
            13 => self.applied_nm[0],
            14 => self.applied_nm[1],
            20 => self.tau_in_nm[0],
            21 => self.tau_in_nm[1],
            22 => f64::from(u8::from(self.brake)),
            30..=32 => self.pose0[(vr - 30) as usize],
            _ => return Err(format!("no variable of the plant has value reference {vr}")),
        })
    }

    /// Integrates [t, t + h] with the torques held; the state becomes non-finite only if the
    /// model does (refused: the master sees fmi2Error, never a NaN state).
    pub fn step(&mut self, t_s: f64, h_s: f64) -> Result<(), Refusal> {
        if !(h_s > 0.0 && h_s.is_finite()) {
            return Err(format!("communication step {h_s} s: expected a positive step"));
        }
        if self.brake {
            // as the rig's own plant brakes (plant-proc's safe-stop): no drive torque
            self.plant.brake_step(h_s, self.brake_limits[0], self.brake_limits[1]);
            self.applied_nm = [0.0; 2];
        } else {
            let dist = WithInjections { base: &self.scn.disturbance, injections: &self.injections };
            self.applied_nm = self.plant.step(t_s, h_s, self.tau_in_nm, &dist).applied_wheel_nm;
        }
        self.t_s = next_time(t_s, h_s, self.scn.sim.step_s);
        common::sim::apply_payload(&mut self.plant, &self.scn.robot, &self.injections, self.t_s);
        let z = self.plant.state();
        if z.iter().any(|v| !v.is_finite()) {
            return Err(format!("the plant's state is not finite at t = {} s", self.t_s));
        }
        Ok(())
    }
}

/// A controller FMU's model. Its outputs at t are computed from its inputs at t when first read
/// (or at doStep), once: a later change of an input at the same t computes them again from the
/// controller's state before t (snapshot), so the law sees each sample exactly once.
pub struct ControllerModel {
    kind: ControllerKind,
    ctrl: AnyController,
    inputs: [f64; 11],
    out: Option<common::control::ControlOutput>,
    before: Option<ControllerSnapshot>,
    t_s: f64,
    step_s: f64,
}

impl ControllerModel {
    pub fn new(scn: &Scenario, kind: ControllerKind) -> ControllerModel {
        ControllerModel {
            kind,
            ctrl: common::sim::build_controller(scn, kind),
            inputs: [0.0; 11],
            out: None,
            before: None,
            t_s: 0.0,
            step_s: scn.sim.step_s,
        }
    }

    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    pub fn start(&mut self, t0_s: f64) {
        self.t_s = t0_s;
        self.out = None;
    }

    pub fn set(&mut self, vr: u32, v: f64) -> Result<(), Refusal> {
        let i = vr as usize;
        if i >= self.inputs.len() {
            return Err(format!("value reference {vr} is not an input of the controller"));
        }
        if self.inputs[i].to_bits() != v.to_bits() && self.out.is_some() {
            // computed already at this t from other inputs: back to the state before it
            if let Some(s) = self.before.take() {
                self.ctrl.restore(&s);
            }
            self.out = None;
        }
        self.inputs[i] = v;
        Ok(())
    }

    fn compute(&mut self) -> common::control::ControlOutput {
        if let Some(o) = self.out {
            return o;
        }
        let x = &self.inputs;
        let m = Measurement { pos: Vector2::new(x[0], x[1]), vel: Vector2::new(x[2], x[3]), theta: x[4] };
        let r =
            Reference { pos: Vector2::new(x[5], x[6]), vel: Vector2::new(x[7], x[8]), acc: Vector2::new(x[9], x[10]) };
        self.before = Some(self.ctrl.snapshot());
        let o = self.ctrl.step(self.t_s, &m, &r);
        self.out = Some(o);
        o
    }

    pub fn get(&mut self, vr: u32) -> Result<f64, Refusal> {
        if (vr as usize) < self.inputs.len() {
            return Ok(self.inputs[vr as usize]);
        }
        let o = self.compute();
        let w = o.wheel_torques_nm();
        Ok(match vr {
            20 => w[0],
            21 => w[1],
            22 => o.sigma.x,
            23 => o.sigma.y,
            _ => return Err(format!("no variable of the controller has value reference {vr}")),
        })
    }

    pub fn step(&mut self, t_s: f64, h_s: f64) -> Result<(), Refusal> {
        if !(h_s > 0.0 && h_s.is_finite()) {
            return Err(format!("communication step {h_s} s: expected a positive step"));
        }
        self.t_s = t_s;
        self.compute();
        self.t_s = next_time(t_s, h_s, self.step_s);
        self.out = None;
        self.before = None;
        Ok(())
    }
}

/// What an FMU's resources say it is (`resources/wmr.toml`).
#[derive(Debug, Clone, PartialEq)]
pub enum What {
    Plant,
    Controller(ControllerKind),
}

/// Reads `wmr.toml` (`what = "plant"` or `what = "controller"`, `controller = "smc"`).
pub fn what_of(text: &str) -> Result<What, Refusal> {
    what_and_brake(text).map(|w| w.0)
}

/// `wmr.toml`'s model and the plant's braking limits (`brake_decel_mps2`, `brake_alpha_radps2`;
/// both required of a plant: the packager writes the rig's).
pub fn what_and_brake(text: &str) -> Result<(What, [f64; 2]), Refusal> {
    let t: toml::Table = toml::from_str(text).map_err(|e| format!("wmr.toml: {e}"))?;
    let limit = |k: &str| -> Result<f64, Refusal> {
        let v = t.get(k).and_then(|v| v.as_float()).ok_or_else(|| format!("wmr.toml: `{k}` missing (a number)"))?;
        if v > 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(format!("wmr.toml: `{k}` = {v}: expected a positive number"))
        }
    };
    match t.get("what").and_then(|v| v.as_str()) {
        Some("plant") => Ok((What::Plant, [limit("brake_decel_mps2")?, limit("brake_alpha_radps2")?])),
        Some("controller") => what_controller(&t).map(|w| (w, [0.0; 2])),
        other => Err(format!("wmr.toml: what = {other:?}: expected \"plant\" or \"controller\"")),
    }
}

fn what_controller(t: &toml::Table) -> Result<What, Refusal> {
    let name = t.get("controller").and_then(|v| v.as_str()).unwrap_or("");
    name.parse::<ControllerKind>().map(What::Controller).map_err(|e| format!("wmr.toml: controller {name:?}: {e}"))
}

/// The variable table of a model.
pub fn table(w: &What) -> &'static [vars::Var] {
    match w {
        What::Plant => vars::PLANT,
        What::Controller(_) => vars::CONTROLLER,
    }
}
