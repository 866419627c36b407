#!/usr/bin/env bash
# The drive bridge end to end, on this machine: drive-sim (an SLCAN adapter with four emulated
# ODrive axes on pseudo-terminals, driving the WMR plant), drive-bridge (the rig's plant, speaking
# CAN Simple to them), and `supervisor run --attach` with FPP-NFTSMC on the U-shape scenario. Ends
# in the usual report; drive-sim's truth (the robot as simulated, beside what odometry reports) is
# written into the run folder as truth.csv. Extra arguments go to `supervisor run`.
# WMR_ODRIVE_FIRMWARE=0.5.6 runs it with drives of firmware 0.5.6 (ODrive v3.6) instead of the
# example config's 0.6 (S1, Pro, Micro).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo build --release --workspace --bins
B=./target/release
id="odrive$$"
# a folder of this run's own: its config's devices (drive-sim's pseudo-terminal links) there, so
# two users of one machine never share /tmp/wmr-odrive; removed, links and all, on every exit
work=$(mktemp -d "${TMPDIR:-/tmp}/wmr-odrive-demo.XXXXXX")
cleanup() {
  [ -n "${bridge:-}" ] && kill "$bridge" 2>/dev/null || true
  [ -n "${sim:-}" ] && kill "$sim" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
cfg="$work/bridge.toml"
sed -e "s|/tmp/wmr-odrive/|$work/|" examples/odrive/bridge.toml >"$cfg"
if [ "${WMR_ODRIVE_FIRMWARE:-0.6}" = "0.5.6" ]; then
  # 0.5.6 has none of 0.6's cyclic telemetry messages: those lines go
  sed -i -e 's/^firmware = "0.6"/firmware = "0.5.6"/' -e '/0.6 only/d' "$cfg"
fi
$B/drive-sim --rt --scenario scenarios/u-shape.toml --config "$cfg" --truth "$work/truth.csv" >"$work/sim.log" &
sim=$!
until grep -q "drive-sim: ready" "$work/sim.log"; do
  kill -0 "$sim" 2>/dev/null || { cat "$work/sim.log"; echo "odrive-demo: drive-sim ended" >&2; exit 5; }
  sleep 0.05
done
cat "$work/sim.log"
$B/drive-bridge --rt --run-id "$id" --scenario scenarios/u-shape.toml --config "$cfg" &
bridge=$!
out="${WMR_RUN_DIR:-runs/$(date -u +%Y%m%dT%H%M%SZ)-$id}"   # WMR_RUN_DIR=DIR to choose it
set +e
$B/supervisor run --attach --run-id "$id" --scenario scenarios/u-shape.toml --controller fpp-nftsmc \
  --rt --escalate-after 50 --out "$out" "$@"
code=$?
set -e
# the bridge ends on the supervisor's STOP; one that never saw START (the supervisor failed
# before it) is told to end
for _ in $(seq 30); do kill -0 "$bridge" 2>/dev/null || break; sleep 0.1; done
kill "$bridge" 2>/dev/null || true
wait "$bridge" 2>/dev/null || true
bridge=""
kill "$sim" 2>/dev/null || true
wait "$sim" 2>/dev/null || true
sim=""
cp "$work/truth.csv" "$out/truth.csv" 2>/dev/null || true
echo "odrive-demo: drive-sim's truth in $out/truth.csv"
exit $code
