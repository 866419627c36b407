//! The simulated drive: the WMR plant of `common` (RK4, slip, skid, external forces, payload
//! changes) behind the endpoint's [`Drive`] trait. `read` measures at t_k, `write` integrates
//! [t_k, t_{k+1}] with the torque held, `safe_stop` brakes within the contract's limits.

use common::disturbance::Disturbance;
use common::inject::{Inject, WithInjections};
use common::params::RobotParams;
use common::plant::{DisturbanceSource, Plant};
use common::sim::apply_payload;
use contract::endpoint::{Applied, Drive, DriveFault, Feedback};
use contract::timing::{BRAKE_ALPHA_RADPS2, BRAKE_DECEL_MPS2};

pub struct SimDrive<'a> {
    pub plant: Plant,
    pub robot: RobotParams,
    pub dist: WithInjections<'a, Disturbance>,
    pub injections: &'a [Inject],
    pub h_s: f64,
}

impl Drive for SimDrive<'_> {
    fn name(&self) -> &str {
        "simulated WMR (common::plant)"
    }

    #[inline]
    fn read(&mut self, _k: u64, t_s: f64) -> Result<Feedback, DriveFault> {
        // payload changes take effect at the tick, exactly as `simulate` applies them
        apply_payload(&mut self.plant, &self.robot, self.injections, t_s);
        let inp = self.dist.inputs(t_s);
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
        let info = self.plant.step(t_s, self.h_s, wheel_nm, &self.dist);
        Applied { wheel_nm: info.applied_wheel_nm, saturated: info.saturated }
    }

    #[inline]
    fn safe_stop(&mut self, _k: u64, _t_s: f64) -> Applied {
        self.plant.brake_step(self.h_s, BRAKE_DECEL_MPS2, BRAKE_ALPHA_RADPS2);
        Applied::default()
    }

    #[inline]
    fn at_rest(&self) -> bool {
        let z = self.plant.state();
        z[3] == 0.0 && z[4] == 0.0
    }
}
