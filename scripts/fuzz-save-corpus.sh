#!/usr/bin/env bash
# Keeps what a long fuzzing run grew, small: each TARGET's working corpus (target/fuzz-corpus/<t>,
# never committed) and its seeds, minimised by libFuzzer's set-cover merge (the fewest inputs that
# keep every coverage feature), packed as fuzz/corpus-min/<t>.tar.gz (sorted, no times or owners:
# the same inputs give the same bytes). `scripts/fuzz.sh` starts from it when its working corpus
# is empty (a fresh clone), so the next run begins where the last one ended. A pack over LIMIT_KB
# (default 300) is not written: the target's corpus stays out of the repository, and the script
# says so. Needs the fuzz targets built (`scripts/fuzz.sh` builds them).
#
#     scripts/fuzz-save-corpus.sh TARGET...
set -euo pipefail
cd "$(dirname "$0")/.."
limit_kb="${LIMIT_KB:-300}"
bin_dir="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release"
mkdir -p fuzz/corpus-min
for t in "$@"; do
  [ -x "$bin_dir/$t" ] || { echo "$t: not built ($bin_dir/$t): run scripts/fuzz.sh first" >&2; exit 2; }
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  mkdir -p "$work/min" "target/fuzz-corpus/$t"
  "$bin_dir/$t" -set_cover_merge=1 -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=4200 \
    "$work/min" "target/fuzz-corpus/$t" "fuzz/seeds/$t" >"$work/merge.log" 2>&1 \
    || { echo "$t: the merge failed:" >&2; tail -5 "$work/merge.log" >&2; exit 1; }
  n=$(find "$work/min" -type f | wc -l)
  bytes=$(find "$work/min" -type f -printf '%s\n' | awk '{s += $1} END {print s + 0}')
  tar --sort=name --mtime=@0 --owner=0 --group=0 --numeric-owner -C "$work/min" -cf - . | gzip -9n >"$work/pack.tar.gz"
  kb=$(( $(stat -c %s "$work/pack.tar.gz") / 1024 ))
  if [ "$kb" -le "$limit_kb" ]; then
    mv "$work/pack.tar.gz" "fuzz/corpus-min/$t.tar.gz"
    echo "$t: $n inputs, $bytes bytes, packed $kb kB: fuzz/corpus-min/$t.tar.gz"
  else
    echo "$t: $n inputs, $bytes bytes, packed $kb kB: over $limit_kb kB, not kept"
  fi
  rm -rf "$work"
  trap - EXIT
done
