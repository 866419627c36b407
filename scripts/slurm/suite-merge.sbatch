#!/usr/bin/env bash
# The suite's merge, after every array task wrote its shard (--dependency=afterok:ARRAY): the
# table, JUnit (suite.xml) and exit code one unsharded `supervisor test` gives.
#SBATCH --job-name=wmr-suite-merge
set -euo pipefail
: "${WMR_BIN:?} ${WMR_OUT:?}"
code=0
"$WMR_BIN/supervisor" test-merge "$WMR_OUT"/suite-shard-*/ --junit "$WMR_OUT/suite.xml" > "$WMR_OUT/suite.txt.tmp" || code=$?
mv "$WMR_OUT/suite.txt.tmp" "$WMR_OUT/suite.txt"
echo "$code" > "$WMR_OUT/suite.exit"
exit "$code"
