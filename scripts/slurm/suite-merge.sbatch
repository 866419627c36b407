#!/usr/bin/env bash
# The suite's merge, after every array task wrote its shard (--dependency=afterok:ARRAY): the
# table, JUnit (suite.xml) and exit code one unsharded `supervisor test` gives.
#SBATCH --job-name=wmr-suite-merge
#SBATCH --time=00:30:00
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?}"
# the merged suite goes into a run index only where WMR_RUN_INDEX names one on the merge node's
# local disk (docs/cluster.md): by default none, never runs/index.sqlite under a shared folder
export WMR_RUN_INDEX="${WMR_RUN_INDEX-}"
code=0
"$WMR_BIN/supervisor" test-merge "$WMR_OUT"/suite-shard-*/ --junit "$WMR_OUT/suite.xml" > "$WMR_OUT/suite.txt.tmp" || code=$?
mv "$WMR_OUT/suite.txt.tmp" "$WMR_OUT/suite.txt"
echo "$code" > "$WMR_OUT/suite.exit"
exit "$code"
