#!/usr/bin/env bash
# The main job: a real three-process, real-time run of the U-shape scenario with FPP-NFTSMC at
# 1 kHz over iceoryx2, ending in a report (printed, and written with trace and plots to runs/).
# Extra arguments go to `supervisor run` (e.g. --duration 60, --controller smc, --json).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo build --release --workspace --bins
exec ./target/release/supervisor run --scenario scenarios/u-shape.toml --controller fpp-nftsmc --rt "$@"
