#!/usr/bin/env bash
# The sweep's merge, after every array task succeeded (--dependency=afterok:ARRAY): the table and
# the JSON one unsharded sweep gives; a missing or doubled shard is refused, naming it.
#SBATCH --job-name=wmr-sweep-merge
#SBATCH --time=00:30:00
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?}"
"$WMR_BIN/supervisor" sweep-merge "$WMR_OUT"/sweep-shard-*.json --json > "$WMR_OUT/sweep.json.tmp"
"$WMR_BIN/supervisor" sweep-merge "$WMR_OUT"/sweep-shard-*.json > "$WMR_OUT/sweep.txt.tmp"
mv "$WMR_OUT/sweep.json.tmp" "$WMR_OUT/sweep.json"
mv "$WMR_OUT/sweep.txt.tmp" "$WMR_OUT/sweep.txt"
