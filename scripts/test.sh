#!/usr/bin/env bash
# The whole test suite: unit and property tests of the control core, CLI tests, and the
# integration tests that start the real three-process rig. The rig tests need the binaries, so
# they are built first, in the same (debug) profile as the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh --tests
# --lib: the FMU export cdylib (libfmu_export.so) beside the binaries, for `supervisor fmu export`
cargo build --workspace --bins --examples --lib
# the supervisor for cluster nodes (glibc 2.28): its own test and the Slurm test's nodes run it
scripts/cluster-build.sh
echo "test.sh: [${SECONDS} s] built; cargo test"
# the tests' own runs stay out of the user's run index (runs/index.sqlite); the tests of the
# index and the pages give each run an index of its own
export WMR_RUN_INDEX=
cargo test --workspace
