//! The simulation plant of SPEC §1.1–1.2: kinematics of the tracking point T plus the body
//! dynamics with wheel slip (through its derivative), skid and external forces, integrated by
//! RK4 with the torque held over the step (zero-order hold).
//!
//! State z = [X, Y, θ, u, r]: (X, Y) is the position of T, u the longitudinal velocity and r the
//! yaw rate. The torque input is the pair of wheel torques [τ_L, τ_R] — what a real drive takes —
//! converted here to τ_u = τ_L + τ_R, τ_r = τ_L − τ_R (SPEC §0).

pub use crate::disturbance::BodyInputs;
use crate::params::{Derived, RobotParams};
use nalgebra::{SVector, Vector2};

/// What the controller sees at one sample (SPEC §10.5); `control` re-exports it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measurement {
    /// Position of T [m].
    pub pos: Vector2<f64>,
    /// Velocity of T including skid [m/s].
    pub vel: Vector2<f64>,
    /// Heading θ [rad].
    pub theta: f64,
}

/// z = [X, Y, θ, u, r].
pub type State5 = SVector<f64, 5>;

/// Something that gives the disturbance inputs at a time: the scenario's [`Disturbance`],
/// or that plus injected disturbances (supervisor). Generic, so the RK4 loop is monomorphised.
///
/// [`Disturbance`]: crate::disturbance::Disturbance
pub trait DisturbanceSource {
    fn inputs(&self, t_s: f64) -> BodyInputs;
    /// Skid vˢ(t) alone: all the measurement needs.
    fn skid_mps(&self, t_s: f64) -> f64 {
        self.inputs(t_s).vs
    }
}

impl DisturbanceSource for crate::disturbance::Disturbance {
    #[inline]
    fn inputs(&self, t_s: f64) -> BodyInputs {
        crate::disturbance::Disturbance::inputs(self, t_s)
    }
    #[inline]
    fn skid_mps(&self, t_s: f64) -> f64 {
        self.skid_mps.eval(t_s).0
    }
}

/// ż of SPEC §1.1–1.2 for body torques τ = [τ_u, τ_r].
#[inline]
pub fn body_derivative(p: &RobotParams, d: &Derived, z: &State5, tau: Vector2<f64>, inp: &BodyInputs) -> State5 {
    body_derivative_sc(p, d, z, z[2].sin_cos(), tau, inp)
}

/// [`body_derivative`] with (sin θ, cos θ) of z given.
#[inline]
fn body_derivative_sc(
    p: &RobotParams,
    d: &Derived,
    z: &State5,
    (s, c): (f64, f64),
    tau: Vector2<f64>,
    inp: &BodyInputs,
) -> State5 {
    let (u, r) = (z[3], z[4]);
    let r2 = p.r_m * p.r_m;
    let delta_u = (r2 * inp.px + p.m_kg * r2 * r * inp.vs - d.ie * (inp.dul_s + inp.dur_s)) / d.omega_u;
    let delta_r =
        (p.d_m * r2 * inp.py - inp.md * r2 - p.m_kg * p.d_m * r2 * inp.dvs - p.b_m * d.ie * (inp.dul_s - inp.dur_s))
            / d.omega_r;
    State5::new(
        u * c - d.l_at * r * s - inp.vs * s,
        u * s + d.l_at * r * c + inp.vs * c,
        r,
        d.g_u * tau.x + p.m_kg * r2 * p.d_m / d.omega_u * r * r + delta_u,
        p.n * p.r_m * p.b_m / d.omega_r * tau.y - p.m_kg * p.d_m * r2 / d.omega_r * u * r + delta_r,
    )
}

/// Wheel torques [τ_L, τ_R] → body torques [τ_u, τ_r] = [τ_L + τ_R, τ_L − τ_R].
#[inline]
pub fn wheel_to_body(wheel: [f64; 2]) -> Vector2<f64> {
    Vector2::new(wheel[0] + wheel[1], wheel[0] - wheel[1])
}

/// Body torques [τ_u, τ_r] → wheel torques [τ_L, τ_R] = [(τ_u + τ_r)/2, (τ_u − τ_r)/2].
#[inline]
pub fn body_to_wheel(tau: Vector2<f64>) -> [f64; 2] {
    [0.5 * (tau.x + tau.y), 0.5 * (tau.x - tau.y)]
}

/// What one plant step did with its torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// The wheel torques actually integrated (after saturation).
    pub applied_wheel_nm: [f64; 2],
    /// True when the per-wheel torque limit clipped either wheel.
    pub saturated: bool,
}

/// The true robot. Owns its state; the caller owns time.
#[derive(Debug, Clone)]
pub struct Plant {
    pub params: RobotParams,
    derived: Derived,
    z: State5,
    substeps: u32,
    /// (θ bits, sin θ, cos θ) of the last measurement: the step's first RK4 stage is at the
    /// same θ, so it reuses them (the same call on the same float: bit-identical).
    trig: std::cell::Cell<(u64, f64, f64)>,
}

impl Plant {
    /// A plant at rest at pose [X, Y, θ] of T, integrating each step in `substeps` RK4 sub-steps.
    pub fn new(params: RobotParams, pose: [f64; 3], substeps: u32) -> Self {
        Plant {
            params,
            derived: params.derived(),
            z: State5::new(pose[0], pose[1], pose[2], 0.0, 0.0),
            substeps: substeps.max(1),
            trig: std::cell::Cell::new((f64::NAN.to_bits(), f64::NAN, f64::NAN)),
        }
    }

    pub fn state(&self) -> State5 {
        self.z
    }

    pub fn set_state(&mut self, z: State5) {
        self.z = z;
    }

    /// Changes the true parameters mid-run (e.g. a payload dropped on the robot).
    pub fn set_params(&mut self, params: RobotParams) {
        self.params = params;
        self.derived = params.derived();
    }

    /// What the controller measures at time t (SPEC §10.5): T's position, T's velocity including
    /// skid, and θ.
    pub fn measure(&self, skid_now_mps: f64) -> Measurement {
        let z = &self.z;
        let (s, c) = self.sin_cos(z[2]);
        let (u, r) = (z[3], z[4]);
        Measurement {
            pos: Vector2::new(z[0], z[1]),
            vel: Vector2::new(
                u * c - self.derived.l_at * r * s - skid_now_mps * s,
                u * s + self.derived.l_at * r * c + skid_now_mps * c,
            ),
            theta: z[2],
        }
    }

    #[inline]
    fn sin_cos(&self, theta: f64) -> (f64, f64) {
        let (bits, s, c) = self.trig.get();
        if bits == theta.to_bits() {
            return (s, c);
        }
        let (s, c) = theta.sin_cos();
        self.trig.set((theta.to_bits(), s, c));
        (s, c)
    }

    /// Saturates the wheel torques at the robot's per-wheel limit, if it has one.
    #[inline]
    pub fn saturate(&self, wheel: [f64; 2]) -> ([f64; 2], bool) {
        match self.params.torque_limit_nm {
            Some(lim) => {
                let l = wheel[0].clamp(-lim, lim);
                let r = wheel[1].clamp(-lim, lim);
                ([l, r], l != wheel[0] || r != wheel[1])
            }
            None => (wheel, false),
        }
    }

    /// Integrates [t0, t0 + h] with the wheel torques held (RK4, `substeps` sub-steps).
    pub fn step<D: DisturbanceSource>(&mut self, t0_s: f64, h_s: f64, wheel_nm: [f64; 2], dist: &D) -> StepInfo {
        let (applied, saturated) = self.saturate(wheel_nm);
        let tau = wheel_to_body(applied);
        let hs = h_s / f64::from(self.substeps);
        let (p, d) = (&self.params, &self.derived);
        let mut z = self.z;
        let mut inp_a = dist.inputs(t0_s);
        for i in 0..self.substeps {
            let t = t0_s + f64::from(i) * hs;
            let inp_m = dist.inputs(t + 0.5 * hs);
            let inp_b = dist.inputs(t + hs);
            let k1 = body_derivative_sc(p, d, &z, self.sin_cos(z[2]), tau, &inp_a);
            let k2 = body_derivative(p, d, &(z + k1 * (0.5 * hs)), tau, &inp_m);
            let k3 = body_derivative(p, d, &(z + k2 * (0.5 * hs)), tau, &inp_m);
            let k4 = body_derivative(p, d, &(z + k3 * hs), tau, &inp_b);
            z += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
            inp_a = inp_b;
        }
        self.z = z;
        StepInfo { applied_wheel_nm: applied, saturated }
    }
}

impl Plant {
    /// One step of safe-stop: zero drive torque, brake engaged. The brake decelerates u and r at
    /// no more than `decel_mps2` and `alpha_radps2` down to exactly zero and then holds the robot
    /// (wheels locked: slip, skid and external forces no longer move it). The kinematics of §1.1
    /// integrate the mean velocity over the step. Returns true once the robot is at rest.
    pub fn brake_step(&mut self, h_s: f64, decel_mps2: f64, alpha_radps2: f64) -> bool {
        let toward_zero = |v: f64, dv: f64| if v.abs() <= dv { 0.0 } else { v - dv * v.signum() };
        let z = self.z;
        let (u0, r0) = (z[3], z[4]);
        let u1 = toward_zero(u0, decel_mps2 * h_s);
        let r1 = toward_zero(r0, alpha_radps2 * h_s);
        let (um, rm) = (0.5 * (u0 + u1), 0.5 * (r0 + r1));
        let th_m = z[2] + 0.5 * rm * h_s;
        let (s, c) = th_m.sin_cos();
        let l = self.derived.l_at;
        self.z = State5::new(
            z[0] + h_s * (um * c - l * rm * s),
            z[1] + h_s * (um * s + l * rm * c),
            z[2] + h_s * rm,
            u1,
            r1,
        );
        u1 == 0.0 && r1 == 0.0
    }
}

/// Time of tick k: t_k = k·h. Every process computes it this one way, so the in-process
/// simulator and the three-process rig see bit-identical times.
#[inline]
pub fn tick_time(k: u64, h_s: f64) -> f64 {
    k as f64 * h_s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disturbance::Disturbance;
    use proptest::prelude::*;

    fn run(h: f64, t_end: f64, dist: &Disturbance) -> State5 {
        let mut p = Plant::new(RobotParams::default(), [1.0, 1.0, 0.3], 1);
        let n = (t_end / h).round() as u64;
        for k in 0..n {
            let t = tick_time(k, h);
            p.step(t, h, [0.3, 0.2], dist);
        }
        p.state()
    }

    fn smooth_dist() -> Disturbance {
        let mut d = Disturbance::default();
        d.slip_left_mps.amplitude = 0.1;
        d.slip_left_mps.freq_radps = 2.0;
        d.px_n.offset = 10.0;
        d.px_n.amplitude = 5.0;
        d.px_n.freq_radps = 1.0;
        d.md_nm.amplitude = 1.0;
        d.md_nm.freq_radps = 1.0;
        d
    }

    /// RK4 is fourth order: halving the step shrinks the global error ~16×. The torque is held
    /// constant (a varying torque under zero-order hold would add a first-order error).
    #[test]
    fn rk4_error_shrinks_sixteen_fold_when_step_halves() {
        let d = smooth_dist();
        let t_end = 1.0;
        let reference = run(0.000_25, t_end, &d);
        let e1 = (run(0.02, t_end, &d) - reference).norm();
        let e2 = (run(0.01, t_end, &d) - reference).norm();
        let ratio = e1 / e2;
        assert!((12.0..20.0).contains(&ratio), "ratio {ratio} (e1 {e1}, e2 {e2})");
    }

    /// With no torque, no force and r = 0, the robot rolls straight at constant speed along θ.
    #[test]
    fn force_free_straight_motion_keeps_speed() {
        let mut p = Plant::new(RobotParams::default(), [0.0, 0.0, 0.7], 1);
        p.set_state(State5::new(0.0, 0.0, 0.7, 0.4, 0.0));
        let d = Disturbance::default();
        for k in 0..1000 {
            p.step(tick_time(k, 1e-3), 1e-3, [0.0, 0.0], &d);
        }
        let z = p.state();
        assert!((z[3] - 0.4).abs() < 1e-14);
        assert!((z[0] - 0.4 * 0.7f64.cos()).abs() < 1e-12);
        assert!((z[1] - 0.4 * 0.7f64.sin()).abs() < 1e-12);
    }

    proptest! {
        /// Kinetic energy T = ½ Ω_u/R² u² + ½ Ω_r/R² r² (body plus wheel rotation, SPEC §1.2
        /// with the Ω definitions) changes only through the torques' power:
        /// dT/dt = n(τ_u u + b τ_r r)/R; the m·d coupling terms cancel. Random states.
        #[test]
        fn energy_rate_equals_torque_power(u in -2.0f64..2.0, r in -3.0f64..3.0, tu in -3.0f64..3.0, tr in -3.0f64..3.0) {
            let p = RobotParams::default();
            let d = p.derived();
            let z = State5::new(0.0, 0.0, 0.0, u, r);
            let dz = body_derivative(&p, &d, &z, Vector2::new(tu, tr), &BodyInputs::default());
            let r2 = p.r_m * p.r_m;
            let de = d.omega_u / r2 * u * dz[3] + d.omega_r / r2 * r * dz[4];
            let power = p.n / p.r_m * (tu * u + p.b_m * tr * r);
            prop_assert!((de - power).abs() < 1e-9 * (1.0 + power.abs()), "dE {de} power {power}");
        }

        #[test]
        fn wheel_body_round_trip(tu in -10.0f64..10.0, tr in -10.0f64..10.0) {
            let b = wheel_to_body(body_to_wheel(Vector2::new(tu, tr)));
            prop_assert!((b.x - tu).abs() < 1e-12 && (b.y - tr).abs() < 1e-12);
        }
    }

    /// Braking brings the robot to rest within |u|/a + a step, speed never growing, and holds it.
    #[test]
    fn brake_comes_to_rest_and_holds() {
        let mut p = Plant::new(RobotParams::default(), [0.0; 3], 1);
        p.set_state(State5::new(0.0, 0.0, 0.3, 0.5, -0.8));
        let (a, alpha) = (2.0, 8.0);
        let mut prev = (0.5f64, 0.8f64);
        let mut rest_at = None;
        for k in 0..1000 {
            let at_rest = p.brake_step(1e-3, a, alpha);
            let z = p.state();
            assert!(z[3].abs() <= prev.0 && z[4].abs() <= prev.1);
            prev = (z[3].abs(), z[4].abs());
            if at_rest && rest_at.is_none() {
                rest_at = Some(k);
            }
        }
        let k = rest_at.expect("at rest");
        assert!(k as f64 * 1e-3 <= (0.5 / a).max(0.8 / alpha) + 1e-3);
        let held = p.state();
        p.brake_step(1e-3, a, alpha);
        assert_eq!(p.state(), held);
    }

    #[test]
    fn saturation_clips_and_reports() {
        let params = RobotParams { torque_limit_nm: Some(1.0), ..Default::default() };
        let p = Plant::new(params, [0.0; 3], 1);
        assert_eq!(p.saturate([2.0, -0.5]), ([1.0, -0.5], true));
        assert_eq!(p.saturate([0.5, -0.5]), ([0.5, -0.5], false));
    }
}
