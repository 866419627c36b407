#!/usr/bin/env python3
"""A minimal wmr-hil plant in Python, written from docs/contract.md with iceoryx2's official
Python binding (pip install iceoryx2==0.10.0).

It speaks the plant side of the contract: READY beats until START, state k at t_k on an absolute
clock, tau_k taken at t_k + D, late and invalid torques, the hold miss policy, its own watchdog,
SAFE_STOP with braking to rest, STOP (braking to rest, then the FINAL state), status heartbeats. The robot is a
kinematic model of the tracking point T with first-order speed dynamics (no slip, no skid):
enough to close the loop and to pass `supervisor conform`.

    python3 examples/python/plant.py --run-id demo --scenario scenarios/u-shape.toml

`--bug final-seq-1e12` makes it send, at tick 50, a state with FINAL and seq = 10^12: the rig must
catch that (exit 6, report written, shared memory cleaned).
"""

import argparse
import math
import os
import signal
import tomllib

from wmr_contract import (AT_REST, BRAKE_ALPHA_RADPS2, BRAKE_DECEL_MPS2, CONTRACT_VERSION, DONE, FINAL, INJECT,
                          INJECT_REFUSED, PHASE_SAFE_STOP, PREV_MISSED, PREV_REJECTED, READY, ROLE_PLANT, RUNNING,
                          SAFE_STOP, SAFE_STOP_CMD, START, START_MAX_LEAD_NS, STOP, STOP_BRAKE_MAX_NS, STOPPED,
                          STOPPING, WATCHDOG_TICKS,
                          HEARTBEAT_PERIOD_NS, READY_BEAT_NS, Command, Services, State, Status, Torque, now_ns,
                          sleep_until)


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

    svc = Services(a.run_id, "plant")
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
    stop_k, stop_in_safe = None, False  # a stop brakes to rest before FINAL (not in a safe-stop)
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
        if stopped and stop_k is None and k < ticks:
            stop_k, stop_in_safe = k, safe
        at_rest = robot.u == 0.0 and robot.r == 0.0
        stop_done = stop_k is not None and (stop_in_safe or at_rest or (k - stop_k) * h_ns >= STOP_BRAKE_MAX_NS)
        last = k >= ticks or stop_done
        if last:
            st.flags |= FINAL | (STOPPED if stop_k is not None and k < ticks else 0)
        elif stop_k is not None:
            st.flags |= STOPPING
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
            if safe or stop_k is not None:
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
        if safe or stop_k is not None:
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
