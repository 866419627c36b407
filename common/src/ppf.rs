//! Prescribed performance function and error transformation (SPEC §3.2–3.4).
//!
//! P(t) is the funnel half-width; the ETF maps the constrained error e₁ ∈ (−P, P) to the
//! unconstrained ξ₁ = tan(π e₁ / 2P), and back with e₁ = P·(2/π)·atan ξ₁.

use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_2_PI, PI};

/// The PPF parameters p₀ > p∞ > 0 and λ > 0 (SPEC §3.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ppf {
    pub p0_m: f64,
    pub p_inf_m: f64,
    pub lambda_per_s: f64,
}

/// P, Ṗ, P̈ at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpfValue {
    pub p: f64,
    pub pdot: f64,
    pub pddot: f64,
}

impl Ppf {
    pub fn eval(&self, t_s: f64) -> PpfValue {
        let a = (self.p0_m - self.p_inf_m) * (-self.lambda_per_s * t_s).exp();
        PpfValue { p: a + self.p_inf_m, pdot: -self.lambda_per_s * a, pddot: self.lambda_per_s * self.lambda_per_s * a }
    }
}

/// ξ₁ = tan(π ρ / 2) with ρ = e₁/P ∈ (−1, 1).
#[inline]
pub fn etf_xi1(rho: f64) -> f64 {
    (PI * rho / 2.0).tan()
}

/// ρ = Ψ(ξ₁) = (2/π)·atan ξ₁, the inverse of [`etf_xi1`].
#[inline]
pub fn etf_rho(xi1: f64) -> f64 {
    FRAC_2_PI * xi1.atan()
}

/// χ = π(1 + ξ₁²)/(2P) = dξ₁/de₁ (SPEC §3.4).
#[inline]
pub fn chi(xi1: f64, p: f64) -> f64 {
    PI * (1.0 + xi1 * xi1) / (2.0 * p)
}

/// ξ₂ = χ(e₂ − Ṗρ) = dξ₁/dt, eq (17).
#[inline]
pub fn xi2(chi: f64, e2: f64, pdot: f64, rho: f64) -> f64 {
    chi * (e2 - pdot * rho)
}

/// Σ of eq (19): the part of ξ̈₁/χ that does not come from ë₁. Uses (2/π)·atan ξ₁ = ρ, which
/// is exact for the arctan ETF and saves an atan per channel and tick.
#[inline]
pub fn sigma_term(v: &PpfValue, rho: f64, xi1: f64, xi2: f64) -> f64 {
    let q = 1.0 + xi1 * xi1;
    v.pddot * rho + FRAC_2_PI * (2.0 * v.pdot * xi2 / q - 2.0 * v.p * xi1 * xi2 * xi2 / (q * q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ppf() -> Ppf {
        Ppf { p0_m: 0.5, p_inf_m: 0.01, lambda_per_s: 1.5 }
    }

    #[test]
    fn ppf_limits() {
        let f = ppf();
        assert!((f.eval(0.0).p - 0.5).abs() < 1e-15);
        assert!((f.eval(1e3).p - 0.01).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn ppf_derivatives_match_finite_differences(t in 0.0f64..10.0) {
            let f = ppf();
            let h = 1e-5;
            let fd1 = (f.eval(t + h).p - f.eval(t - h).p) / (2.0 * h);
            let fd2 = (f.eval(t + h).pdot - f.eval(t - h).pdot) / (2.0 * h);
            prop_assert!((fd1 - f.eval(t).pdot).abs() < 1e-8);
            prop_assert!((fd2 - f.eval(t).pddot).abs() < 1e-8);
        }

        #[test]
        fn etf_round_trip(frac in -0.999f64..0.999, t in 0.0f64..5.0) {
            let p = ppf().eval(t).p;
            let e1 = frac * p;
            let xi1 = etf_xi1(e1 / p);
            prop_assert!((p * etf_rho(xi1) - e1).abs() < 1e-12 * (1.0 + xi1.abs()));
        }

        /// ξ₂ (eq 17) is dξ₁/dt and Σ (eq 19) is what remains of ξ̈₁/χ after ë₁, both checked
        /// by differentiating ξ₁(t) = tan(π e₁(t)/2P(t)) numerically along a smooth error signal.
        #[test]
        fn xi2_and_sigma_match_finite_differences(
            a in -0.2f64..0.2, w in 0.5f64..3.0, ph in 0.0f64..6.0, t in 0.5f64..3.0,
        ) {
            let f = ppf();
            // e1(t) = a·P(t)·sin(w t + ph): |e1/P| < 0.2, well inside the funnel
            let e1 = |t: f64| a * f.eval(t).p * (w * t + ph).sin();
            let xi1_of = |t: f64| etf_xi1(e1(t) / f.eval(t).p);
            let h = 1e-4;
            let e2 = (e1(t + h) - e1(t - h)) / (2.0 * h);
            let e1dd = (e1(t + h) - 2.0 * e1(t) + e1(t - h)) / (h * h);
            let v = f.eval(t);
            let x1 = xi1_of(t);
            let rho = e1(t) / v.p;
            let c = chi(x1, v.p);
            let x2 = xi2(c, e2, v.pdot, rho);
            let x2_fd = (xi1_of(t + h) - xi1_of(t - h)) / (2.0 * h);
            prop_assert!((x2 - x2_fd).abs() < 1e-5 * (1.0 + x2.abs()), "xi2 {x2} fd {x2_fd}");
            let x1dd_fd = (xi1_of(t + h) - 2.0 * xi1_of(t) + xi1_of(t - h)) / (h * h);
            // Σ as printed in eq (19), with atan, against our ρ form
            let printed = FRAC_2_PI * (v.pddot * x1.atan() + 2.0 * v.pdot * x2 / (1.0 + x1 * x1) - 2.0 * v.p * x1 * x2 * x2 / (1.0 + x1 * x1).powi(2));
            prop_assert!((printed - sigma_term(&v, rho, x1, x2)).abs() < 1e-9 * (1.0 + printed.abs()));
            let x1dd = c * (e1dd - sigma_term(&v, rho, x1, x2));
            prop_assert!((x1dd - x1dd_fd).abs() < 1e-3 * (1.0 + x1dd.abs()), "xi1dd {x1dd} fd {x1dd_fd}");
        }

        /// χ is dξ₁/de₁.
        #[test]
        fn chi_is_derivative_of_etf(e1 in -0.4f64..0.4) {
            let p = 0.5;
            let h = 1e-7;
            let fd = (etf_xi1((e1 + h) / p) - etf_xi1((e1 - h) / p)) / (2.0 * h);
            let c = chi(etf_xi1(e1 / p), p);
            prop_assert!((fd - c).abs() < 1e-5 * c);
        }
    }
}
