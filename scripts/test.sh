#!/usr/bin/env bash
# The whole test suite: unit and property tests of the control core, CLI tests, and the
# integration tests that start the real three-process rig. The rig tests need the binaries, so
# they are built first, in the same (debug) profile as the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/deps.sh
cargo build --workspace --bins --examples
cargo test --workspace
