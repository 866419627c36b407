//! What a drive implements to sit behind the plant endpoint: the read/write split of
//! ros2_control's hardware interface. `read` gives the feedback of tick k, `write` applies the
//! wheel torques over [t_k, t_{k+1}), `safe_stop` zeroes torque and brakes, `at_rest` says when
//! the robot stands still. The endpoint owns every timing rule; a drive owns none.

/// The feedback of one tick: the measurement the controller gets, and what the report shows.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Feedback {
    /// Position of the tracking point T [m], its velocity [m/s] and the heading [rad]. A real
    /// drive gives odometry here (which cannot see skid).
    pub x_m: f64,
    pub y_m: f64,
    pub xdot_mps: f64,
    pub ydot_mps: f64,
    pub theta_rad: f64,
    /// Longitudinal speed [m/s] and yaw rate [rad/s]: truth in a simulation, the best estimate
    /// of a real drive.
    pub u_mps: f64,
    pub r_radps: f64,
    /// Disturbances known to be active (vˢ, v̇ˢ, u̇_lˢ, u̇_rˢ, P_x, P_y, M_d); zeros if unknown.
    pub disturbance: [f64; 7],
}

/// What the drive actually applied for one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Applied {
    /// [τ_L, τ_R] at the wheels [N·m] (after the drive's own clamping).
    pub wheel_nm: [f64; 2],
    /// The drive limited the torque it was given.
    pub saturated: bool,
}

/// Kinds of drive fault, in bits 6–9 of [`DriveFault::code`]: the code is
/// `axis << 10 | kind << 6 | detail` (axis index 0–63, detail 0–63: for an axis error the index
/// of its lowest set error bit, for a wrong state the state), so a supervisor that knows no
/// drive can still say which axis failed and how ([`describe_fault`]).
pub mod fault_kind {
    pub const AXIS_ERROR: u16 = 1;
    pub const AXIS_STATE: u16 = 2;
    pub const FEEDBACK_SILENT: u16 = 3;
    pub const HEARTBEAT_SILENT: u16 = 4;
    pub const BUS_ERROR: u16 = 5;
    /// What the drive read is NaN, infinite or out of any physical range; the detail is
    /// [`invalid`]`(quantity, how)`.
    pub const FEEDBACK_INVALID: u16 = 6;
    /// The bus's CAN adapter refuses frames, sustained (SLCAN BEL); the detail is the bus.
    pub const ADAPTER_REFUSED: u16 = 7;
    /// An axis's encoder estimates arrive but are old; the detail is a [`stale`] reason.
    pub const FEEDBACK_STALE: u16 = 8;
    /// More frames wait on the host side of a bus (the adapter's serial buffer) than the bus
    /// carries within the feedback timeout: every estimate read on it is at least that old.
    /// The detail is the bus.
    pub const BUS_BACKLOG: u16 = 9;
    pub const OTHER: u16 = 15;
}

/// The detail of a [`fault_kind::FEEDBACK_STALE`] fault: how the estimates were found old.
/// Each is judged against the same bound as silence (the drive's feedback timeout): an
/// estimate that is old is as bad as one that never came.
pub mod stale {
    /// The values stopped changing while they say the wheel moves (a frozen encoder, or a
    /// drive that repeats its last estimate).
    pub const FROZEN: u32 = 1;
    /// A gap longer than the bound between two estimates, then a burst: the tick did not see
    /// the silence (it was held up as well), but what arrived after it had waited.
    pub const GAP: u32 = 2;
    // 3 was a backlog on the bus: a fault of the bus now ([`super::fault_kind::BUS_BACKLOG`])

    /// Words for a detail.
    pub fn what(detail: u32) -> &'static str {
        match detail {
            FROZEN => "encoder estimates stale (frozen while the wheel moves)",
            GAP => "encoder estimates stale (a gap beyond the feedback timeout, then a backlog)",
            _ => "encoder estimates stale",
        }
    }
}

/// The axis number of a fault of the drive as a whole (not of one axis): the endpoint's own
/// judgement of the feedback a drive handed it.
pub const WHOLE_DRIVE: usize = 63;

/// The axis number of a fault of a bus, not of an axis on it (its read or write errors, its
/// adapter's refusals, its backlog): the detail is the bus's index. No axis is blamed for what
/// its bus did; a drive has at most 16 axes, so 62 is never an axis.
pub const A_BUS: usize = 62;

/// The fault code of `kind` on bus `bus` (see [`A_BUS`]).
pub fn bus_fault_code(kind: u16, bus: usize) -> u16 {
    fault_code(A_BUS, kind, bus as u32)
}

/// A fault of a bus (its code made by [`bus_fault_code`]): no axis has words for it.
pub fn is_bus_fault(code: u16) -> bool {
    usize::from(code >> 10) == A_BUS
}

/// The detail of a [`fault_kind::FEEDBACK_INVALID`] fault: which quantity, and how it is wrong.
pub mod invalid {
    /// How a value is wrong.
    pub const NAN: u32 = 0;
    pub const INFINITE: u32 = 1;
    pub const OUT_OF_RANGE: u32 = 2;
    /// The quantities: an axis's encoder estimates, then the feedback fields.
    pub const ENCODER_POSITION: u32 = 0;
    pub const ENCODER_VELOCITY: u32 = 1;
    /// The torque a drive says it applied ([`super::Applied`]).
    pub const APPLIED_TORQUE: u32 = 10;
    pub const FIELDS: [&str; 11] = [
        "encoder estimate (position)",
        "encoder estimate (velocity)",
        "x_m",
        "y_m",
        "xdot_mps",
        "ydot_mps",
        "theta_rad",
        "u_mps",
        "r_radps",
        "disturbance",
        "applied torque",
    ];
    /// The detail for `quantity` (an index of [`FIELDS`]) wrong in the way `how`.
    pub const fn detail(quantity: u32, how: u32) -> u32 {
        quantity * 4 + how
    }
    /// How a value is wrong, if it is (NaN, infinite, or |v| above `limit`).
    pub fn how(v: f64, limit: f64) -> Option<u32> {
        if v.is_nan() {
            Some(NAN)
        } else if v.is_infinite() {
            Some(INFINITE)
        } else if v.abs() > limit {
            Some(OUT_OF_RANGE)
        } else {
            None
        }
    }
    /// A fixed name for the fault (a `DriveFault::what`, no allocation).
    pub fn what(how: u32) -> &'static str {
        match how {
            NAN => "feedback NaN",
            INFINITE => "feedback infinite",
            _ => "feedback out of any physical range",
        }
    }
}

/// The endpoint's judgement of what a drive read: the first value of `f` that is NaN,
/// infinite or outside the contract's physical ranges ([`crate::check::limits`], the ones the
/// supervisor's state check applies), as a fault of the whole drive. A drive that knows its
/// axes judges them itself first and names the axis.
pub fn judge_feedback(f: &Feedback) -> Option<DriveFault> {
    use crate::check::limits as l;
    let values = [
        (f.x_m, l::POSITION_M),
        (f.y_m, l::POSITION_M),
        (f.xdot_mps, l::SPEED_MPS),
        (f.ydot_mps, l::SPEED_MPS),
        (f.theta_rad, l::HEADING_RAD),
        (f.u_mps, l::SPEED_MPS),
        (f.r_radps, l::YAW_RATE_RADPS),
    ];
    let field = values
        .iter()
        .enumerate()
        .find_map(|(i, &(v, lim))| invalid::how(v, lim).map(|h| (i as u32 + 2, h)))
        .or_else(|| f.disturbance.iter().find_map(|&d| invalid::how(d, l::DISTURBANCE).map(|h| (9, h))));
    field.map(|(q, how)| DriveFault {
        code: fault_code(WHOLE_DRIVE, fault_kind::FEEDBACK_INVALID, invalid::detail(q, how)),
        what: invalid::what(how),
    })
}

/// The fault code of `kind` on `axis` with `detail` (see [`fault_kind`]).
pub fn fault_code(axis: usize, kind: u16, detail: u32) -> u16 {
    ((axis as u16 & 0x3F) << 10) | ((kind & 0xF) << 6) | (detail.min(63) as u16)
}

/// Words for a fault code.
pub fn describe_fault(code: u16) -> String {
    let (axis, kind, detail) = (code >> 10, (code >> 6) & 0xF, code & 0x3F);
    let what = match kind {
        fault_kind::AXIS_ERROR => format!("axis error (lowest error bit {detail}: 0x{:X})", 1u64 << detail),
        fault_kind::AXIS_STATE => format!("axis left closed-loop control (state {detail})"),
        fault_kind::FEEDBACK_SILENT => "feedback silent (encoder estimates timed out)".to_string(),
        fault_kind::FEEDBACK_STALE => stale::what(u32::from(detail)).to_string(),
        fault_kind::HEARTBEAT_SILENT => "heartbeat silent".to_string(),
        fault_kind::BUS_ERROR => "bus error (a read or write failed, or the send queue stayed full)".to_string(),
        fault_kind::ADAPTER_REFUSED => "its CAN adapter refuses frames (BEL), sustained".to_string(),
        fault_kind::BUS_BACKLOG => {
            "a backlog on the host side older than the feedback timeout (every estimate read is that old)".to_string()
        }
        fault_kind::FEEDBACK_INVALID => {
            let d = u32::from(detail);
            let field = invalid::FIELDS.get((d / 4) as usize).copied().unwrap_or("a feedback value");
            let how = match d % 4 {
                invalid::NAN => "NaN",
                invalid::INFINITE => "infinite",
                _ => "out of any physical range",
            };
            format!("{field} {how}")
        }
        _ => format!("fault {detail}"),
    };
    if usize::from(axis) == WHOLE_DRIVE {
        return format!("drive feedback: {what}");
    }
    if usize::from(axis) == A_BUS {
        return format!("bus {detail}: {what}");
    }
    format!("axis {axis}: {what}")
}

/// A drive fault: the drive's own code (the low 16 bits reach `Status::detail`) and a name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveFault {
    pub code: u16,
    pub what: &'static str,
}

/// A plant's drive. Each call is on the tick path: no allocation, no blocking I/O, no panic.
pub trait Drive {
    /// For logs and reports.
    fn name(&self) -> &str;
    /// The feedback at t_k (tick `k`, time `t_s` = k·h). An `Err` is a drive fault: the
    /// endpoint safe-stops, flags the state DRIVE_FAULT and keeps publishing the last feedback.
    fn read(&mut self, k: u64, t_s: f64) -> Result<Feedback, DriveFault>;
    /// Applies the wheel torques over [t_k, t_{k+1}).
    fn write(&mut self, k: u64, t_s: f64, wheel_nm: [f64; 2]) -> Applied;
    /// Safe-stop for tick k: zero drive torque, brake to rest. Called every tick while engaged.
    fn safe_stop(&mut self, k: u64, t_s: f64) -> Applied;
    /// The robot stands still.
    fn at_rest(&self) -> bool;
    /// The endpoint's clock [ns], given before every `read` and `keep_alive`: a drive that
    /// judges ages (silence, staleness, its watchdog's feed) takes its time from here, so the
    /// tick has one time and a virtual clock reaches the drive. A drive with no use for it
    /// ignores it.
    fn tick_time(&mut self, _now_ns: u64) {}
    /// Called with every READY beat while the endpoint waits for START: a real drive feeds its
    /// own watchdog here (an ODrive disarms when no frame reaches it for `watchdog_timeout`).
    fn keep_alive(&mut self) {}
    /// Called once when the endpoint is done, on every path (a real drive disarms here).
    fn shutdown(&mut self) {}
    /// The endpoint found a fault of this drive that the drive did not report itself (feedback
    /// it judged NaN or absurd, an applied torque out of range): from now on the drive treats it
    /// as its own — a real drive sends Estop instead of braking on data it cannot trust, and
    /// its process exits with its drive-fault code. Called once per fault, before `safe_stop`.
    fn fault_found(&mut self, _f: DriveFault) {}
    /// A live physical injection from tick `k` (time `t_s`) on, before `read(k)`. Returns whether
    /// the drive applies it; a real drive cannot push the robot, so the default refuses (the
    /// endpoint flags the next state INJECT_REFUSED). Must not allocate: a simulated drive keeps
    /// a fixed number of slots and refuses when they are full.
    fn inject(&mut self, _k: u64, _t_s: f64, _inj: &crate::payload::InjectCommand) -> bool {
        false
    }
}
