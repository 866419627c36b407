//! The safe-stop's brake, pure: from the body's speeds (u, r), each side's wheel torque.
//!
//! The brake splits as the plant's own safe-stop does (`Plant::brake_step`): a common part
//! against u, sized for the config's `brake_decel_mps2` (m·a over the two sides), and a
//! differential part against r, sized for `contract::timing::BRAKE_ALPHA_RADPS2` (I_z·α as a
//! moment of the two sides' forces about the centre line, half track b apart). Each ramps down
//! over the last [`RAMP_MPS`] of its speed (at the wheel) so it never drives the robot back.
//! Each side's total is then clamped to `side_max_nm` (95 % of the run's `max_torque_nm`, which
//! the endpoint holds an applied torque to): a clamp keeps each side's sign, so the brake still
//! opposes the motion, only less.
//!
//! With the wheel speeds of this codebase's kinematics (left = u + b·r, right = u − b·r), a
//! moment M about the centre line is b·(F_left − F_right).

/// Below this speed at the wheel [m/s] the brake ramps down to zero.
pub const RAMP_MPS: f64 = 0.05;

/// The brake's sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Brake {
    /// m · brake_decel_mps2 [N]: the longitudinal force at full brake.
    pub force_n: f64,
    /// I_z · BRAKE_ALPHA_RADPS2 [N·m]: the yaw moment at full brake.
    pub moment_nm: f64,
    pub half_track_m: f64,
    pub wheel_radius_m: f64,
    /// Each side's total wheel torque at most [N·m].
    pub side_max_nm: f64,
}

impl Brake {
    /// Each side's wheel torque [left, right] [N·m] against (u [m/s], r [rad/s]).
    pub fn wheel_nm(&self, u_mps: f64, r_radps: f64) -> [f64; 2] {
        let ramp = |v: f64| if v.is_finite() { (v / RAMP_MPS).clamp(-1.0, 1.0) } else { 0.0 };
        let f_common = -self.force_n * ramp(u_mps);
        // the differential speed at the wheels is b·r
        let m_yaw = -self.moment_nm * ramp(r_radps * self.half_track_m);
        let f_diff = m_yaw / (2.0 * self.half_track_m);
        let side = |f: f64| (f * self.wheel_radius_m).clamp(-self.side_max_nm, self.side_max_nm);
        [side(0.5 * f_common + f_diff), side(0.5 * f_common - f_diff)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn u_shape() -> Brake {
        // the U-shape robot: m = 15 kg at 2 m/s², I_z = 0.8 kg·m² at 8 rad/s², b = 0.2 m, R = 0.08 m
        Brake { force_n: 30.0, moment_nm: 6.4, half_track_m: 0.2, wheel_radius_m: 0.08, side_max_nm: 950.0 }
    }

    /// Straight ahead at speed: the common part only, m·a·R/2 a side; spinning in place: the
    /// differential part only, I_z·α·R/(2b) a side, opposite.
    #[test]
    fn full_brake_is_the_decel_and_the_yaw_limit_by_hand() {
        let b = u_shape();
        assert_eq!(b.wheel_nm(0.5, 0.0), [-1.2, -1.2]);
        let [l, r] = b.wheel_nm(0.0, 2.0);
        assert!((l - -1.28).abs() < 1e-12 && (r - 1.28).abs() < 1e-12, "{l} {r}");
        assert_eq!(b.wheel_nm(0.0, 0.0), [0.0, 0.0]);
        assert_eq!(b.wheel_nm(f64::NAN, f64::INFINITY), [0.0, 0.0], "no brake on data it cannot trust");
    }

    proptest! {
        /// Whatever the speeds: each side within its limit; the brake opposes u and r (it never
        /// pushes the robot on); the yaw deceleration it asks is at most BRAKE_ALPHA and the
        /// longitudinal at most brake_decel_mps2.
        #[test]
        fn the_brake_opposes_the_motion_within_the_limits(
            u in -3.0f64..3.0, r in -6.0f64..6.0, side_max in 0.1f64..5.0,
        ) {
            let b = Brake { side_max_nm: side_max, ..u_shape() };
            let [l, rt] = b.wheel_nm(u, r);
            prop_assert!(l.abs() <= side_max + 1e-12 && rt.abs() <= side_max + 1e-12);
            prop_assert!((l + rt) * u <= 1e-12, "pushes u on: {l} {rt} at u = {u}");
            prop_assert!((l - rt) * r <= 1e-12, "pushes r on: {l} {rt} at r = {r}");
            let force = (l + rt) / b.wheel_radius_m;
            let moment = b.half_track_m * (l - rt) / b.wheel_radius_m;
            prop_assert!(force.abs() <= b.force_n + 1e-9, "{force}");
            prop_assert!(moment.abs() <= b.moment_nm + 1e-9, "{moment}");
        }
    }
}
