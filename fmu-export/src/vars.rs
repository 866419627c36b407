//! The FMUs' variables: one table per model, the one truth the model description and the C
//! API's value references both read. Units in the names, as everywhere in the project.

/// FMI 2.0 causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

/// One real scalar variable.
#[derive(Debug, Clone, Copy)]
pub struct Var {
    pub name: &'static str,
    pub vr: u32,
    pub causality: Causality,
    pub unit: &'static str,
    pub description: &'static str,
}

const fn v(name: &'static str, vr: u32, causality: Causality, unit: &'static str, description: &'static str) -> Var {
    Var { name, vr, causality, unit, description }
}

use Causality::{Input as I, Output as O, Parameter as P};

/// The plant: wheel torques in; the state of T, what the controller measures, the scenario's
/// reference and the torques applied (after the wheels' limit) out.
pub const PLANT: &[Var] = &[
    v("x_m", 0, O, "m", "X of the point T"),
    v("y_m", 1, O, "m", "Y of the point T"),
    v("theta_rad", 2, O, "rad", "heading"),
    v("u_mps", 3, O, "m/s", "forward velocity"),
    v("r_radps", 4, O, "rad/s", "yaw rate"),
    v("vx_mps", 5, O, "m/s", "velocity of T along X as the controller measures it (skid included)"),
    v("vy_mps", 6, O, "m/s", "velocity of T along Y as the controller measures it (skid included)"),
    v("xd_m", 7, O, "m", "the scenario's reference: X"),
    v("yd_m", 8, O, "m", "the scenario's reference: Y"),
    v("vxd_mps", 9, O, "m/s", "the reference's velocity along X"),
    v("vyd_mps", 10, O, "m/s", "the reference's velocity along Y"),
    v("axd_mps2", 11, O, "m/s2", "the reference's acceleration along X"),
    v("ayd_mps2", 12, O, "m/s2", "the reference's acceleration along Y"),
    v("tau_l_applied_nm", 13, O, "N.m", "left wheel torque integrated over the last step (after the limit)"),
    v("tau_r_applied_nm", 14, O, "N.m", "right wheel torque integrated over the last step (after the limit)"),
    v("tau_l_nm", 20, I, "N.m", "left wheel torque commanded"),
    v("tau_r_nm", 21, I, "N.m", "right wheel torque commanded"),
    v(
        "brake",
        22,
        I,
        "",
        "above 0.5: the brake is engaged (no drive torque; u and r brought to zero at the rig's braking limits)",
    ),
    v("x0_m", 30, P, "m", "initial X of T"),
    v("y0_m", 31, P, "m", "initial Y of T"),
    v("theta0_rad", 32, P, "rad", "initial heading"),
];

/// A controller: what it measures and the reference in, the wheel torques and its sliding
/// variables out (direct feedthrough: the torques of time t from the inputs of time t).
pub const CONTROLLER: &[Var] = &[
    v("x_m", 0, I, "m", "X of the point T"),
    v("y_m", 1, I, "m", "Y of the point T"),
    v("vx_mps", 2, I, "m/s", "measured velocity of T along X"),
    v("vy_mps", 3, I, "m/s", "measured velocity of T along Y"),
    v("theta_rad", 4, I, "rad", "heading"),
    v("xd_m", 5, I, "m", "reference X"),
    v("yd_m", 6, I, "m", "reference Y"),
    v("vxd_mps", 7, I, "m/s", "reference velocity along X"),
    v("vyd_mps", 8, I, "m/s", "reference velocity along Y"),
    v("axd_mps2", 9, I, "m/s2", "reference acceleration along X"),
    v("ayd_mps2", 10, I, "m/s2", "reference acceleration along Y"),
    v("tau_l_nm", 20, O, "N.m", "left wheel torque"),
    v("tau_r_nm", 21, O, "N.m", "right wheel torque"),
    v("sigma_x", 22, O, "", "sliding variable, channel X"),
    v("sigma_y", 23, O, "", "sliding variable, channel Y"),
];

/// The variable of `table` with value reference `vr`.
pub fn by_vr(table: &[Var], vr: u32) -> Option<&Var> {
    table.iter().find(|x| x.vr == vr)
}
