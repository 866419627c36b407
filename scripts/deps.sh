#!/usr/bin/env bash
# Installs what the build needs beyond the Rust toolchain: pkg-config and fontconfig/freetype
# headers (plotters draws its PNG text through them), iproute2 and util-linux (the two-machines
# tests: ip netns, unshare), Slurm and munge (the cluster test), iceoryx2's Python binding, the
# MCAP Python reader and junitparser, SQLite's library (the run index) and Chromium (the
# pages' test, in a headless browser). Idempotent; needs root (or sudo) only when
# something is missing. cyclictest (rt-tests) is optional and only used by `supervisor bench`.
set -euo pipefail
need=()
command -v pkg-config >/dev/null 2>&1 || need+=(pkg-config)
pkg-config --exists fontconfig 2>/dev/null || need+=(libfontconfig1-dev)
pkg-config --exists freetype2 2>/dev/null || need+=(libfreetype-dev)
# the two-machines tests: network namespaces and veth pairs (ip), private mounts (unshare)
command -v ip >/dev/null 2>&1 || need+=(iproute2)
command -v unshare >/dev/null 2>&1 || need+=(util-linux)
# the cluster test: a one-node Slurm (scripts/slurm/local-cluster.sh), without systemd
command -v slurmctld >/dev/null 2>&1 || need+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || need+=(slurmd)
command -v sbatch >/dev/null 2>&1 || need+=(slurm-client)
command -v munged >/dev/null 2>&1 || need+=(munge)
# the run index: rusqlite links the system's SQLite (no C build of a bundled copy)
pkg-config --exists sqlite3 2>/dev/null || need+=(libsqlite3-dev)
# the pages' test: report.html and suite.html opened by a real browser, headless, offline
command -v chromium >/dev/null 2>&1 || need+=(chromium)
if [ ${#need[@]} -gt 0 ]; then
  echo "deps: installing ${need[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" </dev/null
fi
# iceoryx2's Python binding, for the Python example plant and its test
if ! python3 -c "import iceoryx2" >/dev/null 2>&1; then
  echo "deps: installing the iceoryx2 Python binding (pip install iceoryx2==0.10.0)"
  python3 -m pip install --quiet "iceoryx2==0.10.0" </dev/null
fi
# the MCAP reference reader, the independent check of a recording cut by a killed supervisor
if ! python3 -c "import mcap" >/dev/null 2>&1; then
  echo "deps: installing the MCAP Python reader (pip install mcap==1.6.0)"
  python3 -m pip install --quiet "mcap==1.6.0" </dev/null
fi
# an independent JUnit reader, the check of `supervisor test --junit`
if ! python3 -c "import junitparser" >/dev/null 2>&1; then
  echo "deps: installing the JUnit reader (pip install junitparser==3.2.0)"
  python3 -m pip install --quiet "junitparser==3.2.0" </dev/null
fi
command -v cargo >/dev/null 2>&1 || { echo "deps: cargo not found: install the Rust toolchain (rustup)" >&2; exit 1; }
