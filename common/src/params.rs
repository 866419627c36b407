//! Robot parameters (SPEC Table 2) and the quantities derived from them (SPEC §0, §1.3).

use crate::error::{Checker, ConfigError};
use serde::{Deserialize, Serialize};

/// Physical parameters of the four-wheel WMR. Defaults are SPEC Table 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Body mass m [kg].
    pub m_kg: f64,
    /// Body yaw inertia about the CoM, I_z [kg·m²].
    pub iz_kgm2: f64,
    /// Wheel radius R [m].
    pub r_m: f64,
    /// Half track b: wheel centre to the centre line [m].
    pub b_m: f64,
    /// Axle centre line to the CoM, d [m] (CoM ahead of the axle).
    pub d_m: f64,
    /// Tracking point T ahead of the CoM, l [m].
    pub l_m: f64,
    /// Wheel inertia I_t [kg·m²].
    pub it_kgm2: f64,
    /// Motor rotor inertia I_m [kg·m²].
    pub im_kgm2: f64,
    /// Gear ratio n [-].
    pub n: f64,
    /// Per-wheel torque limit [N·m]; `None` (the default) means no saturation.
    pub torque_limit_nm: Option<f64>,
}

impl Default for RobotParams {
    fn default() -> Self {
        RobotParams {
            m_kg: 15.0,
            iz_kgm2: 0.8,
            r_m: 0.08,
            b_m: 0.2,
            d_m: 0.05,
            l_m: 0.15,
            it_kgm2: 0.01,
            im_kgm2: 5e-4,
            n: 10.0,
            torque_limit_nm: None,
        }
    }
}

/// Quantities of SPEC §0/§1.3 computed once from [`RobotParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derived {
    /// I_e = I_t + n² I_m.
    pub ie: f64,
    /// Ω_u = m R² + 2 I_e.
    pub omega_u: f64,
    /// Ω_r = 2 b² I_e + R² (I_z + m d²).
    pub omega_r: f64,
    /// L = d + l, axle midpoint A to tracking point T [m].
    pub l_at: f64,
    /// g_u = n R / Ω_u (τ_u → u̇ gain).
    pub g_u: f64,
    /// g_r = n R b (d+l) / Ω_r (τ_r → lateral acceleration of T).
    pub g_r: f64,
    /// Coefficient of r² in Υ₁: −(l m R² + 2 (d+l) I_e) / (n R).
    pub ups1: f64,
    /// Coefficient of u·r in Υ₂: (2 b² I_e + R² (I_z − m d l)) / (n b R (d+l)).
    pub ups2: f64,
}

impl RobotParams {
    pub fn derived(&self) -> Derived {
        let ie = self.it_kgm2 + self.n * self.n * self.im_kgm2;
        let r2 = self.r_m * self.r_m;
        let omega_u = self.m_kg * r2 + 2.0 * ie;
        let omega_r = 2.0 * self.b_m * self.b_m * ie + r2 * (self.iz_kgm2 + self.m_kg * self.d_m * self.d_m);
        let l_at = self.d_m + self.l_m;
        let nr = self.n * self.r_m;
        Derived {
            ie,
            omega_u,
            omega_r,
            l_at,
            g_u: nr / omega_u,
            g_r: nr * self.b_m * l_at / omega_r,
            ups1: -(self.l_m * self.m_kg * r2 + 2.0 * l_at * ie) / nr,
            ups2: (2.0 * self.b_m * self.b_m * ie + r2 * (self.iz_kgm2 - self.m_kg * self.d_m * self.l_m))
                / (nr * self.b_m * l_at),
        }
    }

    /// Range checks of SPEC §1.3/§8: masses, inertias and lengths positive, d + l ≠ 0.
    pub fn validate(&self, file: &str, prefix: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix };
        c.positive("m_kg", self.m_kg)?;
        c.positive("iz_kgm2", self.iz_kgm2)?;
        c.positive("r_m", self.r_m)?;
        c.positive("b_m", self.b_m)?;
        c.finite("d_m", self.d_m)?;
        c.finite("l_m", self.l_m)?;
        c.rule("l_m", (self.d_m + self.l_m).abs() > 1e-9, self.l_m, "d_m + l_m != 0 (otherwise M(θ) is singular)")?;
        c.non_negative("it_kgm2", self.it_kgm2)?;
        c.non_negative("im_kgm2", self.im_kgm2)?;
        c.positive("n", self.n)?;
        if let Some(t) = self.torque_limit_nm {
            c.positive("torque_limit_nm", t)?;
        }
        Ok(())
    }
}

/// Nominal parameters for the controller's model M₀, Υ₀ (SPEC §1.4): each key that is present
/// overrides the true robot value, so `[nominal]` with `m_kg = 18` is a +20 % mass mismatch.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalOverrides {
    pub m_kg: Option<f64>,
    pub iz_kgm2: Option<f64>,
    pub r_m: Option<f64>,
    pub b_m: Option<f64>,
    pub d_m: Option<f64>,
    pub l_m: Option<f64>,
    pub it_kgm2: Option<f64>,
    pub im_kgm2: Option<f64>,
    pub n: Option<f64>,
}

impl NominalOverrides {
    pub fn apply(&self, truth: &RobotParams) -> RobotParams {
        RobotParams {
            m_kg: self.m_kg.unwrap_or(truth.m_kg),
            iz_kgm2: self.iz_kgm2.unwrap_or(truth.iz_kgm2),
            r_m: self.r_m.unwrap_or(truth.r_m),
            b_m: self.b_m.unwrap_or(truth.b_m),
            d_m: self.d_m.unwrap_or(truth.d_m),
            l_m: self.l_m.unwrap_or(truth.l_m),
            it_kgm2: self.it_kgm2.unwrap_or(truth.it_kgm2),
            im_kgm2: self.im_kgm2.unwrap_or(truth.im_kgm2),
            n: self.n.unwrap_or(truth.n),
            torque_limit_nm: truth.torque_limit_nm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_values_match_spec_table_2() {
        // SPEC §8 lists I_e = 0.06, Ω_u = 0.216, Ω_r = 0.01016, g_u = 3.704, g_r = 3.150,
        // Υ coefficients −0.048 and 0.2875 (rounded as printed).
        let d = RobotParams::default().derived();
        assert!((d.ie - 0.06).abs() < 1e-12);
        assert!((d.omega_u - 0.216).abs() < 1e-12);
        assert!((d.omega_r - 0.01016).abs() < 1e-12);
        assert!((d.g_u - 3.704).abs() < 5e-4);
        assert!((d.g_r - 3.150).abs() < 5e-4);
        assert!((d.ups1 - -0.048).abs() < 1e-12);
        assert!((d.ups2 - 0.2875).abs() < 1e-12);
    }

    #[test]
    fn singular_geometry_is_rejected_with_key() {
        let p = RobotParams { d_m: 0.1, l_m: -0.1, ..Default::default() };
        let e = p.validate("x.toml", "robot").unwrap_err().to_string();
        assert!(e.contains("x.toml") && e.contains("robot.l_m"), "{e}");
    }
}
