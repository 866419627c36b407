#!/usr/bin/env python3
"""Odometry against the truth for a drive-bridge run: RUN_DIR/trace.csv (what the bridge
published: odometry of T) beside RUN_DIR/truth.csv (drive-sim's plant), tick by tick.
Prints the drift |odometry - truth| of T at 1 s steps, its maximum, and the truth's tracking
error against the reference (max |e|/P per channel, inside the funnel when < 1)."""
import csv
import math
import sys

run = sys.argv[1]
trace = list(csv.DictReader(open(f"{run}/trace.csv")))
truth = [r for r in csv.DictReader(open(f"{run}/truth.csv")) if r["moving"] == "1"]
n = min(len(trace), len(truth))
worst, worst_t, ratio = 0.0, 0.0, 0.0
for i in range(n):
    o, t = trace[i], truth[i]
    d = math.hypot(float(o["X"]) - float(t["x_m"]), float(o["Y"]) - float(t["y_m"]))
    if d > worst:
        worst, worst_t = d, float(o["t"])
    p = float(o["P"])
    ratio = max(ratio, abs(float(t["x_m"]) - float(o["x_d"])) / p, abs(float(t["y_m"]) - float(o["y_d"])) / p)
    if i % 1000 == 0:
        print(f"t = {float(o['t']):6.1f} s  drift {d * 1e3:8.3f} mm")
print(f"ticks compared: {n}; max drift {worst * 1e3:.3f} mm at t = {worst_t:.3f} s; "
      f"final drift {d * 1e3:.3f} mm; truth max |e|/P = {ratio:.3f}")
