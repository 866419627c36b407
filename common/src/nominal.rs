//! The nominal model of SPEC §1.4: M₀(θ), M₀⁻¹(θ) and Υ₀(x₂, θ), with the corrections of §1.3
//! (I_e → I_z in Υ₂). The controller sees only this model; the plant integrates the body-frame
//! equations of §1.2 with the true parameters.

use crate::params::{Derived, RobotParams};
use nalgebra::{Matrix2, Vector2};

/// The controller's model of the robot, built from nominal parameters (which may differ from
/// the plant's, SPEC §9 ±20 % mismatch).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NominalModel {
    pub d: Derived,
}

impl NominalModel {
    pub fn new(p: &RobotParams) -> Self {
        NominalModel { d: p.derived() }
    }

    /// M₀(θ) = R(θ)·diag(g_u, g_r).
    pub fn m(&self, theta: f64) -> Matrix2<f64> {
        let (s, c) = theta.sin_cos();
        Matrix2::new(self.d.g_u * c, -self.d.g_r * s, self.d.g_u * s, self.d.g_r * c)
    }

    /// M₀⁻¹(θ) = diag(1/g_u, 1/g_r)·R(θ)ᵀ, closed form (no LU on the hot path).
    pub fn m_inv(&self, theta: f64) -> Matrix2<f64> {
        let (s, c) = theta.sin_cos();
        Matrix2::new(c / self.d.g_u, s / self.d.g_u, -s / self.d.g_r, c / self.d.g_r)
    }

    /// The nominal body velocities (u₀, r₀) recovered from the T-point velocity (SPEC §1.1):
    /// u₀ = Ẋcosθ + Ẏsinθ, r₀ = (−Ẋsinθ + Ẏcosθ)/(d+l).
    pub fn body_velocities(&self, x2: &Vector2<f64>, theta: f64) -> (f64, f64) {
        let (s, c) = theta.sin_cos();
        let u0 = x2.x * c + x2.y * s;
        let r0 = (-x2.x * s + x2.y * c) / self.d.l_at;
        (u0, r0)
    }

    /// Υ₀(x₂, θ) of eq (8).
    pub fn upsilon0(&self, x2: &Vector2<f64>, theta: f64) -> Vector2<f64> {
        let (u0, r0) = self.body_velocities(x2, theta);
        Vector2::new(self.d.ups1 * r0 * r0, self.d.ups2 * u0 * r0)
    }

    /// τ = M₀⁻¹(θ)·a − Υ₀: the common outer structure of every controller (SPEC §5.1), from the
    /// virtual acceleration `a` of the tracking point. Returns [τ_u, τ_r].
    pub fn torque_from_accel(&self, a: &Vector2<f64>, x2: &Vector2<f64>, theta: f64) -> Vector2<f64> {
        self.m_inv(theta) * a - self.upsilon0(x2, theta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{body_derivative, BodyInputs};
    use proptest::prelude::*;

    proptest! {
        /// M₀·M₀⁻¹ = I for every heading.
        #[test]
        fn m_times_m_inv_is_identity(theta in -10.0f64..10.0) {
            let nm = NominalModel::new(&RobotParams::default());
            let i = nm.m(theta) * nm.m_inv(theta);
            prop_assert!((i - Matrix2::identity()).abs().max() < 1e-12);
            // and against nalgebra's own general inverse
            let inv = nm.m(theta).try_inverse().unwrap();
            prop_assert!((inv - nm.m_inv(theta)).abs().max() < 1e-12);
        }

        /// Without slip, skid and disturbances, Ẍ of T computed from the body-frame plant
        /// (SPEC §1.1–1.2, differentiated numerically along the flow) equals M(τ + Υ): the
        /// state-space form (7) with Ξ = 0 is the body-frame plant mapped to the global frame.
        #[test]
        fn state_space_form_matches_body_plant_without_disturbance(
            theta in -3.2f64..3.2, u in -2.0f64..2.0, r in -3.0f64..3.0,
            tu in -5.0f64..5.0, tr in -5.0f64..5.0,
        ) {
            let p = RobotParams::default();
            let nm = NominalModel::new(&p);
            let inputs = BodyInputs::default();
            let tau = Vector2::new(tu, tr);
            let acc_fd = t_point_accel_fd(&p, [0.0, 0.0, theta, u, r], tau, &inputs);
            let x2 = t_point_vel(&p, theta, u, r, 0.0);
            let acc_ss = nm.m(theta) * (tau + nm.upsilon0(&x2, theta));
            prop_assert!((acc_fd - acc_ss).abs().max() < 1e-6, "fd {acc_fd} ss {acc_ss}");
        }

        /// With skid, slip derivatives and external forces, the derived Υ and Ξ of SPEC §1.3
        /// reproduce the body-frame plant's T-point acceleration (Υ uses the true r, Ξ the δ terms).
        #[test]
        fn xi_term_matches_body_plant_with_disturbance(
            theta in -3.2f64..3.2, u in -2.0f64..2.0, r in -3.0f64..3.0,
            tu in -5.0f64..5.0, tr in -5.0f64..5.0,
            vs in -0.2f64..0.2, dvs in -0.5f64..0.5, dul in -0.3f64..0.3, dur in -0.3f64..0.3,
            px in -20.0f64..20.0, py in -20.0f64..20.0, md in -2.0f64..2.0,
        ) {
            let p = RobotParams::default();
            let d = p.derived();
            let inputs = BodyInputs { vs, dvs, dul_s: dul, dur_s: dur, px, py, md };
            let tau = Vector2::new(tu, tr);
            let acc_fd = t_point_accel_fd(&p, [0.0, 0.0, theta, u, r], tau, &inputs);
            // Υ with the true (u, r), Ξ from SPEC §1.3 (derived form, not the printed one)
            let ups = Vector2::new(d.ups1 * r * r, d.ups2 * u * r);
            let nr = p.n * p.r_m;
            let delta_u = (p.r_m.powi(2) * px + p.m_kg * p.r_m.powi(2) * r * vs - d.ie * (dul + dur)) / d.omega_u;
            let delta_r = (p.d_m * p.r_m.powi(2) * py - md * p.r_m.powi(2) - p.m_kg * p.d_m * p.r_m.powi(2) * dvs
                - p.b_m * d.ie * (dul - dur)) / d.omega_r;
            let xi = Vector2::new(
                d.omega_u / nr * (delta_u - vs * r),
                d.omega_r / (nr * p.b_m * d.l_at) * (d.l_at * delta_r + dvs),
            );
            let nm = NominalModel::new(&p);
            let acc_ss = nm.m(theta) * (tau + ups + xi);
            prop_assert!((acc_fd - acc_ss).abs().max() < 1e-6, "fd {acc_fd} ss {acc_ss}");
        }

        /// Upsilon0 evaluated on the measured T velocity (which includes skid) uses r₀ = r + vˢ/(d+l)
        /// and u₀ = u (SPEC §1.1).
        #[test]
        fn body_velocities_invert_kinematics(theta in -3.2f64..3.2, u in -2.0f64..2.0, r in -3.0f64..3.0, vs in -0.2f64..0.2) {
            let p = RobotParams::default();
            let nm = NominalModel::new(&p);
            let x2 = t_point_vel(&p, theta, u, r, vs);
            let (u0, r0) = nm.body_velocities(&x2, theta);
            prop_assert!((u0 - u).abs() < 1e-12);
            prop_assert!((r0 - (r + vs / (p.d_m + p.l_m))).abs() < 1e-12);
        }
    }

    /// T-point velocity from the kinematics (3)–(4), written independently of the plant code.
    fn t_point_vel(p: &RobotParams, theta: f64, u: f64, r: f64, vs: f64) -> Vector2<f64> {
        let l = p.d_m + p.l_m;
        Vector2::new(
            u * theta.cos() - l * r * theta.sin() - vs * theta.sin(),
            u * theta.sin() + l * r * theta.cos() + vs * theta.cos(),
        )
    }

    /// d/dt of the T-point velocity along the body-frame flow, by central differences in time of
    /// the kinematic map applied to (θ, u, r) advanced with the body dynamics; vˢ advanced by dvs.
    fn t_point_accel_fd(p: &RobotParams, z: [f64; 5], tau: Vector2<f64>, inp: &BodyInputs) -> Vector2<f64> {
        let dz = body_derivative(p, &p.derived(), &z.into(), tau, inp);
        let h = 1e-6;
        let at = |s: f64| {
            let th = z[2] + s * dz[2];
            let u = z[3] + s * dz[3];
            let r = z[4] + s * dz[4];
            t_point_vel(p, th, u, r, inp.vs + s * inp.dvs)
        };
        (at(h) - at(-h)) / (2.0 * h)
    }
}
