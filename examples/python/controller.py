#!/usr/bin/env python3
"""A wmr-hil controller in Python, written from docs/contract.md with iceoryx2's official Python
binding (pip install iceoryx2==0.10.0): bring your own controller to the rig.

It speaks the controller side of the contract: READY beats until START, every state checked
before the law sees it (a state that breaks the contract is counted, reported in the status and
never answered), one torque per accepted state with that state's seq, FINAL and STOP end the run
and SAFE_STOP does not, status heartbeats, DONE at the end, and a plant silent for 10 s after
START ends it too. The law is the conventional SMC of SPEC §6 (eqs 49-50) on the scenario's
nominal model and reference:

    s = e2 + c e1,   a = xdd_d - c e2 - (D + mu) sign(s),   tau = M0(theta)^-1 a - Upsilon0

    python3 examples/python/controller.py --run-id demo --scenario scenarios/u-shape.toml

`--misbehave KIND` breaks one rule on purpose, for the rig and `supervisor conform --role
controller` to catch: `twice` (answers each state twice), `wrong-seq` (answers state k with
seq k+1), `nan-through` (no state checks: a NaN state is turned into a torque), `ignore-stop`
(goes on answering after STOP).
"""

import argparse
import math
import os
import signal
import tomllib

import iceoryx2 as iox2

from wmr_contract import (CONTRACT_VERSION, CONTROLLER_GIVE_UP_NS, DETAIL_PEER_VIOLATION, DISTURBANCE, DONE, FINAL,
                          HEADING_RAD, HEARTBEAT_PERIOD_NS, POSITION_M, READY, ROLE_CONTROLLER, RUNNING, SPEED_MPS,
                          START, STATE_FLAGS_KNOWN, STOP, STOPPED, YAW_RATE_RADPS, Command, Services, State, Status,
                          Torque, now_ns)

CONTROLLER_ID = 101  # Torque.controller_id: this controller's own number (controller-proc uses 1-4)
WAIT = iox2.Duration.from_millis(50)


class Reference:
    """The scenario's [trajectory]: lines and arcs walked on a trapezoidal speed profile."""

    def __init__(self, tr):
        self.pieces, x, y, h, s0 = [], tr["start_m"][0], tr["start_m"][1], tr.get("heading_rad", 0.0), 0.0
        for seg in tr["segment"]:
            if seg["kind"] == "line":
                length, kappa = seg["length_m"], 0.0
            else:
                ang = math.radians(seg["angle_deg"])
                length, kappa = seg["radius_m"] * abs(ang), math.copysign(1.0, ang) / seg["radius_m"]
            self.pieces.append((s0, x, y, h, kappa))
            (x, y), _ = self._geometry((s0, x, y, h, kappa), length)
            h, s0 = h + kappa * length, s0 + length
        self.total, self.t0, self.a = s0, tr.get("t_start_s", 0.0), tr["accel_mps2"]
        self.v = min(tr["speed_mps"], math.sqrt(self.a * s0))
        self.t_acc = self.v / self.a
        self.t_cruise = (s0 - self.v * self.t_acc) / self.v

    @staticmethod
    def _geometry(piece, sl):
        _, x0, y0, h0, kappa = piece
        h = h0 + kappa * sl
        if kappa == 0.0:
            pos = (x0 + math.cos(h) * sl, y0 + math.sin(h) * sl)
        else:
            pos = (x0 + (math.sin(h) - math.sin(h0)) / kappa, y0 + (math.cos(h0) - math.cos(h)) / kappa)
        return pos, h

    def at(self, t):
        """(position, velocity, acceleration) of the reference at t [s]."""
        tau, t1 = t - self.t0, self.t_acc
        t2, t3 = t1 + self.t_cruise, t1 + self.t_cruise + self.t_acc
        if tau <= 0.0:
            s, sd, sdd = 0.0, 0.0, 0.0
        elif tau < t1:
            s, sd, sdd = 0.5 * self.a * tau * tau, self.a * tau, self.a
        elif tau < t2:
            s, sd, sdd = 0.5 * self.a * t1 * t1 + self.v * (tau - t1), self.v, 0.0
        elif tau < t3:
            s, sd, sdd = self.total - 0.5 * self.a * (t3 - tau) ** 2, self.a * (t3 - tau), -self.a
        else:
            s, sd, sdd = self.total, 0.0, 0.0
        s = min(max(s, 0.0), self.total)
        piece = [p for p in self.pieces if s >= p[0]][-1]
        pos, h = self._geometry(piece, s - piece[0])
        tx, ty, kappa = math.cos(h), math.sin(h), piece[4]
        acc = (-ty * kappa * sd * sd + tx * sdd, tx * kappa * sd * sd + ty * sdd)
        return pos, (tx * sd, ty * sd), acc


class Smc:
    """SPEC §6 SMC on the nominal model of SPEC §1.4 (M0, Upsilon0 with the I_e -> I_z fix)."""

    def __init__(self, scn):
        p = {**scn["robot"], **scn.get("nominal", {})}
        g = scn.get("controller", {}).get("smc", {})
        self.c, self.k = g.get("c", 1.5), g.get("d_bar", 1.5) + g.get("mu", 0.1)
        ie = p["it_kgm2"] + p["n"] ** 2 * p["im_kgm2"]
        r2, l_at, nr, b = p["r_m"] ** 2, p["d_m"] + p["l_m"], p["n"] * p["r_m"], p["b_m"]
        self.l_at = l_at
        self.g_u = nr / (p["m_kg"] * r2 + 2 * ie)
        self.g_r = nr * b * l_at / (2 * b * b * ie + r2 * (p["iz_kgm2"] + p["m_kg"] * p["d_m"] ** 2))
        self.ups1 = -(p["l_m"] * p["m_kg"] * r2 + 2 * l_at * ie) / nr
        self.ups2 = (2 * b * b * ie + r2 * (p["iz_kgm2"] - p["m_kg"] * p["d_m"] * p["l_m"])) / (nr * b * l_at)

    def step(self, st, ref):
        (xd, yd), (vxd, vyd), (axd, ayd) = ref
        sigma, a = [], []
        for e1, e2, acc in ((st.x_m - xd, st.xdot_mps - vxd, axd), (st.y_m - yd, st.ydot_mps - vyd, ayd)):
            s = e2 + self.c * e1
            sigma.append(s)
            a.append(acc - self.c * e2 - self.k * ((s > 0) - (s < 0)))
        sn, cs = math.sin(st.theta_rad), math.cos(st.theta_rad)
        u0 = st.xdot_mps * cs + st.ydot_mps * sn
        r0 = (-st.xdot_mps * sn + st.ydot_mps * cs) / self.l_at
        tau_u = (cs * a[0] + sn * a[1]) / self.g_u - self.ups1 * r0 * r0
        tau_r = (-sn * a[0] + cs * a[1]) / self.g_r - self.ups2 * u0 * r0
        return (0.5 * (tau_u + tau_r), 0.5 * (tau_u - tau_r)), sigma


class Checks:
    """The contract's state checks a controller makes (docs/contract.md, "What a controller must
    do", rule 3): the timestamps' clock and a skipped tick are the supervisor's to judge."""

    def __init__(self, h_s, max_tau):
        self.h_s, self.max_tau, self.ticks, self.last, self.last_seq = h_s, max_tau * (1 + 1e-9), None, None, None

    def broken(self, s):
        """The first rule `s` breaks, or None."""
        n = self.ticks
        in_order = self.last_seq is None or s.seq > self.last_seq
        if n is not None and s.seq > n:
            return "state_seq_out_of_range"
        if in_order:
            self.last_seq = s.seq
        else:
            return "state_seq_backwards_or_duplicate"
        final = s.flags & FINAL != 0
        if n is not None and ((final and not (s.seq == n or (s.flags & STOPPED and s.seq < n))) or (s.seq == n and not final)):
            return "final_wrong_tick"
        reals = [s.t_s, s.x_m, s.y_m, s.xdot_mps, s.ydot_mps, s.theta_rad, s.u_mps, s.r_radps,
                 *s.disturbance, *s.prev_applied_wheel_nm]
        if not all(math.isfinite(v) for v in reals):
            return "state_nonfinite"
        if (max(abs(s.x_m), abs(s.y_m)) > POSITION_M or max(abs(s.xdot_mps), abs(s.ydot_mps), abs(s.u_mps)) > SPEED_MPS
                or abs(s.r_radps) > YAW_RATE_RADPS or abs(s.theta_rad) > HEADING_RAD
                or any(abs(d) > DISTURBANCE for d in s.disturbance)
                or any(abs(t) > self.max_tau for t in s.prev_applied_wheel_nm)):
            return "state_absurd"
        if abs(s.t_s - s.seq * self.h_s) > 1e-6:
            return "state_time_mismatch"
        if s.t_wake_ns > s.t_publish_ns or (self.last and s.t_publish_ns < self.last[0]):
            return "state_timestamp_backwards"
        if s.flags & ~STATE_FLAGS_KNOWN or s._pad != 0:
            return "state_unknown_flags"
        totals = (s.misses_total, s.rejected_total, s.late_total, s.saturated_total)
        if self.last and any(a < b for a, b in zip(totals, self.last[1])):
            return "state_counters_backwards"
        self.last = (s.t_publish_ns, totals)
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--misbehave", choices=["twice", "wrong-seq", "nan-through", "ignore-stop"],
                    help="break one rule of the contract on purpose")
    a = ap.parse_args()
    with open(a.scenario, "rb") as f:
        scn = tomllib.load(f)
    h_s = scn["sim"].get("step_s", 1e-3)
    stop = [False]
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__(0, True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    law, ref = Smc(scn), Reference(scn["trajectory"])
    checks = Checks(h_s, scn.get("rig", {}).get("max_torque_nm", 1000.0))

    svc = Services(a.run_id, "controller")
    status = Status(role=ROLE_CONTROLLER, pid=os.getpid(), contract_version=CONTRACT_VERSION)

    def beat(phase):
        status.phase, status.beat, status.t_ns = phase, status.beat + 1, now_ns()
        svc.status.send_copy(status)

    def send(seq, tau, sigma, t_receive):
        t = Torque(seq=seq, tau_l_nm=tau[0], tau_r_nm=tau[1], t_receive_ns=t_receive, t_send_ns=now_ns(),
                   controller_id=CONTROLLER_ID)
        t.sigma[:] = sigma
        svc.torque.send_copy(t)
        svc.torque_event.notify()

    beat(READY)
    answered = refused = 0
    last_beat = last_state = now_ns()
    ending = "interrupted"
    while not stop[0]:
        svc.state_event.timed_wait(WAIT)
        # commands first: START is known before the states it announces
        while (c := Services.take(svc.command, Command)) is not None:
            if c.kind == START and c.ticks > 0 and checks.ticks is None:
                checks.ticks = c.ticks
            elif c.kind == STOP and a.misbehave != "ignore-stop":
                ending = "stopped"
        if ending == "stopped":
            break
        now = now_ns()
        st = Services.take(svc.state, State)
        if st is not None:
            last_state = now
            why = None if a.misbehave == "nan-through" else checks.broken(st)
            if why is not None:
                refused += 1
                status.detail = DETAIL_PEER_VIOLATION
                print(f"controller.py: refused state {st.seq}: {why}", flush=True)
            elif st.flags & FINAL:
                ending = "final"
                break
            else:
                tau, sigma = law.step(st, ref.at(st.t_s))
                seq = st.seq + 1 if a.misbehave == "wrong-seq" else st.seq
                for _ in range(2 if a.misbehave == "twice" else 1):
                    send(seq, tau, sigma, now)
                answered += 1
                status.last_seq = st.seq
        if checks.ticks is not None and now - last_state > CONTROLLER_GIVE_UP_NS:
            ending = "plant silent"
            break
        if now - last_beat >= HEARTBEAT_PERIOD_NS:
            last_beat = now
            beat(RUNNING if answered else READY)
    beat(DONE)
    print(f"controller.py: {ending}: {answered} states answered, {refused} refused", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
