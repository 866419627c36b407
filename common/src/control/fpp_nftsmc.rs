//! FPP-NFTSMC (SPEC §3–5): prescribed-performance error transform, the non-singular fast
//! terminal sliding surface σ = ξ₂ + Π(ξ₁) + ϰ₃Ω(ξ₁), and the USOSM switching law with
//! integral state ϑ. Per-axis implementation of SPEC §5.1.

use super::{
    finish, input_flags, safe_output, ControlOutput, Controller, ControllerKind, ControllerSnapshot, Measurement,
    Reference,
};
use crate::error::{Checker, ConfigError};
use crate::math::{abs_pow, sign};
use crate::nominal::NominalModel;
use crate::ppf::{chi, etf_xi1, sigma_term, xi2, Ppf, PpfValue};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Where χ⁻¹ sits in the switching term (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Reading {
    /// τ_sw = M₀⁻¹χ⁻¹[−β₁Γ₁(σ) + ϑ]: exactly Lemma 1 in σ (default).
    #[default]
    A,
    /// τ_sw = M₀⁻¹[−β₁Γ₁(σ) + ϑ]: Lemma 1 up to the factor χ; needs β about 50× smaller.
    B,
}

/// Gains of FPP-NFTSMC, SPEC Table 3 by default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FppGains {
    /// PPF initial half-width p₀ [m].
    pub p0_m: f64,
    /// PPF final half-width p∞ [m].
    pub p_inf_m: f64,
    /// PPF decay rate λ [1/s].
    pub lambda_per_s: f64,
    pub kappa1: f64,
    pub kappa2: f64,
    pub alpha2: f64,
    pub kappa3: f64,
    pub alpha3: f64,
    pub epsilon: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub gamma: f64,
    pub reading: Reading,
}

impl Default for FppGains {
    fn default() -> Self {
        FppGains {
            p0_m: 0.5,
            p_inf_m: 0.01,
            lambda_per_s: 1.5,
            kappa1: 2.0,
            kappa2: 0.5,
            alpha2: 1.5,
            kappa3: 1.0,
            alpha3: 0.6,
            epsilon: 0.05,
            beta1: 30.0,
            beta2: 1000.0,
            gamma: 0.05,
            reading: Reading::A,
        }
    }
}

impl FppGains {
    pub fn ppf(&self) -> Ppf {
        Ppf { p0_m: self.p0_m, p_inf_m: self.p_inf_m, lambda_per_s: self.lambda_per_s }
    }

    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "controller.fpp_nftsmc" };
        c.positive("p_inf_m", self.p_inf_m)?;
        c.open("p0_m", self.p0_m, self.p_inf_m, f64::INFINITY).map_err(|_| {
            ConfigError::out_of_range(
                file,
                "controller.fpp_nftsmc.p0_m",
                self.p0_m,
                &format!("p0_m > p_inf_m = {}", self.p_inf_m),
            )
        })?;
        c.positive("lambda_per_s", self.lambda_per_s)?;
        c.positive("kappa1", self.kappa1)?;
        c.positive("kappa2", self.kappa2)?;
        c.open("alpha2", self.alpha2, 1.0, f64::INFINITY)?;
        c.positive("kappa3", self.kappa3)?;
        c.open("alpha3", self.alpha3, 0.0, 1.0)?;
        c.positive("epsilon", self.epsilon)?;
        c.positive("beta1", self.beta1)?;
        c.positive("beta2", self.beta2)?;
        c.positive("gamma", self.gamma)
    }
}

/// |ρ| is kept at most this far inside the funnel edge (SPEC §10.1).
pub const RHO_LIMIT: f64 = 1.0 - 1e-6;

/// Γ₁(x) = ⌊x⌉^{1/2} + γ⌊x⌉^{3/2} (SPEC §2, eq 2), with one square root.
#[inline]
pub fn gamma1(x: f64, gamma: f64) -> f64 {
    let r = x.abs().sqrt();
    sign(x) * r + gamma * x * r
}

/// Γ₂(x) = Γ₁'(x)Γ₁(x) = ½sign(x) + 2γx + (3/2)γ²⌊x⌉² (SPEC §2, eq 2).
#[inline]
pub fn gamma2(x: f64, gamma: f64) -> f64 {
    0.5 * sign(x) + 2.0 * gamma * x + 1.5 * gamma * gamma * x * x.abs()
}

/// Ω(ξ₁) of SPEC §4 and its time derivative for ξ̇₁ = ξ₂: ⌊ξ₁⌉^α₃ outside ε, linear inside.
/// |ξ₁|^(α₃−1) is evaluated only for |ξ₁| ≥ ε (SPEC §10.4), once for both values.
#[inline]
pub fn omega(xi1: f64, xi2: f64, alpha3: f64, eps: f64) -> (f64, f64) {
    let k = if xi1.abs() >= eps { abs_pow(xi1, alpha3 - 1.0) } else { eps.powf(alpha3 - 1.0) };
    if xi1.abs() >= eps {
        (xi1 * k, alpha3 * k * xi2)
    } else {
        (k * xi1, k * xi2)
    }
}

/// Per-channel intermediate values of one step (exposed for tests and diagnostics).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Channel {
    pub rho: f64,
    pub xi1: f64,
    pub xi2: f64,
    pub chi: f64,
    pub sigma: f64,
    /// Virtual acceleration a of SPEC §5.1.
    pub a: f64,
    pub clamped: bool,
}

#[derive(Debug, Clone)]
pub struct FppNftsmc {
    pub gains: FppGains,
    model: NominalModel,
    ppf: Ppf,
    h_s: f64,
    /// ϑ per channel (eq 36), ϑ(0) = 0.
    vartheta: [f64; 2],
}

impl FppNftsmc {
    pub fn new(gains: FppGains, model: NominalModel, h_s: f64) -> Self {
        FppNftsmc { gains, model, ppf: gains.ppf(), h_s, vartheta: [0.0; 2] }
    }

    /// SPEC §5.1 for one channel, given ϑ of that channel. Pure.
    #[inline]
    pub fn channel(&self, v: &PpfValue, e1: f64, e2: f64, xdd_d: f64, vartheta: f64) -> Channel {
        let g = &self.gains;
        let raw = e1 / v.p;
        let rho = raw.clamp(-RHO_LIMIT, RHO_LIMIT);
        let clamped = raw.abs() > RHO_LIMIT || raw.is_nan();
        let xi1 = etf_xi1(rho);
        let chi = chi(xi1, v.p);
        let xi2 = xi2(chi, e2, v.pdot, rho);
        let sig_term = sigma_term(v, rho, xi1, xi2);
        // ⌊ξ₁⌉^α₂ = ξ₁|ξ₁|^(α₂−1): one powf serves Π and Π̇
        let w = abs_pow(xi1, g.alpha2 - 1.0);
        let pi = g.kappa1 * xi1 + g.kappa2 * xi1 * w;
        let pi_dot = (g.kappa1 + g.kappa2 * g.alpha2 * w) * xi2;
        let (om, om_dot) = omega(xi1, xi2, g.alpha3, g.epsilon);
        let sigma = xi2 + pi + g.kappa3 * om;
        let sw = -g.beta1 * gamma1(sigma, g.gamma) + vartheta;
        let sw = match g.reading {
            Reading::A => sw / chi,
            Reading::B => sw,
        };
        let a = xdd_d + sig_term - (pi_dot + g.kappa3 * om_dot) / chi + sw;
        Channel { rho, xi1, xi2, chi, sigma, a, clamped }
    }
}

impl Controller for FppNftsmc {
    fn kind(&self) -> ControllerKind {
        ControllerKind::FppNftsmc
    }

    fn step(&mut self, t_s: f64, m: &Measurement, r: &Reference) -> ControlOutput {
        let bad = input_flags(t_s, m, r);
        if bad != 0 {
            return safe_output(bad);
        }
        let v = self.ppf.eval(t_s);
        let e1 = m.pos - r.pos;
        let e2 = m.vel - r.vel;
        let cx = self.channel(&v, e1.x, e2.x, r.acc.x, self.vartheta[0]);
        let cy = self.channel(&v, e1.y, e2.y, r.acc.y, self.vartheta[1]);
        let mut fl = 0;
        if cx.clamped {
            fl |= super::flags::CLAMP_X;
        }
        if cy.clamped {
            fl |= super::flags::CLAMP_Y;
        }
        let sigma = Vector2::new(cx.sigma, cy.sigma);
        match finish(&self.model, Vector2::new(cx.a, cy.a), m, sigma, fl) {
            Some(out) => {
                // Forward Euler on ϑ after ϑ_k has been used (SPEC §5.1, §10.5).
                let g = &self.gains;
                self.vartheta[0] -= self.h_s * g.beta2 * gamma2(cx.sigma, g.gamma);
                self.vartheta[1] -= self.h_s * g.beta2 * gamma2(cy.sigma, g.gamma);
                out
            }
            None => safe_output(fl | super::flags::NONFINITE_INTERNAL),
        }
    }

    fn snapshot(&self) -> ControllerSnapshot {
        ControllerSnapshot { kind: ControllerKind::FppNftsmc, integral: self.vartheta }
    }

    fn restore(&mut self, s: &ControllerSnapshot) -> bool {
        if s.kind != ControllerKind::FppNftsmc || !s.integral.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.vartheta = s.integral;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::RobotParams;
    use proptest::prelude::*;

    fn ctrl() -> FppNftsmc {
        FppNftsmc::new(FppGains::default(), NominalModel::new(&RobotParams::default()), 1e-3)
    }

    proptest! {
        /// Γ₂ = Γ₁'·Γ₁ (eq 2), against a finite difference of Γ₁.
        #[test]
        fn gamma2_is_gamma1_prime_times_gamma1(x in 0.001f64..50.0, neg in any::<bool>(), gamma in 0.01f64..0.5) {
            let x = if neg { -x } else { x };
            let h = 1e-7 * x.abs();
            let d = (gamma1(x + h, gamma) - gamma1(x - h, gamma)) / (2.0 * h);
            let g2 = d * gamma1(x, gamma);
            prop_assert!((g2 - gamma2(x, gamma)).abs() < 1e-5 * (1.0 + g2.abs()));
        }

        /// Ω̇ is the time derivative of Ω along ξ̇₁ = ξ₂ (away from the switch at |ξ₁| = ε).
        #[test]
        fn omega_dot_matches_finite_difference(xi1 in -3.0f64..3.0, xi2 in -2.0f64..2.0) {
            prop_assume!((xi1.abs() - 0.05).abs() > 1e-4 && xi1.abs() > 1e-6);
            let h = 1e-8;
            let (a, _) = omega(xi1 - h * xi2, 0.0, 0.6, 0.05);
            let (b, _) = omega(xi1 + h * xi2, 0.0, 0.6, 0.05);
            let (_, od) = omega(xi1, xi2, 0.6, 0.05);
            prop_assert!(((b - a) / (2.0 * h) - od).abs() < 1e-4 * (1.0 + od.abs()));
        }

        /// σ̇ along the closed loop has the Lemma-1 form (SPEC §5, reading A):
        /// σ̇ = −β₁Γ₁(σ) + ϑ + χD when the plant is ẍ₁ = a + D. Here we apply the virtual
        /// acceleration to the double integrator e₁ (D = const), advance ξ-space numerically,
        /// and compare the finite-difference σ̇ with the Lemma-1 right-hand side.
        #[test]
        fn sigma_dot_has_lemma1_form(frac in -0.9f64..0.9, e2 in -0.5f64..0.5, th in -5.0f64..5.0, dist in -1.0f64..1.0, t in 0.0f64..2.0) {
            let c = ctrl();
            let ppf = c.gains.ppf();
            let e1 = frac * ppf.eval(t).p;
            // reference at rest at the origin, so ẍ_d = 0
            let ch0 = c.channel(&ppf.eval(t), e1, e2, 0.0, th);
            // the closed loop: ë₁ = a + dist, integrate over ±h with a Taylor step
            let h = 1e-6;
            let acc = ch0.a + dist;
            let sigma_at = |s: f64| {
                let e1s = e1 + e2 * s + 0.5 * acc * s * s;
                let e2s = e2 + acc * s;
                c.channel(&ppf.eval(t + s), e1s, e2s, 0.0, th).sigma
            };
            let fd = (sigma_at(h) - sigma_at(-h)) / (2.0 * h);
            let lemma1 = -c.gains.beta1 * gamma1(ch0.sigma, c.gains.gamma) + th + ch0.chi * dist;
            prop_assume!((ch0.xi1.abs() - c.gains.epsilon).abs() > 1e-3);
            prop_assert!((fd - lemma1).abs() < 1e-4 * (1.0 + lemma1.abs()), "fd {fd} lemma1 {lemma1}");
        }
    }

    proptest! {
        /// The one-sqrt Γ₁ and the product form of Γ₂ equal the signed-power definitions of eq (2).
        #[test]
        fn gamma_forms_match_signed_powers(x in -100.0f64..100.0, gamma in 0.0f64..1.0) {
            use crate::math::sig;
            let g1 = sig(x, 0.5) + gamma * sig(x, 1.5);
            let g2 = 0.5 * sign(x) + 2.0 * gamma * x + 1.5 * gamma * gamma * sig(x, 2.0);
            prop_assert!((gamma1(x, gamma) - g1).abs() < 1e-12 * (1.0 + g1.abs()));
            prop_assert!((gamma2(x, gamma) - g2).abs() < 1e-12 * (1.0 + g2.abs()));
        }
    }

    /// Ω is continuous at |ξ₁| = ε (C⁰; its slope jumps by α₃, SPEC §4 note).
    #[test]
    fn omega_is_continuous_at_epsilon() {
        for &s in &[1.0, -1.0] {
            let (a, _) = omega(s * (0.05 - 1e-12), 0.0, 0.6, 0.05);
            let (b, _) = omega(s * (0.05 + 1e-12), 0.0, 0.6, 0.05);
            assert!((a - b).abs() < 1e-10);
        }
    }

    /// The USOSM of Lemma 1 (eq 1) with β₁, β₂ from Table 3 converges from initial states six
    /// orders of magnitude apart, and the settling time stays bounded (uniform in x(0)).
    #[test]
    fn usosm_converges_uniformly_in_initial_state() {
        let g = FppGains::default();
        let settle = |x0: f64| {
            let (mut x1, mut x2) = (x0, 0.0);
            let h = 1e-6;
            let mut t_in = None;
            for k in 0..5_000_000u64 {
                // the Lemma 1 system with a bounded perturbation derivative
                let t = k as f64 * h;
                let ddot = 20.0 * (3.0 * t).sin();
                let dx1 = -g.beta1 * gamma1(x1, g.gamma) + x2;
                let dx2 = -g.beta2 * gamma2(x1, g.gamma) + ddot;
                x1 += h * dx1;
                x2 += h * dx2;
                if x1.abs() < 1e-3 && x2.abs() < 1.0 {
                    if t_in.is_none() {
                        t_in = Some(t);
                    }
                } else {
                    t_in = None;
                }
            }
            t_in.expect("converged")
        };
        let times: Vec<f64> = [1e-2, 1e0, 1e2, 1e4].iter().map(|&x| settle(x)).collect();
        // uniformity: from x0 = 1e4 the time is not 1e6× the time from 1e-2; a fixed bound holds
        let bound = 1.0;
        for (x0, t) in [1e-2, 1e0, 1e2, 1e4].iter().zip(&times) {
            assert!(*t < bound, "x0 {x0}: settled at {t} s");
        }
        assert!(times[3] < 20.0 * times[1].max(1e-3), "{times:?}");
    }

    #[test]
    fn nan_measurement_gives_zero_torque_and_flag() {
        let mut c = ctrl();
        let m = Measurement { pos: Vector2::new(f64::NAN, 0.0), ..Default::default() };
        let out = c.step(0.0, &m, &Reference::default());
        assert_eq!(out.tau, Vector2::zeros());
        assert_ne!(out.flags & super::super::flags::NONFINITE_INPUT, 0);
        assert_eq!(c.snapshot().integral, [0.0, 0.0]);
    }

    #[test]
    fn funnel_exit_is_clamped_and_flagged() {
        let mut c = ctrl();
        let m = Measurement { pos: Vector2::new(0.6, 0.0), ..Default::default() };
        let out = c.step(0.0, &m, &Reference::default());
        assert_ne!(out.flags & super::super::flags::CLAMP_X, 0);
        assert_eq!(out.flags & super::super::flags::CLAMP_Y, 0);
        assert!(out.tau.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn snapshot_restore_round_trip_and_kind_check() {
        let mut c = ctrl();
        let m = Measurement { pos: Vector2::new(0.1, 0.1), ..Default::default() };
        for k in 0..10 {
            c.step(k as f64 * 1e-3, &m, &Reference::default());
        }
        let s = c.snapshot();
        let mut d = ctrl();
        assert!(d.restore(&s));
        assert_eq!(c.step(0.01, &m, &Reference::default()), d.step(0.01, &m, &Reference::default()));
        let other = ControllerSnapshot { kind: ControllerKind::Smc, integral: [1.0, 1.0] };
        assert!(!d.restore(&other));
    }
}
