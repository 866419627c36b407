"""A controller FMU built with another tool: pythonfmu (PyPI), FMI 2.0 co-simulation. A plain
PD law on the position error of T, turned into the wheel torques through the robot's heading —
no model of the robot, no funnel: the point is an FMU the rig did not make, run in real time.

    pythonfmu build -f examples/fmu/pd_controller.py --dest /tmp     # -> /tmp/PdController.fmu

Inputs: x_m, y_m, vx_mps, vy_mps, theta_rad (what the rig measures) and xd_m, yd_m, vxd_mps,
vyd_mps (the scenario's reference); outputs: tau_l_nm, tau_r_nm. Parameters kp, kd (tunable).
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PdController(Fmi2Slave):
    author = "wmr-hil"
    description = "PD position control of the point T (an outside controller for the rig's tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kp = 4.0
        self.kd = 2.0
        self.limit_nm = 5.0
        for n in ("x_m", "y_m", "vx_mps", "vy_mps", "theta_rad", "xd_m", "yd_m", "vxd_mps", "vyd_mps"):
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        self.tau_l_nm = 0.0
        self.tau_r_nm = 0.0
        self.register_variable(Real("tau_l_nm", causality=Fmi2Causality.output))
        self.register_variable(Real("tau_r_nm", causality=Fmi2Causality.output))
        for n in ("kp", "kd"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        # a force on T toward the reference, as forward force and turning moment in the body frame
        fx = self.kp * (self.xd_m - self.x_m) + self.kd * (self.vxd_mps - self.vx_mps)
        fy = self.kp * (self.yd_m - self.y_m) + self.kd * (self.vyd_mps - self.vy_mps)
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        tau_u = c * fx + s * fy
        tau_r = -s * fx + c * fy
        clamp = lambda v: max(-self.limit_nm, min(self.limit_nm, v))
        self.tau_l_nm = clamp(0.5 * (tau_u + tau_r))
        self.tau_r_nm = clamp(0.5 * (tau_u - tau_r))
        return True
