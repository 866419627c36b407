#!/usr/bin/env bash
# Fuzzes every parser of outside input for SECONDS each (default 60) with cargo-fuzz (libFuzzer,
# nightly Rust): scenario and bridge TOML, inject specs, SLCAN lines, CAN Simple frames, the
# gateway's envelope and order check, the contract's message checks, and a run folder read back
# (fuzz/targets.rs). Each starts from fuzz/seeds/<target>/ and works in target/fuzz-corpus/
# (never committed). A crash or a hang (-timeout=10 s) is saved as fuzz/artifacts/<target>/…;
# after the fix, copy it into fuzz/regressions/<target>/ so the stable suite replays it
# (tests/tests/fuzz_regressions.rs). Prints, per target, the executions, their rate and the
# outcome; exits 1 if any target found something. A single allocation may reach 4 200 MB: a
# damaged string length (a u32) in an MCAP record makes the mcap crate's parser reserve up to
# 4 GiB it never touches before its short read fails (fuzz/README.md, "Known").
#
#     scripts/fuzz.sh [SECONDS] [TARGET...]
set -uo pipefail
cd "$(dirname "$0")/.."
secs="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(scenario_toml bridge_toml inject_spec slcan cansimple gateway_envelope contract_checks run_folder)
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
rustup toolchain list | grep -q nightly || { echo "fuzz: needs the nightly toolchain (rustup toolchain install nightly)" >&2; exit 2; }
found=0
printf '%-18s %8s %12s %10s  %s\n' target seconds executions "exec/s" outcome
for t in "${targets[@]}"; do
  corpus="target/fuzz-corpus/$t"
  mkdir -p "$corpus"
  log="target/fuzz-corpus/$t.log"
  cargo +nightly fuzz run --fuzz-dir fuzz "$t" "$corpus" "fuzz/seeds/$t" -- \
    -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=4200 -print_final_stats=1 >"$log" 2>&1
  rc=$?
  execs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  rate=$(grep -oE 'stat::average_exec_per_sec: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  if [ $rc -eq 0 ]; then outcome="nothing found"; else outcome="FOUND (exit $rc): see $log and fuzz/artifacts/$t/"; found=1; fi
  printf '%-18s %8s %12s %10s  %s\n' "$t" "$secs" "${execs:-?}" "${rate:-?}" "$outcome"
done
exit $found
