//! Wheel odometry of the tracking point T from the drives' encoder estimates, with SPEC's
//! kinematics: the left wheels run at u_l = u + b·r, the right ones at u_r = u − b·r (left wheel
//! at body y = −b), so u = (u_l + u_r)/2 and r = (u_l − u_r)/(2b); T sits L = d + l ahead of the
//! axle midpoint A. Encoders see wheel rotation only: **skid (lateral slip) and longitudinal slip
//! are invisible to odometry**, so the state a bridge publishes drifts from the truth by exactly
//! what slip and skid displace the robot.

/// Robot geometry and drive ratio.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub wheel_radius_m: f64,
    /// Half track b [m].
    pub half_track_m: f64,
    /// L = d + l: T ahead of the axle midpoint [m].
    pub t_ahead_m: f64,
    pub gear_ratio: f64,
}

impl Geometry {
    /// Wheel speed [m/s] of a motor velocity [rev/s] (direction applied).
    #[inline]
    pub fn wheel_mps(&self, motor_revps: f64, direction: f64) -> f64 {
        motor_revps / self.gear_ratio * direction * std::f64::consts::TAU * self.wheel_radius_m
    }
}

/// Pose and velocity of T.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
    pub xdot_mps: f64,
    pub ydot_mps: f64,
    pub u_mps: f64,
    pub r_radps: f64,
}

/// Dead reckoning of the axle midpoint from per-side wheel travel.
#[derive(Debug, Clone, Copy)]
pub struct Odometry {
    pub geo: Geometry,
    ax_m: f64,
    ay_m: f64,
    theta_rad: f64,
}

impl Odometry {
    /// Starts at the pose of T (X, Y, θ).
    pub fn new(geo: Geometry, t_pose: [f64; 3]) -> Self {
        let [x, y, th] = t_pose;
        Odometry { geo, ax_m: x - geo.t_ahead_m * th.cos(), ay_m: y - geo.t_ahead_m * th.sin(), theta_rad: th }
    }

    /// Advances by the wheel travel of each side since the last update [m] and returns the pose
    /// of T with the velocity from the current wheel speeds [m/s].
    pub fn update(&mut self, ds_left_m: f64, ds_right_m: f64, v_left_mps: f64, v_right_mps: f64) -> Pose {
        let b2 = 2.0 * self.geo.half_track_m;
        let dth = (ds_left_m - ds_right_m) / b2;
        let mid = self.theta_rad + 0.5 * dth;
        let ds = 0.5 * (ds_left_m + ds_right_m);
        self.ax_m += ds * mid.cos();
        self.ay_m += ds * mid.sin();
        self.theta_rad += dth;
        let (s, c) = self.theta_rad.sin_cos();
        let u = 0.5 * (v_left_mps + v_right_mps);
        let r = (v_left_mps - v_right_mps) / b2;
        let l = self.geo.t_ahead_m;
        Pose {
            x_m: self.ax_m + l * c,
            y_m: self.ay_m + l * s,
            theta_rad: self.theta_rad,
            xdot_mps: u * c - l * r * s,
            ydot_mps: u * s + l * r * c,
            u_mps: u,
            r_radps: r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GEO: Geometry = Geometry { wheel_radius_m: 0.08, half_track_m: 0.2, t_ahead_m: 0.2, gear_ratio: 10.0 };

    #[test]
    fn straight_travel_moves_t_along_the_heading() {
        let mut o = Odometry::new(GEO, [1.0, 2.0, std::f64::consts::FRAC_PI_2]);
        let p = o.update(0.5, 0.5, 1.0, 1.0);
        assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 2.5).abs() < 1e-12);
        assert!(p.xdot_mps.abs() < 1e-12 && (p.ydot_mps - 1.0).abs() < 1e-12);
    }

    #[test]
    fn turning_on_the_spot_swings_t_around_the_axle_midpoint() {
        // left forward, right back: r = (u_l − u_r)/(2b) > 0, a quarter turn
        let arc = std::f64::consts::FRAC_PI_2 * GEO.half_track_m;
        let mut o = Odometry::new(GEO, [0.2, 0.0, 0.0]);
        let mut p = Pose::default();
        for _ in 0..1000 {
            p = o.update(arc / 1000.0, -arc / 1000.0, 0.0, 0.0);
        }
        assert!((p.theta_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(p.x_m.abs() < 1e-9 && (p.y_m - 0.2).abs() < 1e-9, "{p:?}");
    }

    #[test]
    fn a_circle_closes_and_velocity_matches_the_kinematics() {
        // u = 0.5 m/s, r = 0.5 rad/s for 4π s: one full circle, back at the start
        let (u, r) = (0.5, 0.5);
        let (vl, vr) = (u + GEO.half_track_m * r, u - GEO.half_track_m * r);
        let n = 100_000usize;
        let h = 4.0 * std::f64::consts::PI / n as f64;
        let mut o = Odometry::new(GEO, [0.0, 0.0, 0.0]);
        let mut p = Pose::default();
        for _ in 0..n {
            p = o.update(vl * h, vr * h, vl, vr);
        }
        assert!(p.x_m.abs() < 1e-6 && p.y_m.abs() < 1e-6, "{p:?}");
        assert!((p.u_mps - u).abs() < 1e-12 && (p.r_radps - r).abs() < 1e-12);
        // Ẋ_T = u cosθ − L r sinθ at θ = 2π
        assert!((p.xdot_mps - u).abs() < 1e-6 && (p.ydot_mps - GEO.t_ahead_m * r).abs() < 1e-6);
    }

    #[test]
    fn wheel_speed_from_motor_speed() {
        // 10 motor rev/s at gear 10: one wheel rev/s = 2π·0.08 m/s
        assert!((GEO.wheel_mps(10.0, 1.0) - std::f64::consts::TAU * 0.08).abs() < 1e-12);
        assert!((GEO.wheel_mps(10.0, -1.0) + std::f64::consts::TAU * 0.08).abs() < 1e-12);
    }
}
