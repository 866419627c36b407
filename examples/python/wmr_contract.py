"""The wmr-hil contract (docs/contract.md) for Python peers on iceoryx2's official binding
(pip install iceoryx2==0.10.0): the four payloads as ctypes structures, the constants, and the
run's services opened with exactly the settings every peer uses. plant.py and controller.py
import it; a peer of your own can too.
"""

import ctypes
import time

import iceoryx2 as iox2

CONTRACT_VERSION = 1
# docs/contract.md, "Timing": the constants of contract/src/timing.rs
READY_BEAT_NS = 2_000_000
HEARTBEAT_PERIOD_NS = 100_000_000
START_MAX_LEAD_NS = 1_000_000_000
CONTROLLER_GIVE_UP_NS = 10_000_000_000
BRAKE_DECEL_MPS2, BRAKE_ALPHA_RADPS2 = 2.0, 8.0
STOP_BRAKE_MAX_NS = 1_500_000_000  # a stop brakes to rest at most this long before FINAL
WATCHDOG_TICKS = 100

# state_flags
PREV_MISSED, PREV_REJECTED, SAFE_STOP, FINAL, STOPPED, AT_REST = 1, 2, 4, 8, 16, 32
INJECT_REFUSED = 1 << 9
STOPPING = 1 << 10  # braking after a STOP, FINAL|STOPPED follows at rest
STATE_FLAGS_KNOWN = (1 << 11) - 1
# command kinds, roles, phases, status details
START, STOP, SAFE_STOP_CMD, INJECT = 1, 2, 3, 4
ROLE_PLANT, ROLE_CONTROLLER = 1, 2
READY, RUNNING, DONE, PHASE_SAFE_STOP = 1, 2, 3, 4
DETAIL_PEER_VIOLATION = 2
# contract::check::limits: beyond these a state is absurd
POSITION_M, SPEED_MPS, YAW_RATE_RADPS, HEADING_RAD, DISTURBANCE = 1e6, 1e3, 1e4, 1e9, 1e9


class State(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64), ("t_nominal_ns", ctypes.c_uint64), ("t_wake_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64), ("t_s", ctypes.c_double), ("x_m", ctypes.c_double),
        ("y_m", ctypes.c_double), ("xdot_mps", ctypes.c_double), ("ydot_mps", ctypes.c_double),
        ("theta_rad", ctypes.c_double), ("u_mps", ctypes.c_double), ("r_radps", ctypes.c_double),
        ("disturbance", ctypes.c_double * 7), ("prev_applied_wheel_nm", ctypes.c_double * 2),
        ("prev_step_ns", ctypes.c_uint64), ("flags", ctypes.c_uint32), ("_pad", ctypes.c_uint32),
        ("misses_total", ctypes.c_uint64), ("rejected_total", ctypes.c_uint64),
        ("late_total", ctypes.c_uint64), ("saturated_total", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name():
        return "wmr::State.v1"


class Torque(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64), ("tau_l_nm", ctypes.c_double), ("tau_r_nm", ctypes.c_double),
        ("t_receive_ns", ctypes.c_uint64), ("t_send_ns", ctypes.c_uint64), ("sigma", ctypes.c_double * 2),
        ("flags", ctypes.c_uint32), ("controller_id", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "wmr::Torque.v1"


class Command(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64), ("kind", ctypes.c_uint32), ("_pad", ctypes.c_uint32),
        ("t0_ns", ctypes.c_uint64), ("ticks", ctypes.c_uint64), ("args", ctypes.c_double * 8),
    ]

    @staticmethod
    def type_name():
        return "wmr::Command.v1"


class Settings(ctypes.Structure):
    """What a peer states it runs (docs/contract.md, "Settings"); all zeros: not stated, and the
    supervisor reports the peer as unverified instead of comparing."""
    _fields_ = [
        ("scenario_sha256", ctypes.c_uint8 * 32), ("h_ns", ctypes.c_uint64), ("deadline_ns", ctypes.c_uint64),
        ("watchdog_ticks", ctypes.c_uint64), ("initial_pose", ctypes.c_double * 3), ("miss_policy", ctypes.c_uint32),
        ("controller_id", ctypes.c_uint32), ("firmware", ctypes.c_uint8 * 16), ("stated", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]


class Status(ctypes.Structure):
    _fields_ = [
        ("role", ctypes.c_uint32), ("phase", ctypes.c_uint32), ("pid", ctypes.c_uint32),
        ("contract_version", ctypes.c_uint32), ("beat", ctypes.c_uint64), ("t_ns", ctypes.c_uint64),
        ("last_seq", ctypes.c_uint64), ("loop_allocations", ctypes.c_uint64),
        ("loop_allocations_ipc", ctypes.c_uint64), ("rt_flags", ctypes.c_uint32), ("detail", ctypes.c_uint32),
        ("settings", Settings),
    ]

    @staticmethod
    def type_name():
        return "wmr::Status.s3"


assert (ctypes.sizeof(State), ctypes.sizeof(Torque), ctypes.sizeof(Command), ctypes.sizeof(Status)) == (216, 64, 96, 176)


def now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def sleep_until(t_ns):
    while True:
        d = t_ns - now_ns()
        if d <= 0:
            return
        time.sleep(d / 1e9)


class Services:
    """The run's services, opened with exactly the settings every peer uses, and the ports of
    one role: `plant` or `controller`."""

    def __init__(self, run_id, role):
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(f"wmr_{run_id}_")
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new(role)).config(cfg)
                     .signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc))

        def pubsub(name, t, history=0):
            return (self.node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(t)
                    .history_size(history).subscriber_max_buffer_size(4096).enable_safe_overflow(True)
                    .max_publishers(1).max_subscribers(8).max_nodes(8).open_or_create())

        def event(name):
            return (self.node.service_builder(iox2.ServiceName.new(name)).event()
                    .max_nodes(8).max_notifiers(8).max_listeners(8).open_or_create())

        # status first, as every peer does (a peer of another version can still read ours)
        status = {n: pubsub(f"wmr/status/{n}", Status, history=1) for n in ("plant", "controller", "supervisor")}
        self.status = status[role].publisher_builder().create()
        state, torque = pubsub("wmr/state", State), pubsub("wmr/torque", Torque)
        state_event, torque_event = event("wmr/state/event"), event("wmr/torque/event")
        if role == "plant":
            self.state = state.publisher_builder().create()
            self.state_event = state_event.notifier_builder().create()
            self.torque = torque.subscriber_builder().buffer_size(16).create()
        else:
            # the newest state only: a controller that fell behind answers the present
            self.state = state.subscriber_builder().buffer_size(1).create()
            self.state_event = state_event.listener_builder().create()
            self.torque = torque.publisher_builder().create()
            self.torque_event = torque_event.notifier_builder().create()
        self.command = pubsub("wmr/command", Command).subscriber_builder().buffer_size(16).create()
        event("wmr/command/event")

    @staticmethod
    def take(sub, t):
        s = sub.receive()
        if s is None:
            return None
        v = t()
        ctypes.memmove(ctypes.byref(v), s.payload(), ctypes.sizeof(t))
        return v
