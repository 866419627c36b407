#!/usr/bin/env python3
"""A minimal wmr-hil plant in Python, written from docs/contract.md with iceoryx2's official
Python binding (pip install iceoryx2==0.10.0).

It speaks the plant side of the contract: READY beats until START, state k at t_k on an absolute
clock, tau_k taken at t_k + D, late and invalid torques, the hold miss policy, its own watchdog,
SAFE_STOP with braking to rest, STOP and the FINAL state, status heartbeats. The robot is a
kinematic model of the tracking point T with first-order speed dynamics (no slip, no skid):
enough to close the loop and to pass `supervisor conform`.

    python3 examples/python/plant.py --run-id demo --scenario scenarios/u-shape.toml

`--bug final-seq-1e12` makes it send, at tick 50, a state with FINAL and seq = 10^12: the rig must
catch that (exit 6, report written, shared memory cleaned).
"""

import argparse
import ctypes
import math
import os
import signal
import time
import tomllib

import iceoryx2 as iox2

CONTRACT_VERSION = 1
# docs/contract.md, "Timing": the constants of contract/src/timing.rs
READY_BEAT_NS = 2_000_000
HEARTBEAT_PERIOD_NS = 100_000_000
START_MAX_LEAD_NS = 1_000_000_000
BRAKE_DECEL_MPS2, BRAKE_ALPHA_RADPS2 = 2.0, 8.0
WATCHDOG_TICKS = 100

# state_flags
PREV_MISSED, PREV_REJECTED, SAFE_STOP, FINAL, STOPPED, AT_REST = 1, 2, 4, 8, 16, 32
INJECT_REFUSED = 1 << 9
# command kinds, roles, phases
START, STOP, SAFE_STOP_CMD, INJECT = 1, 2, 3, 4
ROLE_PLANT = 1
READY, RUNNING, DONE, PHASE_SAFE_STOP = 1, 2, 3, 4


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


class Status(ctypes.Structure):
    _fields_ = [
        ("role", ctypes.c_uint32), ("phase", ctypes.c_uint32), ("pid", ctypes.c_uint32),
        ("contract_version", ctypes.c_uint32), ("beat", ctypes.c_uint64), ("t_ns", ctypes.c_uint64),
        ("last_seq", ctypes.c_uint64), ("loop_allocations", ctypes.c_uint64),
        ("loop_allocations_ipc", ctypes.c_uint64), ("rt_flags", ctypes.c_uint32), ("detail", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "wmr::Status.s2"


assert (ctypes.sizeof(State), ctypes.sizeof(Torque), ctypes.sizeof(Command), ctypes.sizeof(Status)) == (216, 64, 96, 64)


def now_ns():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def sleep_until(t_ns):
    while True:
        d = t_ns - now_ns()
        if d <= 0:
            return
        time.sleep(d / 1e9)


class Services:
    """The contract's services, opened with exactly the settings every peer uses."""

    def __init__(self, run_id):
        cfg = iox2.config.default()
        cfg.global_cfg.prefix = iox2.FileName.new(f"wmr_{run_id}_")
        self.node = (iox2.NodeBuilder.new().name(iox2.NodeName.new("plant")).config(cfg)
                     .signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc))

        def pubsub(name, t, history=0):
            return (self.node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(t)
                    .history_size(history).subscriber_max_buffer_size(4096).enable_safe_overflow(True)
                    .max_publishers(1).max_subscribers(8).max_nodes(8).open_or_create())

        def event(name):
            return (self.node.service_builder(iox2.ServiceName.new(name)).event()
                    .max_nodes(8).max_notifiers(8).max_listeners(8).open_or_create())

        # status first, as every peer does (a peer of another version can still read ours)
        self.status = pubsub("wmr/status/plant", Status, history=1).publisher_builder().create()
        pubsub("wmr/status/controller", Status, history=1)
        pubsub("wmr/status/supervisor", Status, history=1)
        self.state = pubsub("wmr/state", State).publisher_builder().create()
        self.state_event = event("wmr/state/event").notifier_builder().create()
        self.torque = pubsub("wmr/torque", Torque).subscriber_builder().buffer_size(16).create()
        event("wmr/torque/event")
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


class Robot:
    """Point T of a differential-drive robot; torques act through SPEC Table 2's nominal gains."""

    L_M = 0.05 + 0.15  # d + l
    # u' = nR/Omega_u (tau_L + tau_R), r' = nRb/Omega_r (tau_L - tau_R): SPEC 1.2 with Table 2
    G_U, G_R = 3.7037037, 15.7480315

    def __init__(self, pose):
        self.x, self.y, self.th = pose
        self.u = self.r = 0.0

    def measure(self):
        s, c = math.sin(self.th), math.cos(self.th)
        return (self.x, self.y, self.u * c - self.L_M * self.r * s, self.u * s + self.L_M * self.r * c, self.th)

    def step(self, h, tau):
        _, _, xd, yd, _ = self.measure()
        self.x += h * xd
        self.y += h * yd
        self.th += h * self.r
        self.u += h * self.G_U * (tau[0] + tau[1])
        self.r += h * self.G_R * (tau[0] - tau[1])

    def brake(self, h):
        toward = lambda v, dv: 0.0 if abs(v) <= dv else v - math.copysign(dv, v)
        self.step(h, (0.0, 0.0))
        self.u = toward(self.u, BRAKE_DECEL_MPS2 * h)
        self.r = toward(self.r, BRAKE_ALPHA_RADPS2 * h)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--bug", choices=["final-seq-1e12"], help="break the contract on purpose")
    a = ap.parse_args()
    with open(a.scenario, "rb") as f:
        scn = tomllib.load(f)
    h_s = scn["sim"].get("step_s", 1e-3)
    h_ns = round(h_s * 1e9)
    rig = scn.get("rig", {})
    d_ns = rig.get("deadline_us", h_ns // 2000) * 1000
    max_tau = rig.get("max_torque_nm", 1000.0)
    stop = [False]
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__(0, True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))

    svc = Services(a.run_id)
    status = Status(role=ROLE_PLANT, pid=os.getpid(), contract_version=CONTRACT_VERSION)

    def beat(phase):
        status.phase, status.beat, status.t_ns = phase, status.beat + 1, now_ns()
        svc.status.send_copy(status)

    # READY until a valid START
    t0 = ticks = None
    while t0 is None:
        beat(READY)
        if stop[0]:
            return 0
        while (c := Services.take(svc.command, Command)) is not None:
            if c.kind == STOP:
                return 0
            if c.kind == START and c.ticks > 0 and c.t0_ns + h_ns >= now_ns() and c.t0_ns <= now_ns() + START_MAX_LEAD_NS:
                t0, ticks = c.t0_ns, c.ticks
        sleep_until(now_ns() + READY_BEAT_NS)

    robot = Robot(scn["initial"]["pose"])
    st = State()
    last_good, miss_run, safe, flags_next = (0.0, 0.0), 0, False, 0
    beat(RUNNING)
    k = 0
    while True:
        t_nom = t0 + k * h_ns
        sleep_until(t_nom)
        t_wake = now_ns()
        stopped = stop[0]
        while (c := Services.take(svc.command, Command)) is not None:
            stopped |= c.kind == STOP
            safe |= c.kind == SAFE_STOP_CMD
            # this plant has no disturbance model to push: a live injection is refused, flagged
            flags_next |= INJECT_REFUSED if c.kind == INJECT else 0
        x, y, xd, yd, th = robot.measure()
        st.seq, st.t_nominal_ns, st.t_wake_ns, st.t_s = k, t_nom, t_wake, k * h_s
        st.x_m, st.y_m, st.xdot_mps, st.ydot_mps, st.theta_rad = x, y, xd, yd, th
        st.u_mps, st.r_radps = robot.u, robot.r
        st.flags = flags_next | (SAFE_STOP if safe else 0) | (AT_REST if robot.u == 0.0 and robot.r == 0.0 else 0)
        last = k >= ticks or stopped
        if last:
            st.flags |= FINAL | (STOPPED if k < ticks else 0)
        if a.bug == "final-seq-1e12" and k == 50:
            st.seq, st.flags = 10**12, st.flags | FINAL
        st.t_publish_ns = now_ns()
        svc.state.send_copy(st)
        svc.state_event.notify()
        if last:
            break
        # tau_k at the deadline: late ones (seq < k) are discarded, never applied
        sleep_until(t_nom + d_ns)
        tau, rejected = None, False
        while (t := Services.take(svc.torque, Torque)) is not None:
            if safe:
                continue
            if t.seq == k:
                if all(math.isfinite(v) and abs(v) <= max_tau for v in (t.tau_l_nm, t.tau_r_nm)):
                    tau = (t.tau_l_nm, t.tau_r_nm)
                else:
                    rejected, st.rejected_total = True, st.rejected_total + 1
            elif t.seq < k:
                st.late_total += 1
        t_step = now_ns()
        flags_next = 0
        if safe:
            robot.brake(h_s)
            st.prev_applied_wheel_nm[:] = (0.0, 0.0)
        else:
            if tau is None:
                miss_run, st.misses_total = miss_run + 1, st.misses_total + 1
                flags_next = PREV_MISSED | (PREV_REJECTED if rejected else 0)
                tau = last_good  # the hold policy
            else:
                miss_run, last_good = 0, tau
            robot.step(h_s, tau)
            st.prev_applied_wheel_nm[:] = tau
            safe = miss_run >= WATCHDOG_TICKS
        st.prev_step_ns = now_ns() - t_step
        k += 1
        if k % (HEARTBEAT_PERIOD_NS // h_ns) == 0:
            status.last_seq = k
            beat(PHASE_SAFE_STOP if safe else RUNNING)
    status.last_seq = k
    beat(DONE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
