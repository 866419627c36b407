#!/usr/bin/env bash
# Fuzzes every parser of outside input for SECONDS each (default 60) with cargo-fuzz (libFuzzer,
# nightly Rust): scenario and bridge TOML, inject specs, SLCAN lines, CAN Simple frames, the
# gateway's envelope and order check, the contract's message checks, and a run folder read back
# (fuzz/targets.rs). Each starts from fuzz/seeds/<target>/ and works in target/fuzz-corpus/
# (never committed; a fresh one begins with fuzz/corpus-min/<target>.tar.gz where a long run kept
# its minimised corpus: scripts/fuzz-save-corpus.sh). A crash or a hang (-timeout=10 s) is saved
# as fuzz/artifacts/<target>/…; after the fix, copy it into fuzz/regressions/<target>/ so the
# stable suite replays it (tests/tests/fuzz_regressions.rs). Prints, per target, the executions,
# their rate and the outcome; exits 1 if any target found something. A single allocation may reach 4 200 MB: a
# damaged string length (a u32) in an MCAP record makes the mcap crate's parser reserve up to
# 4 GiB it never touches before its short read fails (fuzz/README.md, "Known").
#
# --cpu: SECONDS is the CPU time of each fuzzer process instead of its wall time (a run in the
# background, at a low priority, on a machine that is busy with other work, still gets its
# budget): the fuzzer is interrupted (SIGINT, its final stats printed) once its user + system
# time reaches SECONDS, read from /proc every 5 s. The table then also shows the wall time.
#
#     scripts/fuzz.sh [--cpu] [SECONDS] [TARGET...]
set -uo pipefail
cd "$(dirname "$0")/.."
cpu=0
[ "${1:-}" = "--cpu" ] && { cpu=1; shift; }
secs="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(scenario_toml bridge_toml inject_spec slcan cansimple gateway_envelope contract_checks run_folder)
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
rustup toolchain list | grep -q nightly || { echo "fuzz: needs the nightly toolchain (rustup toolchain install nightly)" >&2; exit 2; }
# every target, built once (with the sanitizer, as `cargo fuzz run` would), then run directly so
# that its process is the one measured and interrupted
cargo +nightly fuzz build --fuzz-dir fuzz || exit 2
bin_dir="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release"
tick=$(getconf CLK_TCK)
# the CPU seconds (user + system) of process $1 so far, from /proc/PID/stat fields 14 and 15
cpu_s() {
  local stat
  stat=$(cat "/proc/$1/stat" 2>/dev/null) || { echo 0; return; }
  set -- ${stat##*) }
  echo $(( (${12} + ${13}) / tick ))
}
found=0
printf '%-18s %8s %8s %12s %10s  %s\n' target cpu_s wall_s executions "exec/s" outcome
for t in "${targets[@]}"; do
  corpus="target/fuzz-corpus/$t"
  mkdir -p "$corpus" "fuzz/artifacts/$t"
  # a fresh clone starts where the last long run ended (scripts/fuzz-save-corpus.sh)
  if [ -f "fuzz/corpus-min/$t.tar.gz" ] && [ -z "$(ls -A "$corpus")" ]; then
    tar -xzf "fuzz/corpus-min/$t.tar.gz" -C "$corpus"
  fi
  log="target/fuzz-corpus/$t.log"
  wall_limit="$secs"
  # libFuzzer's hang alarm counts wall time: at a low priority on a busy machine a 56 ms input
  # was once reported as a 10 s hang, so a budget of CPU time gets a longer alarm
  hang_s=10
  [ $cpu = 1 ] && { wall_limit=$((secs * 1000)); hang_s=120; }
  start=$(date +%s)
  "$bin_dir/$t" -artifact_prefix="fuzz/artifacts/$t/" "$corpus" "fuzz/seeds/$t" \
    -max_total_time="$wall_limit" -timeout="$hang_s" -rss_limit_mb=2048 -malloc_limit_mb=4200 -print_final_stats=1 >"$log" 2>&1 &
  pid=$!
  used=0
  while kill -0 "$pid" 2>/dev/null; do
    used=$(cpu_s "$pid")
    if [ $cpu = 1 ] && [ "$used" -ge "$secs" ]; then kill -INT "$pid"; break; fi
    sleep 5
  done
  wait "$pid"
  rc=$?
  wall=$(( $(date +%s) - start ))
  execs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  rate=$(grep -oE 'stat::average_exec_per_sec: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  # 72: libFuzzer's exit code when interrupted (the CPU budget reached), its stats printed
  if [ $rc -eq 0 ] || { [ $cpu = 1 ] && [ $rc -eq 72 ]; }; then
    outcome="nothing found"
  else
    outcome="FOUND (exit $rc): see $log and fuzz/artifacts/$t/"
    found=1
  fi
  printf '%-18s %8s %8s %12s %10s  %s\n' "$t" "$used" "$wall" "${execs:-?}" "${rate:-?}" "$outcome"
done
exit $found
