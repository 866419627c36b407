#!/usr/bin/env bash
# scripts/soak.sh [SECONDS] — a long real-time run of the rig (default 3600 s), with the machine's
# floor measured over the same time.
#
# - The rig: U-shape, FPP-NFTSMC, 1 kHz, --rt, policy `warn` and no plant watchdog (a soak measures;
#   it does not stop at the first VM stall).
# - The floor: the bare periodic loop of `bench` at the plant's settings, on CPU 0 (the rig's loops
#   are on CPU 1), started with the rig and running as long.
#
# Prints the supervisor's RSS at 10 % and at 100 % of the run (VmRSS; VmHWM is the peak so far), the
# rig's deadline misses per minute beside the floor's periods late by more than D per minute, and
# both shares. Leaves the run folder and soak.json in runs/soak-<UTC time>/.
#
# WMR_BIN_DIR=DIR soaks the supervisor, plant-proc and controller-proc already in DIR (a copy of a
# release build), so the tree can be rebuilt while an hour-long soak runs.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-3600}
case "$SECS" in ''|*[!0-9]*) echo "soak.sh: SECONDS must be a whole number, got '$SECS'" >&2; exit 2;; esac
if [ -n "${WMR_BIN_DIR:-}" ]; then
  S=$WMR_BIN_DIR/supervisor
  [ -x "$S" ] || { echo "soak.sh: no supervisor in WMR_BIN_DIR=$WMR_BIN_DIR" >&2; exit 2; }
else
  cargo build --release --workspace --bins >/dev/null
  S=./target/release/supervisor
fi
OUT=runs/soak-$(date -u +%Y%m%dT%H%M%SZ)
mkdir -p "$OUT"
D_NS=500000
TICKS=$((SECS * 1000))

"$S" floor --ticks "$TICKS" --period-ns 1000000 --warmup-ticks 1000 --priority 80 --rt --cpu 0 \
  --deadline-ns "$D_NS" --out "$OUT/floor.hist" > "$OUT/floor.json" &
FLOOR=$!
"$S" run --scenario scenarios/u-shape.toml --duration "$SECS" --rt --miss-policy warn \
  --plant-watchdog-ticks 1000000000 --no-plots --json --out "$OUT/rig" > "$OUT/report.json" 2> "$OUT/supervisor.err" &
RIG=$!
trap 'kill $RIG $FLOOR 2>/dev/null || true' INT TERM

rss() { awk '/^VmRSS|^VmHWM/ {printf "%s %s kB  ", $1, $2}' "/proc/$RIG/status" 2>/dev/null; }
sleep $((SECS / 10 + 1))
RSS10=$(rss)
LAST=""
while kill -0 "$RIG" 2>/dev/null; do
  NOW=$(rss)
  [ -n "$NOW" ] && LAST=$NOW
  sleep 1
done
set +e
wait "$RIG"; RIG_RC=$?
wait "$FLOOR"
set -e

python3 - "$OUT" "$SECS" "$RSS10" "$LAST" "$RIG_RC" <<'EOF'
import json, sys
out, secs, rss10, rss100, rc = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], int(sys.argv[5])
rep = json.load(open(f"{out}/report.json"))
floor = json.load(open(f"{out}/floor.json"))
per_s = rep["timing"]["deadline_misses"]["per_second"]
rig_min = [sum(per_s[i:i + 60]) for i in range(0, len(per_s), 60)]
fl_min = floor["late_per_minute"]
cycles = rep["timing"]["cycles"]
misses = rep["timing"]["deadline_misses"]["total"]
print(f"soak: {secs} s, outcome {rep['outcome']} (exit {rc}), {cycles} cycles, run folder {out}/rig")
print(f"supervisor RSS at 10 %:  {rss10}")
print(f"supervisor RSS at 100 %: {rss100}")
print(f"{'minute':>6} {'rig misses':>11} {'floor > D':>10}")
for i in range(max(len(rig_min), len(fl_min))):
    r = rig_min[i] if i < len(rig_min) else 0
    f = fl_min[i] if i < len(fl_min) else 0
    print(f"{i:>6} {r:>11} {f:>10}")
print(f"rig miss rate {misses / max(cycles, 1):.2e}, floor share late > D {floor['share']:.2e}")
json.dump({"seconds": secs, "rss_at_10_percent": rss10, "rss_at_100_percent": rss100,
           "rig_misses_per_minute": rig_min, "floor_late_per_minute": fl_min,
           "rig_miss_rate": misses / max(cycles, 1), "floor_share": floor["share"],
           "outcome": rep["outcome"], "recording": rep.get("recording")},
          open(f"{out}/soak.json", "w"), indent=2)
EOF
