#!/usr/bin/env bash
# One array task of a sharded SIL suite: task I of N runs `supervisor test SUITE --mode sil
# --shard I/N` into its own folder under the shared one; `suite-merge.sbatch` merges. A failed
# criterion is a verdict, not a failed task: the task fails only when it wrote no shard.json.
# Environment: WMR_BIN, WMR_OUT (as sweep.sbatch), WMR_SUITE (the suite file, on every node).
#SBATCH --job-name=wmr-suite
#SBATCH --cpus-per-task=1
#SBATCH --time=02:00:00
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?} ${WMR_SUITE:?}"
n=${SLURM_ARRAY_TASK_COUNT:?submit as an array job (--array=0-N-1)}
i=${SLURM_ARRAY_TASK_ID:?}
dir="$WMR_OUT/suite-shard-$i"
rm -rf "$dir" # a rerun of this task starts clean
# no run index from a shard (test-merge registers the suite once); never one on NFS, where SQLite's
# WAL does not work
export WMR_RUN_INDEX=
code=0
"$WMR_BIN/supervisor" test "$WMR_SUITE" --mode sil --shard "$i/$n" --out "$dir" \
  --run-id-prefix "sl${SLURM_ARRAY_JOB_ID:-0}-$i" > "$dir.txt" 2> "$dir.log" || code=$?
[ -f "$dir/shard.json" ] || { cat "$dir.log" >&2; exit "${code:-1}"; }
