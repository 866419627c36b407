#!/usr/bin/env bash
# The main job: a real three-process, real-time run of the U-shape scenario with FPP-NFTSMC at
# 1 kHz over iceoryx2, ending in a report (printed, and written with trace and plots to runs/).
# Extra arguments go to `supervisor run` (e.g. --duration 60, --controller smc, --json); one of
# --scenario, --controller, --escalate-after among them replaces the default below.
#
# --escalate-after 50: this shared VM stalls for 5-50 ms now and then (cyclictest sees it too);
# with the default of 5 consecutive misses such a stall fails the run by design. 50 rides out the
# VM's stalls while a lost controller is still safe-stopped at once by the watchdog. On a real
# target (PREEMPT_RT, isolated CPUs) pass `--escalate-after 5` (the scenario's default).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
# only what this run starts: the supervisor and its two children (not the gateway, the bridge or
# the drive emulator, whose dependencies are most of the workspace's build); without FMU import
# (the fmi crate's bindgen build) and without the live view's WebSocket server (tokio,
# tungstenite) unless --live is among the arguments
features=()
for a in "$@"; do
  [[ "$a" == "--live" || "$a" == "--live="* ]] && features=(--features supervisor/live-view)
done
cargo build --release -p supervisor -p plant-proc -p controller-proc --no-default-features "${features[@]}"
# the defaults below, each replaced by the same option among the user's arguments (a repeated
# option is refused by the supervisor, so a default is only added when the user gave none)
declare -A defaults=([--scenario]=scenarios/u-shape.toml [--controller]=fpp-nftsmc [--escalate-after]=50)
args=()
for opt in --scenario --controller --escalate-after; do
  given=0
  for a in "$@"; do
    [[ "$a" == "$opt" || "$a" == "$opt="* ]] && given=1
  done
  [[ $given == 0 ]] && args+=("$opt" "${defaults[$opt]}")
done
rt=(--rt)
for a in "$@"; do [[ "$a" == "--rt" ]] && rt=(); done
exec ./target/release/supervisor run "${args[@]}" "${rt[@]}" "$@"
