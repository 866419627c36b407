#!/usr/bin/env bash
# The supervisor for Slurm nodes (docs/cluster.md): built against glibc 2.28 (RHEL/Rocky 8; 9,
# Debian 10 and up, Ubuntu 20.04 and up have newer ones) with zig as the linker (cargo-zigbuild),
# SQLite compiled in and no live view, so it needs no shared library beyond glibc's own. It
# serves what the nodes run: `test --mode sil`, `sweep`, `simulate`, the merges and the index;
# the rig (plant-proc, controller-proc) is not part of it.
#   scripts/cluster-build.sh          → target/x86_64-unknown-linux-gnu/cluster/supervisor
# Prints the binary's path and the highest glibc symbol version it needs.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh --cluster
venv="${WMR_ZIG_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/wmr-hil/zig}"
# cargo-zigbuild finds zig as `python3 -m ziglang` of the venv
PATH="$venv/bin:$PATH" cargo zigbuild -p supervisor --no-default-features --features cluster \
  --target x86_64-unknown-linux-gnu.2.28 --profile cluster
out="${CARGO_TARGET_DIR:-target}/x86_64-unknown-linux-gnu/cluster/supervisor"
[ -x "$out" ] || { echo "cluster-build: no $out after the build" >&2; exit 1; }
glibc=$(objdump -T "$out" | grep -o 'GLIBC_[0-9.]*' | sort -uV | tail -1)
echo "cluster-build: $out (needs $glibc at most; submit with WMR_BIN=$(cd "$(dirname "$out")" && pwd))"
