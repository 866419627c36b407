#!/usr/bin/env python3
"""The largest difference per field between the FMPy master's trace (closed_loop.py) and
`supervisor simulate --out`'s trace CSV, tick by tick; prints JSON. Exit 1 if a field differs
by more than --tolerance (default 0: the same code, the same step, the same order of operations).

    python3 examples/fmu/compare.py fmpy.csv sim/trace-fpp-nftsmc.csv [--tolerance 1e-12]
"""
import argparse
import csv
import json
import sys

FIELDS = {"x_m": "X", "y_m": "Y", "theta_rad": "theta", "u_mps": "u", "r_radps": "r", "tau_l_nm": "tau_L",
          "tau_r_nm": "tau_R", "xd_m": "x_d", "yd_m": "y_d"}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmpy")
    ap.add_argument("simulate")
    ap.add_argument("--tolerance", type=float, default=0.0)
    a = ap.parse_args()
    ours = list(csv.DictReader(open(a.fmpy)))
    sim = list(csv.DictReader(open(a.simulate)))
    if len(ours) != len(sim):
        print(json.dumps({"error": f"{len(ours)} ticks against {len(sim)}"}))
        sys.exit(1)
    worst = {f: {"max_abs": 0.0, "at_t_s": None} for f in FIELDS}
    for o, s in zip(ours, sim):
        for f, g in FIELDS.items():
            d = abs(float(o[f]) - float(s[g]))
            if d > worst[f]["max_abs"] or worst[f]["at_t_s"] is None:
                worst[f] = {"max_abs": d, "at_t_s": float(o["t_s"])}
    over = {f: w for f, w in worst.items() if w["max_abs"] > a.tolerance}
    print(json.dumps({"ticks": len(ours), "max_abs_difference": worst, "over_tolerance": over}, indent=1))
    sys.exit(1 if over else 0)


if __name__ == "__main__":
    main()
