//! Wheel slip, skid and external forces of SPEC §7, as analytic functions of time with the
//! derivatives the plant needs (slip acts only through u̇ˢ; skid through vˢ and v̇ˢ).

use crate::error::{Checker, ConfigError};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// offset + amplitude·sin(ω t + φ).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sinusoid {
    pub offset: f64,
    pub amplitude: f64,
    pub freq_radps: f64,
    pub phase_rad: f64,
}

impl Sinusoid {
    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        if self.amplitude == 0.0 {
            return self.offset;
        }
        self.offset + self.amplitude * (self.freq_radps * t + self.phase_rad).sin()
    }
    #[inline]
    pub fn derivative(&self, t: f64) -> f64 {
        if self.amplitude == 0.0 {
            return 0.0;
        }
        self.amplitude * self.freq_radps * (self.freq_radps * t + self.phase_rad).cos()
    }
    fn validate(&self, c: &Checker, key: &str) -> Result<(), ConfigError> {
        c.finite(&format!("{key}.offset"), self.offset)?;
        c.finite(&format!("{key}.amplitude"), self.amplitude)?;
        c.non_negative(&format!("{key}.freq_radps"), self.freq_radps)?;
        c.finite(&format!("{key}.phase_rad"), self.phase_rad)
    }
}

/// A pulse with raised-cosine edges: 0 before `t_on_s`, rising to `amplitude` over `ramp_s`,
/// holding, and falling back to 0 over `ramp_s` from `t_off_s`. C¹, with bounded second
/// derivative (SPEC §7, the skid of case 2).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RaisedCosinePulse {
    pub amplitude: f64,
    pub t_on_s: f64,
    pub t_off_s: f64,
    pub ramp_s: f64,
}

impl RaisedCosinePulse {
    /// (value, d/dt value).
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64) {
        let a = self.amplitude;
        if a == 0.0 || t <= self.t_on_s || t >= self.t_off_s + self.ramp_s {
            return (0.0, 0.0);
        }
        let w = PI / self.ramp_s;
        if t < self.t_on_s + self.ramp_s {
            let x = w * (t - self.t_on_s);
            (0.5 * a * (1.0 - x.cos()), 0.5 * a * w * x.sin())
        } else if t <= self.t_off_s {
            (a, 0.0)
        } else {
            let x = w * (t - self.t_off_s);
            (0.5 * a * (1.0 + x.cos()), -0.5 * a * w * x.sin())
        }
    }
    fn validate(&self, c: &Checker, key: &str) -> Result<(), ConfigError> {
        c.finite(&format!("{key}.amplitude"), self.amplitude)?;
        if self.amplitude == 0.0 {
            return Ok(());
        }
        c.finite(&format!("{key}.t_on_s"), self.t_on_s)?;
        c.positive(&format!("{key}.ramp_s"), self.ramp_s)?;
        c.rule(
            &format!("{key}.t_off_s"),
            self.t_off_s.is_finite() && self.t_off_s >= self.t_on_s + self.ramp_s,
            self.t_off_s,
            "t_off_s >= t_on_s + ramp_s (the rising ramp ends before the fall starts)",
        )
    }
}

/// Everything that disturbs the plant, as configured in a scenario's `[disturbance]` table.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// Longitudinal slip velocity of the left wheel u_lˢ [m/s].
    pub slip_left_mps: Sinusoid,
    /// Longitudinal slip velocity of the right wheel u_rˢ [m/s].
    pub slip_right_mps: Sinusoid,
    /// Lateral skid velocity of the axle midpoint vˢ [m/s].
    pub skid_mps: RaisedCosinePulse,
    /// External force along body x at the CoM, P_x [N].
    pub px_n: Sinusoid,
    /// External force along body y at the CoM, P_y [N].
    pub py_n: Sinusoid,
    /// External moment at the CoM, M_d [N·m] (positive in the negative-yaw sense, SPEC §0).
    pub md_nm: Sinusoid,
}

/// The disturbance terms the plant dynamics take at one instant (SPEC §1.2).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BodyInputs {
    /// Skid vˢ [m/s] and its derivative [m/s²].
    pub vs: f64,
    pub dvs: f64,
    /// Slip derivatives u̇_lˢ, u̇_rˢ [m/s²].
    pub dul_s: f64,
    pub dur_s: f64,
    pub px: f64,
    pub py: f64,
    pub md: f64,
}

impl BodyInputs {
    /// Adds another set of inputs (used when injections are layered on the scenario's).
    pub fn add(&mut self, o: &BodyInputs) {
        self.vs += o.vs;
        self.dvs += o.dvs;
        self.dul_s += o.dul_s;
        self.dur_s += o.dur_s;
        self.px += o.px;
        self.py += o.py;
        self.md += o.md;
    }
}

impl Disturbance {
    #[inline]
    pub fn inputs(&self, t: f64) -> BodyInputs {
        let (vs, dvs) = self.skid_mps.eval(t);
        BodyInputs {
            vs,
            dvs,
            dul_s: self.slip_left_mps.derivative(t),
            dur_s: self.slip_right_mps.derivative(t),
            px: self.px_n.value(t),
            py: self.py_n.value(t),
            md: self.md_nm.value(t),
        }
    }

    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "disturbance" };
        self.slip_left_mps.validate(&c, "slip_left_mps")?;
        self.slip_right_mps.validate(&c, "slip_right_mps")?;
        self.skid_mps.validate(&c, "skid_mps")?;
        self.px_n.validate(&c, "px_n")?;
        self.py_n.validate(&c, "py_n")?;
        self.md_nm.validate(&c, "md_nm")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn skid() -> RaisedCosinePulse {
        RaisedCosinePulse { amplitude: 0.1, t_on_s: 4.0, t_off_s: 4.0 + 2.0 * PI, ramp_s: 0.5 }
    }

    #[test]
    fn pulse_is_continuous_with_continuous_derivative_at_its_corners() {
        let p = skid();
        for &tc in &[p.t_on_s, p.t_on_s + p.ramp_s, p.t_off_s, p.t_off_s + p.ramp_s] {
            let (a, da) = p.eval(tc - 1e-9);
            let (b, db) = p.eval(tc + 1e-9);
            assert!((a - b).abs() < 1e-9, "value jump at {tc}");
            assert!((da - db).abs() < 1e-7, "derivative jump at {tc}");
        }
        assert_eq!(p.eval(7.0).0, 0.1);
    }

    proptest! {
        #[test]
        fn pulse_derivative_matches_finite_difference(t in 3.0f64..11.5) {
            let p = skid();
            let h = 1e-6;
            let fd = (p.eval(t + h).0 - p.eval(t - h).0) / (2.0 * h);
            prop_assert!((fd - p.eval(t).1).abs() < 1e-5);
        }

        #[test]
        fn sinusoid_derivative_matches_finite_difference(t in 0.0f64..20.0, w in 0.1f64..5.0, ph in -3.0f64..3.0) {
            let s = Sinusoid { offset: 1.0, amplitude: 0.3, freq_radps: w, phase_rad: ph };
            let h = 1e-6;
            let fd = (s.value(t + h) - s.value(t - h)) / (2.0 * h);
            prop_assert!((fd - s.derivative(t)).abs() < 1e-6);
        }
    }
}
