#!/usr/bin/env bash
# One array task of a sharded sweep: task I of N runs `supervisor sweep ... --shard I/N` and
# writes its poses to the shared folder; `sweep-merge.sbatch` (afterok on the array) merges.
# Submit with scripts/slurm/submit.sh (docs/cluster.md). Environment (sbatch --export):
#   WMR_BIN         the folder of the supervisor binary, the same path on every node
#   WMR_OUT         a folder every node writes to (NFS, Lustre, …)
#   and the sweep's arguments as submit.sh wrote them, one word each (NUL-separated, so a path
#   with a space stays one word), in $WMR_OUT/sweep.args; or, for a task submitted by hand,
#   WMR_SWEEP_ARGS="--scenario S --samples 10000 --seed 1 …" (split at spaces)
# A default time limit (sbatch's --time, or WMR_SBATCH="--time=…" at submit, overrides it).
#SBATCH --job-name=wmr-sweep
#SBATCH --cpus-per-task=1
#SBATCH --time=02:00:00
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?}"
if [ -f "$WMR_OUT/sweep.args" ]; then
  mapfile -d '' -t args < "$WMR_OUT/sweep.args"
else
  : "${WMR_SWEEP_ARGS:?no sweep arguments: neither WMR_OUT/sweep.args (submit.sh) nor WMR_SWEEP_ARGS}"
  # shellcheck disable=SC2206  # a hand-submitted task's words, split at spaces
  args=($WMR_SWEEP_ARGS)
fi
n=${SLURM_ARRAY_TASK_COUNT:?submit as an array job (--array=0-N-1)}
i=${SLURM_ARRAY_TASK_ID:?}
part="$WMR_OUT/sweep-shard-$i.json"
# written whole or not at all: a rerun of the task replaces it, a failed one leaves none
"$WMR_BIN/supervisor" sweep "${args[@]}" --shard "$i/$n" > "$part.tmp"
mv "$part.tmp" "$part"
