#!/usr/bin/env python3
"""Closes the loop between an exported plant FMU and an exported controller FMU with FMPy's API
(an importer we did not write), tick by tick as `supervisor simulate` does: at t_k the plant's
outputs (what the controller measures and the scenario's reference) go to the controller, its
torques (feedthrough: computed from the inputs of t_k) to the plant, then both step [t_k, t_k + h].
Writes the trace as CSV: t_s, xd_m, yd_m, the state before the step, the torques applied.

    python3 examples/fmu/closed_loop.py wmr-plant.fmu wmr-fpp-nftsmc.fmu trace.csv [--ticks N]
"""
import argparse
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def open_fmu(path, name):
    md = read_model_description(path)
    where = extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return md, where, fmu, vr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("plant")
    ap.add_argument("controller")
    ap.add_argument("out")
    ap.add_argument("--ticks", type=int, default=None)
    a = ap.parse_args()
    pmd, pdir, plant, pv = open_fmu(a.plant, "plant")
    _, cdir, ctrl, cv = open_fmu(a.controller, "controller")
    h = pmd.defaultExperiment.stepSize and float(pmd.defaultExperiment.stepSize)
    stop = float(pmd.defaultExperiment.stopTime)
    # the simulator's tick count: duration / h, rounded
    n = a.ticks if a.ticks is not None else int(round(stop / h))
    for f in (plant, ctrl):
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
    measured = ["x_m", "y_m", "vx_mps", "vy_mps", "theta_rad", "xd_m", "yd_m", "vxd_mps", "vyd_mps", "axd_mps2",
                "ayd_mps2"]
    state = ["x_m", "y_m", "theta_rad", "u_mps", "r_radps"]
    with open(a.out, "w") as out:
        out.write("t_s,xd_m,yd_m,x_m,y_m,theta_rad,u_mps,r_radps,tau_l_nm,tau_r_nm\n")
        for k in range(n):
            t = k * h  # common::plant::tick_time: k as f64 * h
            y = plant.getReal([pv[m] for m in measured])
            z = plant.getReal([pv[s] for s in state])
            ctrl.setReal([cv[m] for m in measured], y)
            tau = ctrl.getReal([cv["tau_l_nm"], cv["tau_r_nm"]])
            plant.setReal([pv["tau_l_nm"], pv["tau_r_nm"]], tau)
            ctrl.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            plant.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            applied = plant.getReal([pv["tau_l_applied_nm"], pv["tau_r_applied_nm"]])
            row = [t, y[5], y[6]] + z + applied
            out.write(",".join(repr(float(v)) for v in row) + "\n")
    for f in (plant, ctrl):
        f.terminate()
        f.freeInstance()
    shutil.rmtree(pdir, ignore_errors=True)
    shutil.rmtree(cdir, ignore_errors=True)


if __name__ == "__main__":
    main()
