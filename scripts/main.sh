#!/usr/bin/env bash
# The main job: a real three-process, real-time run of the U-shape scenario with FPP-NFTSMC at
# 1 kHz over iceoryx2, ending in a report (printed, and written with trace and plots to runs/).
# Extra arguments go to `supervisor run` (e.g. --duration 60, --controller smc, --json).
#
# --escalate-after 50: this shared VM stalls for 5-50 ms now and then (cyclictest sees it too);
# with the default of 5 consecutive misses such a stall fails the run by design. 50 rides out the
# VM's stalls while a lost controller is still safe-stopped at once by the watchdog. On a real
# target (PREEMPT_RT, isolated CPUs) drop it and keep the default.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
# only what this run starts: the supervisor and its two children (not the gateway, the bridge or
# the drive emulator, whose dependencies are most of the workspace's build)
cargo build --release -p supervisor -p plant-proc -p controller-proc
exec ./target/release/supervisor run --scenario scenarios/u-shape.toml --controller fpp-nftsmc --rt \
  --escalate-after 50 "$@"
