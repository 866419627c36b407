//! Baseline 2, NFTSMC with a recursive integral surface (SPEC §6, eqs 51–55, ref 29):
//! s = e₂ + κ₁e₁ + κ₂⌊e₁⌉^ν₁, s_r = s + κ₃s_I with ṡ_I = ⌊s⌉^ν₂,
//! a = ẍ_d − κ₁e₂ − κ₂ν₁|e₁|^(ν₁−1)e₂ − κ₃⌊s⌉^ν₂ − (D̄ + μ)·sign(s_r).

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
pub struct NftsmcGains {
    pub kappa1: f64,
    pub kappa2: f64,
    pub nu1: f64,
    pub kappa3: f64,
    pub nu2: f64,
    pub d_bar: f64,
    pub mu: f64,
}

impl Default for NftsmcGains {
    fn default() -> Self {
        NftsmcGains { kappa1: 1.5, kappa2: 1.0, nu1: 1.5, kappa3: 2.0, nu2: 0.6, d_bar: 1.5, mu: 0.1 }
    }
}

impl NftsmcGains {
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "controller.nftsmc" };
        c.positive("kappa1", self.kappa1)?;
        c.positive("kappa2", self.kappa2)?;
        c.open("nu1", self.nu1, 1.0, 2.0)?;
        c.positive("kappa3", self.kappa3)?;
        c.open("nu2", self.nu2, 0.0, 1.0)?;
        c.non_negative("d_bar", self.d_bar)?;
        c.positive("mu", self.mu)
    }
}

#[derive(Debug, Clone)]
pub struct Nftsmc {
    pub gains: NftsmcGains,
    model: NominalModel,
    h_s: f64,
    /// s_I per channel, s_I(0) = 0.
    s_int: [f64; 2],
}

impl Nftsmc {
    pub fn new(gains: NftsmcGains, model: NominalModel, h_s: f64) -> Self {
        Nftsmc { gains, model, h_s, s_int: [0.0; 2] }
    }

    /// (s, s_r, a, ⌊s⌉^ν₂) for one channel given its s_I; the last is ṡ_I.
    #[inline]
    pub fn channel(&self, e1: f64, e2: f64, xdd_d: f64, s_int: f64) -> (f64, f64, f64, f64) {
        let g = &self.gains;
        let w = abs_pow(e1, g.nu1 - 1.0);
        let s = e2 + g.kappa1 * e1 + g.kappa2 * e1 * w;
        let s_r = s + g.kappa3 * s_int;
        let s_pow = sig(s, g.nu2);
        let a = xdd_d - g.kappa1 * e2 - g.kappa2 * g.nu1 * w * e2 - g.kappa3 * s_pow - (g.d_bar + g.mu) * sign(s_r);
        (s, s_r, a, s_pow)
    }
}

impl Controller for Nftsmc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Nftsmc
    }
    fn step(&mut self, t_s: f64, m: &Measurement, r: &Reference) -> ControlOutput {
        let bad = input_flags(t_s, m, r);
        if bad != 0 {
            return safe_output(bad);
        }
        let e1 = m.pos - r.pos;
        let e2 = m.vel - r.vel;
        let (_, srx, ax, dx) = self.channel(e1.x, e2.x, r.acc.x, self.s_int[0]);
        let (_, sry, ay, dy) = self.channel(e1.y, e2.y, r.acc.y, self.s_int[1]);
        match finish(&self.model, Vector2::new(ax, ay), m, Vector2::new(srx, sry), 0) {
            Some(out) => {
                // forward Euler after use, as for ϑ in FPP-NFTSMC
                self.s_int[0] += self.h_s * dx;
                self.s_int[1] += self.h_s * dy;
                out
            }
            None => safe_output(super::flags::NONFINITE_INTERNAL),
        }
    }
    fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot { kind: ControllerKind::Nftsmc, integral: self.s_int }
    }
    fn restore(&mut self, s: &ControllerSnapshot) -> bool {
        if s.kind != ControllerKind::Nftsmc || !s.integral.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.s_int = s.integral;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::RobotParams;
    use proptest::prelude::*;

    proptest! {
        /// On ë = a + D: ṡ_r = D − (D̄ + μ)·sign(s_r), the property SPEC §6 derives.
        #[test]
        fn recursive_surface_derivative(e1 in -1.0f64..1.0, e2 in -1.0f64..1.0, si in -1.0f64..1.0, d in -1.5f64..1.5) {
            prop_assume!(e1.abs() > 1e-3);
            let c = Nftsmc::new(NftsmcGains::default(), NominalModel::new(&RobotParams::default()), 1e-3);
            let (s, s_r, a, _) = c.channel(e1, e2, 0.0, si);
            let h = 1e-7;
            let acc = a + d;
            let sr_at = |t: f64| {
                let e1t = e1 + e2 * t + 0.5 * acc * t * t;
                let e2t = e2 + acc * t;
                let sit = si + t * sig(s, c.gains.nu2);
                c.channel(e1t, e2t, 0.0, sit).1
            };
            let fd = (sr_at(h) - sr_at(-h)) / (2.0 * h);
            let expected = d - (c.gains.d_bar + c.gains.mu) * sign(s_r);
            prop_assert!((fd - expected).abs() < 1e-5, "fd {fd} expected {expected}");
        }
    }
}
