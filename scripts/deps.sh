#!/usr/bin/env bash
# Installs what the build needs beyond the Rust toolchain: pkg-config, SQLite's library (the run
# index) and libclang
# (bindgen, run by iceoryx2's build for its OS bindings and by the fmi crate's for FMU import). With --tests (scripts/test.sh, CI) also what only the
# tests use: iproute2 and util-linux (the two-machines tests: ip netns, unshare), Slurm and munge
# (the cluster test), Chromium (the pages' test, headless), iceoryx2's Python binding, the MCAP
# Python reader, junitparser, FMPy and pythonfmu (the FMU tests' independent importer, validator
# and exporter), and gdb (the stacks of a test's command that ran past its bound). Idempotent; needs root (or sudo) only when something is missing. cyclictest
# (rt-tests) is optional and only used by `supervisor bench`.
set -euo pipefail
# --tests: also what only the test suite uses (scripts/test.sh and CI pass it; main.sh does not)
# --cluster: only the cross toolchain of the cluster build (scripts/cluster-build.sh); --tests
# includes it (the cluster binary's test)
tests=0
cluster=0
[ "${1:-}" = "--tests" ] && tests=1 && cluster=1
[ "${1:-}" = "--cluster" ] && cluster=1
need=()
command -v pkg-config >/dev/null 2>&1 || need+=(pkg-config)
# the run index: rusqlite links the system's SQLite (no C build of a bundled copy)
pkg-config --exists sqlite3 2>/dev/null || need+=(libsqlite3-dev)
# bindgen loads libclang: iceoryx2-pal-os-api's build (every binary) and fmi-sys's (FMU import)
dpkg -s libclang-dev >/dev/null 2>&1 || need+=(libclang-dev)
if [ "$tests" = 1 ]; then
  # the two-machines tests: network namespaces and veth pairs (ip), private mounts (unshare)
  command -v ip >/dev/null 2>&1 || need+=(iproute2)
  command -v unshare >/dev/null 2>&1 || need+=(util-linux)
  # the cluster test: a one-node Slurm (scripts/slurm/local-cluster.sh), without systemd
  command -v slurmctld >/dev/null 2>&1 || need+=(slurmctld)
  command -v slurmd >/dev/null 2>&1 || need+=(slurmd)
  command -v sbatch >/dev/null 2>&1 || need+=(slurm-client)
  command -v munged >/dev/null 2>&1 || need+=(munge)
  # the pages' test: report.html and suite.html opened by a real browser, headless, offline
  command -v chromium >/dev/null 2>&1 || need+=(chromium)
  # a test's command that runs past its bound (tests/src/bounded.rs) is reported with its stacks
  command -v gdb >/dev/null 2>&1 || need+=(gdb)
fi
# the cluster build's venv (below)
if [ "$cluster" = 1 ]; then
  python3 -c "import ensurepip" >/dev/null 2>&1 || need+=(python3-venv)
fi
if [ ${#need[@]} -gt 0 ]; then
  # one line of what and why; apt's own output goes to a log, shown in full only on a failure
  log="${TMPDIR:-/tmp}/wmr-hil-deps-apt.log"
  echo "deps: installing ${need[*]} (Debian packages: the build's C libraries and libclang$([ "$tests" = 1 ] && echo ', and what the tests run'); apt's output in $log)"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  if ! { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" </dev/null; } >"$log" 2>&1; then
    cat "$log" >&2
    echo "deps: apt-get failed (its output above, and in $log)" >&2
    exit 1
  fi
fi
if [ "$tests" = 1 ]; then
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
  # the FMU tests: FMPy validates the exported FMUs and closes their loop; pythonfmu builds a
  # controller FMU with a tool that is not ours
  if ! python3 -c "import fmpy" >/dev/null 2>&1; then
    echo "deps: installing FMPy (pip install fmpy==0.3.32)"
    python3 -m pip install --quiet "fmpy==0.3.32" </dev/null
  fi
  if ! python3 -c "import pythonfmu" >/dev/null 2>&1; then
    echo "deps: installing pythonfmu (pip install pythonfmu==0.7.0)"
    python3 -m pip install --quiet "pythonfmu==0.7.0" </dev/null
  fi
fi
if [ "$cluster" = 1 ]; then
  # the cluster build links against glibc 2.28 through zig (PyPI's ziglang) driven by
  # cargo-zigbuild, both pinned, in a venv of their own (WMR_ZIG_VENV)
  venv="${WMR_ZIG_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/wmr-hil/zig}"
  if ! "$venv/bin/cargo-zigbuild" --version >/dev/null 2>&1 || ! "$venv/bin/python3" -m ziglang version >/dev/null 2>&1; then
    echo "deps: installing the cluster build's cross linker (pip install cargo-zigbuild==0.24.0 ziglang==0.13.0 into $venv)"
    python3 -m venv "$venv"
    "$venv/bin/python3" -m pip install --quiet "cargo-zigbuild==0.24.0" "ziglang==0.13.0" </dev/null
  fi
fi
command -v cargo >/dev/null 2>&1 || { echo "deps: cargo not found: install the Rust toolchain (rustup)" >&2; exit 1; }
