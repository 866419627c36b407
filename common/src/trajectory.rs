//! Reference trajectories of SPEC §7: a path of line and arc segments traversed with a
//! trapezoidal speed profile. Case 1 is one line; case 2 (the U) is line, half circle, line.
//! Position, velocity and acceleration are analytic: ẋ_d = T(s)ṡ, ẍ_d = κN(s)ṡ² + T(s)s̈.

use crate::error::{Checker, ConfigError};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// One piece of the path, continuing tangentially from the end of the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Segment {
    Line {
        length_m: f64,
    },
    /// A circular arc; positive angle turns counter-clockwise.
    Arc {
        radius_m: f64,
        angle_deg: f64,
    },
}

/// The `[trajectory]` table of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Start point of the path [m].
    pub start_m: [f64; 2],
    /// Direction of the first segment [rad] (0 = +X).
    pub heading_rad: f64,
    /// Time the robot's reference leaves the start point [s].
    #[serde(default)]
    pub t_start_s: f64,
    /// Cruise speed [m/s].
    pub speed_mps: f64,
    /// Acceleration and deceleration magnitude of the trapezoid [m/s²].
    pub accel_mps2: f64,
    #[serde(rename = "segment")]
    pub segments: Vec<Segment>,
}

/// Reference at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reference {
    pub pos: Vector2<f64>,
    pub vel: Vector2<f64>,
    pub acc: Vector2<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    s0: f64,
    len: f64,
    p0: Vector2<f64>,
    h0: f64,
    /// Signed curvature (0 for a line).
    kappa: f64,
}

/// A ready-to-evaluate trajectory. Evaluation allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pieces: Vec<Piece>,
    total_m: f64,
    t0: f64,
    v: f64,
    a: f64,
    /// Time spent accelerating (= decelerating) and cruising.
    t_acc: f64,
    t_cruise: f64,
}

impl TrajectoryConfig {
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let c = Checker { file, prefix: "trajectory" };
        c.finite("start_m[0]", self.start_m[0])?;
        c.finite("start_m[1]", self.start_m[1])?;
        c.finite("heading_rad", self.heading_rad)?;
        c.non_negative("t_start_s", self.t_start_s)?;
        c.positive("speed_mps", self.speed_mps)?;
        c.positive("accel_mps2", self.accel_mps2)?;
        c.rule("segment", !self.segments.is_empty(), 0, "at least one [[trajectory.segment]]")?;
        for (i, s) in self.segments.iter().enumerate() {
            match *s {
                Segment::Line { length_m } => c.positive(&format!("segment[{i}].length_m"), length_m)?,
                Segment::Arc { radius_m, angle_deg } => {
                    c.positive(&format!("segment[{i}].radius_m"), radius_m)?;
                    c.rule(
                        &format!("segment[{i}].angle_deg"),
                        angle_deg.is_finite() && angle_deg != 0.0,
                        angle_deg,
                        "a finite, non-zero angle (positive turns counter-clockwise)",
                    )?;
                }
            }
        }
        Ok(())
    }

    pub fn build(&self) -> Trajectory {
        let mut pieces = Vec::with_capacity(self.segments.len());
        let mut p = Vector2::new(self.start_m[0], self.start_m[1]);
        let mut h = self.heading_rad;
        let mut s0 = 0.0;
        for seg in &self.segments {
            let (len, kappa) = match *seg {
                Segment::Line { length_m } => (length_m, 0.0),
                Segment::Arc { radius_m, angle_deg } => {
                    let ang = angle_deg.to_radians();
                    (radius_m * ang.abs(), ang.signum() / radius_m)
                }
            };
            let piece = Piece { s0, len, p0: p, h0: h, kappa };
            let (end, _, _) = piece.geometry(len);
            p = end;
            h += kappa * len;
            s0 += len;
            pieces.push(piece);
        }
        // Trapezoid, or triangle when the path is too short to reach cruise speed.
        let v = self.speed_mps.min((self.accel_mps2 * s0).sqrt());
        let t_acc = v / self.accel_mps2;
        let t_cruise = (s0 - v * t_acc) / v;
        Trajectory { pieces, total_m: s0, t0: self.t_start_s, v, a: self.accel_mps2, t_acc, t_cruise }
    }
}

impl Piece {
    /// (position, unit tangent, unit normal) at arc length `sl` into this piece.
    #[inline]
    fn geometry(&self, sl: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let h = self.h0 + self.kappa * sl;
        let (sh, ch) = h.sin_cos();
        let pos = if self.kappa == 0.0 {
            self.p0 + Vector2::new(ch, sh) * sl
        } else {
            let (s0, c0) = self.h0.sin_cos();
            self.p0 + Vector2::new(sh - s0, c0 - ch) / self.kappa
        };
        (pos, Vector2::new(ch, sh), Vector2::new(-sh, ch))
    }
}

impl Trajectory {
    /// Total path length [m].
    pub fn length_m(&self) -> f64 {
        self.total_m
    }

    /// Time at which the reference comes to rest [s].
    pub fn t_end_s(&self) -> f64 {
        self.t0 + 2.0 * self.t_acc + self.t_cruise
    }

    /// Arc length s(t), speed ṡ and its rate s̈ of the trapezoidal profile.
    #[inline]
    pub fn profile(&self, t: f64) -> (f64, f64, f64) {
        let tau = t - self.t0;
        let t1 = self.t_acc;
        let t2 = t1 + self.t_cruise;
        let t3 = t2 + self.t_acc;
        if tau <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if tau < t1 {
            (0.5 * self.a * tau * tau, self.a * tau, self.a)
        } else if tau < t2 {
            (0.5 * self.a * t1 * t1 + self.v * (tau - t1), self.v, 0.0)
        } else if tau < t3 {
            let dt = t3 - tau;
            (self.total_m - 0.5 * self.a * dt * dt, self.a * dt, -self.a)
        } else {
            (self.total_m, 0.0, 0.0)
        }
    }

    #[inline]
    pub fn eval(&self, t: f64) -> Reference {
        let (s, sd, sdd) = self.profile(t);
        let s = s.clamp(0.0, self.total_m);
        let mut piece = &self.pieces[0];
        for p in &self.pieces {
            if s >= p.s0 {
                piece = p;
            }
        }
        let (pos, tan, nor) = piece.geometry(s - piece.s0);
        Reference { pos, vel: tan * sd, acc: nor * (piece.kappa * sd * sd) + tan * sdd }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    pub(crate) fn u_shape() -> TrajectoryConfig {
        TrajectoryConfig {
            start_m: [1.0, 1.0],
            heading_rad: 0.0,
            t_start_s: 0.0,
            speed_mps: 0.5,
            accel_mps2: 0.5,
            segments: vec![
                Segment::Line { length_m: 1.75 },
                Segment::Arc { radius_m: 1.0, angle_deg: 180.0 },
                Segment::Line { length_m: 1.25 },
            ],
        }
    }

    /// The U of SPEC §7 case 2: s(4) = 1.75, the half circle centred at (2.75, 2) with
    /// φ = −π/2 + 0.5(t−4), then −X at Y = 3, at rest at t = 4 + 2π + 3 ≈ 13.28 s.
    #[test]
    fn u_shape_matches_spec_phases() {
        let tr = u_shape().build();
        assert!((tr.profile(4.0).0 - 1.75).abs() < 1e-12);
        for &t in &[4.5, 6.0, 8.0, 10.0] {
            let phi = -PI / 2.0 + 0.5 * (t - 4.0);
            let r = tr.eval(t);
            assert!((r.pos - Vector2::new(2.75 + phi.cos(), 2.0 + phi.sin())).norm() < 1e-12, "t {t}");
        }
        assert!((tr.t_end_s() - (7.0 + 2.0 * PI)).abs() < 1e-12);
        let end = tr.eval(14.0);
        assert!((end.pos - Vector2::new(1.5, 3.0)).norm() < 1e-12, "{}", end.pos);
        assert_eq!(end.vel, Vector2::zeros());
    }

    #[test]
    fn line_matches_spec_profile() {
        let cfg = TrajectoryConfig {
            start_m: [1.0, 1.0],
            heading_rad: PI / 4.0,
            t_start_s: 0.0,
            speed_mps: 0.5,
            accel_mps2: 0.5,
            segments: vec![Segment::Line { length_m: 4.0 }],
        };
        let tr = cfg.build();
        assert!((tr.t_end_s() - 9.0).abs() < 1e-12);
        assert!((tr.profile(1.0).0 - 0.25).abs() < 1e-12);
        assert!((tr.profile(8.0).0 - 3.75).abs() < 1e-12);
        let r = tr.eval(5.0);
        let s = 0.25 + 0.5 * 4.0;
        assert!((r.pos - Vector2::new(1.0 + s / 2f64.sqrt(), 1.0 + s / 2f64.sqrt())).norm() < 1e-12);
    }

    /// Continuity in position and velocity at every phase boundary (accel → cruise, each
    /// segment joint, cruise → decel, stop).
    #[test]
    fn continuous_position_and_velocity_at_boundaries() {
        let tr = u_shape().build();
        let joints = [1.0, 4.0, 4.0 + 2.0 * PI, 6.0 + 2.0 * PI, 7.0 + 2.0 * PI];
        for &tj in &joints {
            let a = tr.eval(tj - 1e-9);
            let b = tr.eval(tj + 1e-9);
            assert!((a.pos - b.pos).norm() < 1e-8, "position jump at {tj}");
            assert!((a.vel - b.vel).norm() < 1e-8, "velocity jump at {tj}");
        }
    }

    proptest! {
        /// Velocity and acceleration are the time derivatives of position and velocity.
        #[test]
        fn derivatives_match_finite_differences(t in 0.0f64..14.0) {
            let tr = u_shape().build();
            let h = 1e-6;
            let (a, b, c) = (tr.eval(t - h), tr.eval(t), tr.eval(t + h));
            let vfd = (c.pos - a.pos) / (2.0 * h);
            prop_assert!((vfd - b.vel).norm() < 1e-6);
            // acceleration jumps at the joints (known feed-forward); skip a small window there
            let joints = [1.0, 4.0, 4.0 + 2.0 * PI, 6.0 + 2.0 * PI, 7.0 + 2.0 * PI];
            if joints.iter().all(|j| (t - j).abs() > 1e-5) {
                let afd = (c.vel - a.vel) / (2.0 * h);
                prop_assert!((afd - b.acc).norm() < 1e-5, "t {} fd {:?} an {:?}", t, afd, b.acc);
            }
        }
    }
}
