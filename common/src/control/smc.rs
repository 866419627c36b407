//! Baseline 1, conventional SMC (SPEC §6, eqs 49–50): s = e₂ + c·e₁,
//! a = ẍ_d − c·e₂ − (D̄ + μ)·sign(s).

use super::{
    finish, input_flags, safe_output, ControlOutput, Controller, ControllerKind, ControllerSnapshot, Measurement,
    Reference,
};
use crate::error::{Checker, ConfigError};
use crate::math::sign;
use crate::nominal::NominalModel;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmcGains {
    pub c: f64,
    /// Bound D̄ on the lumped disturbance per channel [m/s²].
    pub d_bar: f64,
    pub mu: f64,
}

impl Default for SmcGains {
    fn default() -> Self {
        SmcGains { c: 1.5, d_bar: 1.5, mu: 0.1 }
    }
}

impl SmcGains {
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "controller.smc" };
        c.positive("c", self.c)?;
        c.non_negative("d_bar", self.d_bar)?;
        c.positive("mu", self.mu)
    }
}

#[derive(Debug, Clone)]
pub struct Smc {
    pub gains: SmcGains,
    model: NominalModel,
}

impl Smc {
    pub fn new(gains: SmcGains, model: NominalModel) -> Self {
        Smc { gains, model }
    }

    /// (s, a) for one channel.
    #[inline]
    pub fn channel(&self, e1: f64, e2: f64, xdd_d: f64) -> (f64, f64) {
        let g = &self.gains;
        let s = e2 + g.c * e1;
        (s, xdd_d - g.c * e2 - (g.d_bar + g.mu) * sign(s))
    }
}

impl Controller for Smc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Smc
    }
    fn step(&mut self, t_s: f64, m: &Measurement, r: &Reference) -> ControlOutput {
        let bad = input_flags(t_s, m, r);
        if bad != 0 {
            return safe_output(bad);
        }
        let e1 = m.pos - r.pos;
        let e2 = m.vel - r.vel;
        let (sx, ax) = self.channel(e1.x, e2.x, r.acc.x);
        let (sy, ay) = self.channel(e1.y, e2.y, r.acc.y);
        finish(&self.model, nalgebra::Vector2::new(ax, ay), m, nalgebra::Vector2::new(sx, sy), 0)
            .unwrap_or_else(|| safe_output(super::flags::NONFINITE_INTERNAL))
    }
    fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot { kind: ControllerKind::Smc, integral: [0.0; 2] }
    }
    fn restore(&mut self, s: &ControllerSnapshot) -> bool {
        s.kind == ControllerKind::Smc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::RobotParams;
    use proptest::prelude::*;

    proptest! {
        /// On the double integrator ë = a + D with |D| ≤ D̄, s·ṡ ≤ −μ|s| (the reaching condition).
        #[test]
        fn reaching_condition_holds(e1 in -1.0f64..1.0, e2 in -1.0f64..1.0, d in -1.5f64..1.5) {
            let c = Smc::new(SmcGains::default(), NominalModel::new(&RobotParams::default()));
            let (s, a) = c.channel(e1, e2, 0.0);
            // ṡ = ë₁ + c·ė₁ = (a + D) + c·e₂
            let sdot = a + d + c.gains.c * e2;
            prop_assert!(s * sdot <= -c.gains.mu * s.abs() + 1e-12);
        }
    }
}
