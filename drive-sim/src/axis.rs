//! One emulated ODrive axis (firmware 0.5.6 behaviour as the bridge needs it): states IDLE and
//! CLOSED_LOOP_CONTROL, Set_Input_Torque in torque control, Clear_Errors, Estop (latched error
//! ESTOP_REQUESTED, IDLE), and the watchdog: no frame addressed to the node for the timeout →
//! error WATCHDOG_TIMER_EXPIRED, motor disarmed, IDLE, latched until Clear_Errors.

use drive_bridge::cansimple::{axis_error, axis_state, Msg};

#[derive(Debug, Clone)]
pub struct SimAxis {
    pub node: u8,
    pub bus: usize,
    pub left: bool,
    pub direction: f64,
    pub state: u8,
    pub error: u32,
    pub torque_cmd_nm: f32,
    pub control_mode: u32,
    pub last_fed_ns: u64,
    pub pos_rev: f64,
    pub vel_revps: f64,
    /// Fault modes.
    pub silent: bool,
    pub refuse_closed_loop: bool,
    /// Reported as position and velocity instead of the true ones (a NaN, say).
    pub bad_encoder: Option<f32>,
}

impl SimAxis {
    /// A frame addressed to this axis. Returns a line to log, if any.
    pub fn handle(&mut self, m: &Msg, now_ns: u64) -> Option<String> {
        self.last_fed_ns = now_ns;
        match *m {
            Msg::SetInputTorque { motor_nm, .. } => {
                self.torque_cmd_nm = if motor_nm.is_finite() { motor_nm } else { 0.0 }
            }
            Msg::SetControllerMode { control, .. } => self.control_mode = control,
            Msg::ClearErrors { .. } => self.error = 0,
            Msg::Estop { .. } => {
                self.error |= axis_error::ESTOP_REQUESTED;
                self.disarm();
                return Some(format!("node {} Estop → IDLE", self.node));
            }
            Msg::SetAxisState { state, .. } => {
                if state == u32::from(axis_state::CLOSED_LOOP_CONTROL) {
                    if self.error == 0 && !self.refuse_closed_loop {
                        self.state = axis_state::CLOSED_LOOP_CONTROL;
                    } else {
                        self.state = axis_state::IDLE;
                    }
                } else if state == u32::from(axis_state::IDLE) {
                    self.disarm();
                }
            }
            _ => {}
        }
        None
    }

    pub fn disarm(&mut self) {
        self.state = axis_state::IDLE;
        self.torque_cmd_nm = 0.0;
    }

    /// The watchdog; returns a log line when it fires.
    pub fn watchdog(&mut self, now_ns: u64, timeout_ns: u64) -> Option<String> {
        if self.state == axis_state::CLOSED_LOOP_CONTROL && now_ns.saturating_sub(self.last_fed_ns) > timeout_ns {
            self.error |= axis_error::WATCHDOG_TIMER_EXPIRED;
            self.disarm();
            return Some(format!("node {} watchdog expired (error 0x800) → IDLE", self.node));
        }
        None
    }

    /// Motor torque acting now [N·m].
    pub fn torque(&self) -> f64 {
        if self.state == axis_state::CLOSED_LOOP_CONTROL && self.control_mode == 1 {
            f64::from(self.torque_cmd_nm)
        } else {
            0.0
        }
    }
}
