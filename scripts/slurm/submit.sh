#!/usr/bin/env bash
# Submits a sharded sweep or SIL suite as a Slurm array job and its merge as a job that runs
# after every task succeeded; prints the two job ids (array, merge). docs/cluster.md.
#
#     scripts/slurm/submit.sh sweep N OUT -- --scenario scenarios/u-shape.toml --samples 10000
#     scripts/slurm/submit.sh suite N OUT suites/paper.toml
#
# WMR_BIN: the folder of the supervisor binary on the nodes (default: target/release here).
# Extra sbatch options (a partition, an account): WMR_SBATCH="--partition=short --account=lab".
set -euo pipefail
kind=${1:?usage: submit.sh sweep|suite N OUT ...}
n=${2:?N: the number of array tasks}
out=${3:?OUT: a folder every node writes to}
shift 3
here="$(cd "$(dirname "$0")" && pwd)"
bin=${WMR_BIN:-$(cd "$here/../.." && pwd)/target/release}
[ -x "$bin/supervisor" ] || { echo "submit: no $bin/supervisor (build it, or set WMR_BIN)" >&2; exit 2; }
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "submit: N = $n: a whole number ≥ 1" >&2; exit 2; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
# shellcheck disable=SC2086  # WMR_SBATCH is a list of words
case "$kind" in
  sweep)
    [ "${1:-}" = "--" ] && shift
    # the arguments as words, NUL-separated: a path with a space stays one word on the nodes
    printf '%s\0' "$@" > "$out/sweep.args"
    array=$(WMR_BIN="$bin" WMR_OUT="$out" sbatch --parsable ${WMR_SBATCH:-} \
      --export=ALL --array="0-$((n - 1))" --output="$out/%x-%a.out" "$here/sweep.sbatch")
    merge=$(WMR_BIN="$bin" WMR_OUT="$out" sbatch --parsable ${WMR_SBATCH:-} --export=ALL \
      --dependency="afterok:${array%%;*}" --output="$out/%x.out" "$here/sweep-merge.sbatch")
    ;;
  suite)
    suite=$(cd "$(dirname "${1:?the suite file}")" && pwd)/$(basename "$1")
    # the cluster runs SIL only: a case of another mode (lockstep, rt, bench: a rig) would not
    # run there, so a suite that has one is refused, by name, unless WMR_SUITE_SIL_ONLY=1 says
    # to run its sil part alone
    left=$("$bin/supervisor" test "$suite" --mode sil --dry-run 2>/dev/null | sed -n 's/^left out //p')
    if [ -n "$left" ] && [ "${WMR_SUITE_SIL_ONLY:-0}" != 1 ]; then
      echo "submit: $suite has case runs a cluster cannot run (it runs sil only; WMR_SUITE_SIL_ONLY=1 runs the sil part alone):" >&2
      echo "$left" | sed 's/^/  /' >&2
      exit 2
    fi
    array=$(WMR_BIN="$bin" WMR_OUT="$out" WMR_SUITE="$suite" sbatch --parsable ${WMR_SBATCH:-} \
      --export=ALL --array="0-$((n - 1))" --output="$out/%x-%a.out" "$here/suite.sbatch")
    merge=$(WMR_BIN="$bin" WMR_OUT="$out" sbatch --parsable ${WMR_SBATCH:-} --export=ALL \
      --dependency="afterok:${array%%;*}" --output="$out/%x.out" "$here/suite-merge.sbatch")
    ;;
  *) echo "usage: submit.sh sweep|suite N OUT ..." >&2; exit 2 ;;
esac
echo "${array%%;*} ${merge%%;*}"
