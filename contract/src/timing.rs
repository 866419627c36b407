//! Every timing rule of the contract as a named constant. docs/contract.md quotes these; the
//! plant endpoint, the controller side and the supervisor use them, so no process carries a
//! literal of its own.

/// The supervisor sends START with t_0 this far ahead of its own clock, so both peers see START
/// before the first tick. Real-time set-up happens before READY, never inside this lead. It
/// covers a stall of the host between the supervisor's clock read and the plant's read of START
/// (this shared VM stalls for 5–50 ms under load; 20 ms was less, and a loaded two-machines run
/// whose plant never started most likely lost its START so); the plant feeds the drive's
/// watchdog through it, so a longer lead costs only time.
pub const START_LEAD_NS: u64 = 100_000_000;

/// A START whose t_0 lies more than this in the future, or more than one period in the past, is
/// refused (counted as a contract violation) and the plant keeps waiting.
pub const START_MAX_LEAD_NS: u64 = 1_000_000_000;

/// While waiting for START a peer announces READY at least this often (the plant beats every
/// [`READY_BEAT_NS`]; conformance allows up to this).
pub const READY_PERIOD_MAX_NS: u64 = 10_000_000;

/// How often plant-proc and the plant endpoint beat READY.
pub const READY_BEAT_NS: u64 = 2_000_000;

/// While running, a peer sends a status heartbeat at least this often.
pub const HEARTBEAT_PERIOD_NS: u64 = 100_000_000;

/// A running peer whose heartbeat is silent this long is lost.
pub const HEARTBEAT_SILENCE_NS: u64 = 1_000_000_000;

/// A running plant that publishes no state for this long (real-time mode) is lost.
pub const NO_STATE_LIMIT_NS: u64 = 2_000_000_000;

/// After SAFE_STOP the supervisor waits for AT_REST at most this long before it sends STOP.
pub const AT_REST_WAIT_NS: u64 = 2_000_000_000;

/// Lockstep: how long the plant waits for one torque before counting a miss (default).
pub const LOCKSTEP_TORQUE_TIMEOUT_NS: u64 = 5_000_000_000;

/// Safe-stop brake limits: deceleration [m/s²] and yaw deceleration [rad/s²] at most.
pub const BRAKE_DECEL_MPS2: f64 = 2.0;
pub const BRAKE_ALPHA_RADPS2: f64 = 8.0;

/// Default of the plant's own watchdog: consecutive ticks without a valid torque → safe-stop.
pub const PLANT_WATCHDOG_TICKS: u64 = 100;

/// How often the supervisor asks iceoryx2 for dead nodes while running.
pub const DEAD_NODE_CHECK_NS: u64 = 20_000_000;

/// The supervisor's monitor period (it drains state and torque this often).
pub const MONITOR_PERIOD_NS: u64 = 1_000_000;

/// A STOP or SAFE_STOP whose send failed is retried this many times, 1 ms apart, and reported.
pub const COMMAND_SEND_RETRIES: u32 = 50;

/// A timestamp that lies this far ahead of the reader's CLOCK_MONOTONIC is a lie (all peers of a
/// machine share one CLOCK_MONOTONIC; the slack covers reading the clock on another CPU).
pub const FUTURE_SLACK_NS: u64 = 100_000;

/// After STOP, how long the supervisor waits for the plant's FINAL state before it ends the
/// run without it (real time; lockstep adds [`LOCKSTEP_TORQUE_TIMEOUT_NS`], the longest a
/// lockstep plant may sit in one tick before it reads the command).
pub const STOP_WAIT_NS: u64 = 2_000_000_000;

/// A stop brakes (IEC 60204-1 stop category 1): after STOP, the stop flag, or the run's last
/// tick with the robot still moving, the plant brakes as SAFE_STOP does for at most this long
/// before zero torque and IDLE. FINAL follows the stop, so this is below [`STOP_WAIT_NS`] with
/// room for a busy machine: 2 m/s² ([`BRAKE_DECEL_MPS2`]) stops 3 m/s within it.
pub const STOP_BRAKE_MAX_NS: u64 = 1_500_000_000;

/// The controller endpoint's longest single wait for a state (it then looks at its commands and
/// its heartbeat).
pub const CONTROLLER_WAIT_NS: u64 = 50_000_000;

/// After START, a controller that hears no state for this long ends its run: a plant (or a
/// link) that is gone brings no STOP. Long beside any stall the rig injects on purpose (the
/// controller, resumed, finds the states that came meanwhile).
pub const CONTROLLER_GIVE_UP_NS: u64 = 10_000_000_000;
