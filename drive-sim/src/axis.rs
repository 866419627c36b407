//! One emulated ODrive axis, as the bridge needs it, on either firmware: states IDLE and
//! CLOSED_LOOP_CONTROL, Set_Input_Torque in torque control (limited to the motor's limit: what
//! the axis applies is what its torque estimate says), Clear_Errors, Estop (latched error
//! ESTOP_REQUESTED, IDLE), the watchdog (no frame addressed to the node for the timeout → error
//! WATCHDOG_TIMER_EXPIRED, motor disarmed, IDLE, latched until Clear_Errors), with each
//! firmware's error bits. On 0.6: Get_Version, Get_Error (active errors and the disarm reason
//! of the last disarm), the procedure result in the heartbeat, and the bus voltage and
//! temperatures that the undervoltage and over-temperature faults act on.

use drive_bridge::cansimple::{self, axis_state, cmd, names, Firmware, Frame, Msg, Version};

#[derive(Debug, Clone)]
pub struct SimAxis {
    pub fw: Firmware,
    /// What Get_Version answers (0.6).
    pub version: Version,
    pub node: u8,
    pub bus: usize,
    pub left: bool,
    pub direction: f64,
    pub state: u8,
    pub error: u32,
    /// Why the axis last left closed loop (0.6; 0 = never).
    pub disarm_reason: u32,
    /// 0.6 heartbeat byte 5.
    pub procedure_result: u8,
    pub torque_cmd_nm: f32,
    /// The motor's torque limit [N·m]: the applied torque (and the estimate) never exceeds it.
    pub motor_limit_nm: f32,
    pub control_mode: u32,
    pub last_fed_ns: u64,
    pub pos_rev: f64,
    pub vel_revps: f64,
    pub bus_voltage_v: f32,
    pub fet_temp_c: f32,
    pub motor_temp_c: f32,
    /// Fault modes.
    pub silent: bool,
    pub refuse_closed_loop: bool,
    /// Reported as position and velocity instead of the true ones (a NaN, say).
    pub bad_encoder: Option<f32>,
    /// Fault `freeze`: the estimate it repeats (position, velocity).
    pub frozen: Option<(f32, f32)>,
    /// Fault `unanswered`: how many more remote requests go unanswered.
    pub unanswered: u32,
    /// Fault `ignore-idle`: how many more IDLE requests are ignored.
    pub ignore_idle: u32,
    /// Fault `jitter`: one count of encoder noise at standstill, alternating each estimate.
    pub jitter: bool,
    pub jitter_phase: bool,
    /// Answers to remote requests, sent with the axis's next frames.
    pub replies: [Option<Frame>; 4],
    /// The watchdog's timeout [s] (None: disabled, fault `no-watchdog` or `--watchdog-ms 0`).
    pub watchdog_s: Option<f32>,
    /// 0.6: the endpoint ids of `enable_watchdog` and `watchdog_timeout` it answers RxSdo reads of
    /// (the bridge config's; None: it answers none).
    pub sdo_ids: Option<(u16, u16)>,
}

/// 0.6 procedure results the emulator uses.
const SUCCESS: u8 = 0;
const DISARMED: u8 = 3;
const NOT_CALIBRATED: u8 = 14;

/// Bus voltage below which a 0.6 axis disarms (DC_BUS_UNDER_VOLTAGE), FET temperature above
/// which it disarms (INVERTER_OVER_TEMP): the emulator's trip levels.
pub const UNDER_VOLTAGE_V: f32 = 10.0;
pub const FET_TRIP_C: f32 = 110.0;

impl SimAxis {
    /// The encoder follows the robot: this axis's wheel speed at the ground (u ± b·r), as motor
    /// turns, integrated over the tick `h_s`.
    pub fn follow(&mut self, u_mps: f64, r_radps: f64, wheel_r_m: f64, half_track_m: f64, gear: f64, h_s: f64) {
        let v_wheel = if self.left { u_mps + half_track_m * r_radps } else { u_mps - half_track_m * r_radps };
        self.vel_revps = v_wheel / wheel_r_m / std::f64::consts::TAU * gear * self.direction;
        self.pos_rev += self.vel_revps * h_s;
    }

    pub fn new(fw: Firmware, version: Version, node: u8, bus: usize, left: bool, direction: f64) -> SimAxis {
        SimAxis {
            fw,
            version,
            node,
            bus,
            left,
            direction,
            state: axis_state::IDLE,
            error: 0,
            disarm_reason: 0,
            procedure_result: SUCCESS,
            torque_cmd_nm: 0.0,
            motor_limit_nm: f32::INFINITY,
            control_mode: 0,
            last_fed_ns: 0,
            pos_rev: 0.0,
            vel_revps: 0.0,
            bus_voltage_v: 24.0,
            fet_temp_c: 35.0,
            motor_temp_c: 30.0,
            silent: false,
            refuse_closed_loop: false,
            bad_encoder: None,
            frozen: None,
            unanswered: 0,
            ignore_idle: 0,
            jitter: false,
            jitter_phase: false,
            replies: [None; 4],
            watchdog_s: None,
            sdo_ids: None,
        }
    }

    fn reply(&mut self, f: Frame) {
        if let Some(slot) = self.replies.iter_mut().find(|r| r.is_none()) {
            *slot = Some(f);
        }
    }

    /// A remote request: 0.6 answers the Get_ messages it has; 0.5.6 answers only
    /// Get_Bus_Voltage_Current (its 0x00, 0x03, 0x15, 0x1C mean other things).
    fn request(&mut self, c: u8) {
        let n = self.node;
        let v6 = self.fw == Firmware::V0_6;
        let f = match c {
            cmd::GET_VERSION if v6 => cansimple::version(n, &self.version),
            cmd::GET_ERROR if v6 => cansimple::error(n, self.error, self.disarm_reason),
            cmd::GET_TORQUES if v6 => self.torques_frame(),
            cmd::GET_TEMPERATURE if v6 => self.temperature_frame(),
            cmd::GET_BUS_VOLTAGE_CURRENT => self.bus_frame(),
            _ => return,
        };
        if self.unanswered > 0 {
            self.unanswered -= 1;
            return;
        }
        self.reply(f);
    }

    /// An RxSdo read: the watchdog's two endpoints answered (as a bool and an f32 of seconds),
    /// any other id left unanswered.
    fn sdo_read(&mut self, id: u16) {
        let Some((enable, timeout)) = self.sdo_ids else { return };
        let value = if id == enable {
            u32::from(self.watchdog_s.is_some())
        } else if id == timeout {
            self.watchdog_s.unwrap_or(0.0).to_bits()
        } else {
            return;
        };
        self.reply(cansimple::tx_sdo(self.node, id, value));
    }

    /// A frame addressed to this axis. Returns a line to log, if any.
    pub fn handle(&mut self, m: &Msg, now_ns: u64) -> Option<String> {
        self.last_fed_ns = now_ns;
        match *m {
            Msg::Request { cmd, .. } => self.request(cmd),
            Msg::SdoRequest { opcode: 0, endpoint_id, .. } => self.sdo_read(endpoint_id),
            Msg::SetInputTorque { motor_nm, .. } => {
                self.torque_cmd_nm = if motor_nm.is_finite() { motor_nm } else { 0.0 }
            }
            Msg::SetControllerMode { control, .. } => self.control_mode = control,
            Msg::ClearErrors { .. } => self.error = 0,
            Msg::Estop { .. } => {
                self.fail(names::estop_bit(self.fw));
                return Some(format!("node {} Estop → IDLE", self.node));
            }
            Msg::SetAxisState { state, .. } => {
                if state == u32::from(axis_state::CLOSED_LOOP_CONTROL) {
                    if self.refuse_closed_loop {
                        self.state = axis_state::IDLE;
                        self.procedure_result = NOT_CALIBRATED;
                    } else if self.error == 0 {
                        let was = self.state;
                        self.state = axis_state::CLOSED_LOOP_CONTROL;
                        self.procedure_result = SUCCESS;
                        if was != axis_state::CLOSED_LOOP_CONTROL {
                            return Some(format!("node {} CLOSED_LOOP_CONTROL (armed by the host)", self.node));
                        }
                    } else {
                        self.state = axis_state::IDLE;
                        self.procedure_result = DISARMED;
                    }
                } else if state == u32::from(axis_state::IDLE) && self.ignore_idle > 0 {
                    self.ignore_idle -= 1;
                    return Some(format!(
                        "node {} ignored an IDLE request ({} more to ignore)",
                        self.node, self.ignore_idle
                    ));
                } else if state == u32::from(axis_state::IDLE) {
                    let was = self.state;
                    self.disarm();
                    if was == axis_state::CLOSED_LOOP_CONTROL {
                        return Some(format!("node {} IDLE (asked by the host)", self.node));
                    }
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

    /// An error that disarms the axis: latched, and (0.6) the disarm reason.
    pub fn fail(&mut self, bit: u32) {
        self.error |= bit;
        if self.state == axis_state::CLOSED_LOOP_CONTROL {
            self.disarm_reason = bit;
            self.procedure_result = DISARMED;
        }
        self.disarm();
    }

    /// The watchdog, the bus voltage and the FET temperature; returns a log line when one trips.
    pub fn protect(&mut self, now_ns: u64, watchdog_ns: u64) -> Option<String> {
        if self.state != axis_state::CLOSED_LOOP_CONTROL {
            return None;
        }
        let (bit, what) =
            if self.watchdog_s.is_some() && watchdog_ns > 0 && now_ns.saturating_sub(self.last_fed_ns) > watchdog_ns {
                (names::watchdog_bit(self.fw), "watchdog expired")
            } else if self.fw == Firmware::V0_6 && self.bus_voltage_v < UNDER_VOLTAGE_V {
                (names::axis_error::DC_BUS_UNDER_VOLTAGE_0_6, "bus under voltage")
            } else if self.fw == Firmware::V0_6 && self.fet_temp_c > FET_TRIP_C {
                (names::axis_error::INVERTER_OVER_TEMP_0_6, "inverter over temperature")
            } else {
                return None;
            };
        self.fail(bit);
        Some(format!("node {} {what} (error 0x{bit:X} {}) → IDLE", self.node, names::lowest_error_name(self.fw, bit)))
    }

    /// Motor torque acting now [N·m]: the command within the motor's limit, in closed loop.
    pub fn torque(&self) -> f64 {
        if self.state == axis_state::CLOSED_LOOP_CONTROL && self.control_mode == 1 {
            f64::from(self.torque_cmd_nm.clamp(-self.motor_limit_nm, self.motor_limit_nm))
        } else {
            0.0
        }
    }

    pub fn heartbeat_frame(&self) -> Frame {
        cansimple::heartbeat(self.fw, self.node, self.error, self.state, self.procedure_result)
    }
    /// Get_Torques: the target as received, the estimate as applied (after the limit).
    pub fn torques_frame(&self) -> Frame {
        let target = if self.state == axis_state::CLOSED_LOOP_CONTROL { self.torque_cmd_nm } else { 0.0 };
        cansimple::torques(self.node, target, self.torque() as f32)
    }
    /// Bus current from the mechanical power the axis delivers (|τ·ω| / V) plus a quiescent draw.
    pub fn bus_frame(&self) -> Frame {
        let p_w = (self.torque() * self.vel_revps * std::f64::consts::TAU).abs() as f32;
        cansimple::bus_voltage_current(self.node, self.bus_voltage_v, 0.05 + p_w / self.bus_voltage_v.max(1.0))
    }
    pub fn temperature_frame(&self) -> Frame {
        cansimple::temperature(self.node, self.fet_temp_c, self.motor_temp_c)
    }
}
