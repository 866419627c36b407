#!/usr/bin/env bash
# One array task of a sharded sweep: task I of N runs `supervisor sweep ... --shard I/N` and
# writes its poses to the shared folder; `sweep-merge.sbatch` (afterok on the array) merges.
# Submit with scripts/slurm/submit.sh (docs/cluster.md). Environment (sbatch --export):
#   WMR_BIN         the folder of the supervisor binary, the same path on every node
#   WMR_OUT         a folder every node writes to (NFS, Lustre, …)
#   WMR_SWEEP_ARGS  the sweep's arguments: "--scenario S --samples 10000 --seed 1 …"
#SBATCH --job-name=wmr-sweep
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?} ${WMR_SWEEP_ARGS:?}"
n=${SLURM_ARRAY_TASK_COUNT:?submit as an array job (--array=0-N-1)}
i=${SLURM_ARRAY_TASK_ID:?}
part="$WMR_OUT/sweep-shard-$i.json"
# written whole or not at all: a rerun of the task replaces it, a failed one leaves none
# shellcheck disable=SC2086  # the arguments are words
"$WMR_BIN/supervisor" sweep $WMR_SWEEP_ARGS --shard "$i/$n" > "$part.tmp"
mv "$part.tmp" "$part"
