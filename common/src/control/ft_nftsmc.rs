//! Baseline 3, fixed-time NFTSMC (SPEC §6, eqs 56–60, ref 51):
//! s = e₂ + κ₂⌊e₁⌉^ν₂ + κ₃Ω(e₁) with Ω as in §4 (threshold ε, exponent ν₃),
//! a = ẍ_d − κ₂ν₂|e₁|^(ν₂−1)e₂ − κ₃Ω̇(e₁) − κ⌊s⌉^ν − (D̄ + μ)·sign(s).

use super::fpp_nftsmc::omega;
use super::{
    finish, input_flags, safe_output, ControlOutput, Controller, ControllerKind, ControllerSnapshot, Measurement,
    Reference,
};
use crate::error::{Checker, ConfigError};
use crate::math::{abs_pow, sig, sign};
use crate::nominal::NominalModel;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FtNftsmcGains {
    pub kappa2: f64,
    pub nu2: f64,
    pub kappa3: f64,
    pub nu3: f64,
    pub epsilon: f64,
    pub kappa: f64,
    pub nu: f64,
    pub d_bar: f64,
    pub mu: f64,
}

impl Default for FtNftsmcGains {
    fn default() -> Self {
        FtNftsmcGains {
            kappa2: 1.0,
            nu2: 1.5,
            kappa3: 1.0,
            nu3: 0.6,
            epsilon: 0.01,
            kappa: 2.0,
            nu: 0.5,
            d_bar: 1.5,
            mu: 0.1,
        }
    }
}

impl FtNftsmcGains {
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "controller.ft_nftsmc" };
        c.positive("kappa2", self.kappa2)?;
        c.open("nu2", self.nu2, 1.0, f64::INFINITY)?;
        c.positive("kappa3", self.kappa3)?;
        c.open("nu3", self.nu3, 0.0, 1.0)?;
        c.positive("epsilon", self.epsilon)?;
        c.positive("kappa", self.kappa)?;
        c.open("nu", self.nu, 0.0, 1.0)?;
        c.non_negative("d_bar", self.d_bar)?;
        c.positive("mu", self.mu)
    }
}

#[derive(Debug, Clone)]
pub struct FtNftsmc {
    pub gains: FtNftsmcGains,
    model: NominalModel,
}

impl FtNftsmc {
    pub fn new(gains: FtNftsmcGains, model: NominalModel) -> Self {
        FtNftsmc { gains, model }
    }

    /// (s, a) for one channel.
    #[inline]
    pub fn channel(&self, e1: f64, e2: f64, xdd_d: f64) -> (f64, f64) {
        let g = &self.gains;
        let (om, om_dot) = omega(e1, e2, g.nu3, g.epsilon);
        let w = abs_pow(e1, g.nu2 - 1.0);
        let s = e2 + g.kappa2 * e1 * w + g.kappa3 * om;
        let a =
            xdd_d - g.kappa2 * g.nu2 * w * e2 - g.kappa3 * om_dot - g.kappa * sig(s, g.nu) - (g.d_bar + g.mu) * sign(s);
        (s, a)
    }
}

impl Controller for FtNftsmc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::FtNftsmc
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
        finish(&self.model, Vector2::new(ax, ay), m, Vector2::new(sx, sy), 0)
            .unwrap_or_else(|| safe_output(super::flags::NONFINITE_INTERNAL))
    }
    fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot { kind: ControllerKind::FtNftsmc, integral: [0.0; 2] }
    }
    fn restore(&mut self, s: &ControllerSnapshot) -> bool {
        s.kind == ControllerKind::FtNftsmc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::RobotParams;
    use proptest::prelude::*;

    proptest! {
        /// On ë = a + D: ṡ = D − κ⌊s⌉^ν − (D̄ + μ)·sign(s), so s·ṡ ≤ −μ|s| − κ|s|^(ν+1).
        #[test]
        fn surface_derivative(e1 in -1.0f64..1.0, e2 in -1.0f64..1.0, d in -1.5f64..1.5) {
            prop_assume!((e1.abs() - 0.01).abs() > 1e-4);
            let c = FtNftsmc::new(FtNftsmcGains::default(), NominalModel::new(&RobotParams::default()));
            let (s, a) = c.channel(e1, e2, 0.0);
            let h = 1e-7;
            let acc = a + d;
            let s_at = |t: f64| c.channel(e1 + e2 * t + 0.5 * acc * t * t, e2 + acc * t, 0.0).0;
            let fd = (s_at(h) - s_at(-h)) / (2.0 * h);
            let g = &c.gains;
            let expected = d - g.kappa * sig(s, g.nu) - (g.d_bar + g.mu) * sign(s);
            prop_assert!((fd - expected).abs() < 1e-4 * (1.0 + expected.abs()), "fd {fd} expected {expected}");
        }
    }
}
