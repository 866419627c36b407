//! The simulated drive: the WMR plant of `common` (RK4, slip, skid, external forces, payload
//! changes) behind the endpoint's [`Drive`] trait. `read` measures at t_k, `write` integrates
//! [t_k, t_{k+1}] with the torque held, `safe_stop` brakes within the contract's limits,
//! `inject` adds a live physical injection (command INJECT) from its tick on.

use common::disturbance::Disturbance;
use common::inject::{Inject, InjectKind, WithInjections};
use common::params::RobotParams;
use common::plant::{DisturbanceSource, Plant};
use common::sim::apply_payload;
use contract::endpoint::{Applied, Drive, DriveFault, Feedback};
use contract::timing::{BRAKE_ALPHA_RADPS2, BRAKE_DECEL_MPS2};
use contract::InjectCommand;

/// Live injections a run can take on top of the scenario's.
pub const LIVE_SLOTS: usize = 64;

pub struct SimDrive<'a> {
    pub plant: Plant,
    pub robot: RobotParams,
    pub base: &'a Disturbance,
    /// The scenario's physical injections, then the live ones in the order they came (the order
    /// `simulate --injections-from` adds them: the sum of their inputs is order-sensitive).
    /// Capacity reserved up front, so a live one never allocates on the tick path.
    injections: Vec<Inject>,
    pub h_s: f64,
}

impl<'a> SimDrive<'a> {
    pub fn new(plant: Plant, robot: RobotParams, base: &'a Disturbance, scheduled: &[Inject], h_s: f64) -> Self {
        let mut injections = Vec::with_capacity(scheduled.len() + LIVE_SLOTS);
        injections.extend_from_slice(scheduled);
        SimDrive { plant, robot, base, injections, h_s }
    }

    fn dist(&self) -> WithInjections<'_, Disturbance> {
        WithInjections { base: self.base, injections: &self.injections }
    }
}

impl Drive for SimDrive<'_> {
    fn name(&self) -> &str {
        "simulated WMR (common::plant)"
    }

    #[inline]
    fn read(&mut self, _k: u64, t_s: f64) -> Result<Feedback, DriveFault> {
        // payload changes take effect at the tick, exactly as `simulate` applies them
        apply_payload(&mut self.plant, &self.robot, &self.injections, t_s);
        let inp = self.dist().inputs(t_s);
        let m = self.plant.measure(inp.vs);
        let z = self.plant.state();
        Ok(Feedback {
            x_m: m.pos.x,
            y_m: m.pos.y,
            xdot_mps: m.vel.x,
            ydot_mps: m.vel.y,
            theta_rad: m.theta,
            u_mps: z[3],
            r_radps: z[4],
            disturbance: [inp.vs, inp.dvs, inp.dul_s, inp.dur_s, inp.px, inp.py, inp.md],
        })
    }

    #[inline]
    fn write(&mut self, _k: u64, t_s: f64, wheel_nm: [f64; 2]) -> Applied {
        let dist = WithInjections { base: self.base, injections: &self.injections };
        let info = self.plant.step(t_s, self.h_s, wheel_nm, &dist);
        Applied { wheel_nm: info.applied_wheel_nm, saturated: info.saturated }
    }

    #[inline]
    fn safe_stop(&mut self, _k: u64, _t_s: f64) -> Applied {
        self.plant.brake_step(self.h_s, BRAKE_DECEL_MPS2, BRAKE_ALPHA_RADPS2);
        Applied::default()
    }

    /// From tick k on, exactly as `simulate` applies an `[[inject]]` with `at_s` = k·h.
    fn inject(&mut self, _k: u64, t_s: f64, inj: &InjectCommand) -> bool {
        use contract::inject_kind as ik;
        let kind = match inj.kind {
            ik::FORCE => InjectKind::Force,
            ik::SLIP => InjectKind::Slip,
            ik::SKID => InjectKind::Skid,
            ik::PAYLOAD => InjectKind::Payload,
            _ => return false,
        };
        if self.injections.len() == self.injections.capacity() {
            return false;
        }
        match Inject::physical(kind, t_s, inj.for_s, inj.ramp_s, inj.values) {
            Some(i) => {
                self.injections.push(i);
                true
            }
            None => false,
        }
    }

    #[inline]
    fn at_rest(&self) -> bool {
        let z = self.plant.state();
        z[3] == 0.0 && z[4] == 0.0
    }
}
