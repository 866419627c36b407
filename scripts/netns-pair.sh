#!/usr/bin/env bash
# scripts/netns-pair.sh [--rt] [--insecure-plaintext] -- SUPERVISOR_RUN_ARGS...
#
# The rig as two machines on one box: the plant side (supervisor, plant-proc, wmr-gateway) and
# the controller side (wmr-gateway, controller-proc) each in its own network namespace and its
# own mount namespace with a private /dev/shm and /tmp, joined only by a veth pair
# (10.203.0.1 ↔ 10.203.0.2). Makes the pair's credentials (`wmr-gateway certs`, the plant side
# named 10.203.0.1) in the run folder, runs one `supervisor run --remote-controller
# quic/10.203.0.1:7447 --link-certs …` with the arguments given, prints its report (JSON) on
# stdout, and removes the namespaces. Release build; root (ip netns, unshare). --rt runs
# controller-proc with the real-time profile and the controller-side gateway at SCHED_FIFO 70
# (pass --rt to the supervisor too). --insecure-plaintext: plain TCP instead (to measure what
# TLS costs).
set -euo pipefail
cd "$(dirname "$0")/.."
CRT=""; GRT=""; PLAIN=""
while [ $# -gt 0 ]; do
  case "$1" in
    --rt) CRT="--rt"; GRT="--rt-priority 70"; shift ;;
    --insecure-plaintext) PLAIN=1; shift ;;
    --) shift; break ;;
    *) break ;;
  esac
done
cargo build --release --workspace --bins >/dev/null
R=$PWD/target/release
ID=pair$$
A=wmrpa$$; B=wmrpb$$
OUT=$PWD/runs/pair-$(date -u +%Y%m%dT%H%M%SZ)
mkdir -p "$OUT"
if [ -n "$PLAIN" ]; then
  EP=tcp/10.203.0.1:7447; GSEC="--insecure-plaintext"; SSEC="--insecure-plaintext"
else
  "$R/wmr-gateway" certs --out "$OUT/certs" --plant-host 10.203.0.1 --days 1 >/dev/null
  EP=quic/10.203.0.1:7447; GSEC="--certs $OUT/certs"; SSEC="--link-certs $OUT/certs"
fi
# every process left in either namespace goes with it (a process outlives a deleted namespace)
cleanup() {
  for ns in "$A" "$B"; do
    ip netns pids "$ns" 2>/dev/null | xargs -r kill -9 2>/dev/null || true
    ip netns del "$ns" 2>/dev/null || true
  done
}
trap cleanup EXIT
ip netns add "$A"; ip netns add "$B"
ip link add "va$$" type veth peer name "vb$$"
ip link set "va$$" netns "$A"; ip link set "vb$$" netns "$B"
ip -n "$A" addr add 10.203.0.1/30 dev "va$$"; ip -n "$A" link set "va$$" up; ip -n "$A" link set lo up
ip -n "$B" addr add 10.203.0.2/30 dev "vb$$"; ip -n "$B" link set "vb$$" up; ip -n "$B" link set lo up
# the tree may live under /tmp: hold it at /mnt of the private namespace while /tmp is replaced
PRIV="mkdir -p /mnt && mount --bind '$PWD' /mnt && mount -t tmpfs tmpfs /dev/shm && mount -t tmpfs tmpfs /tmp && mkdir -p '$PWD' && mount --bind /mnt '$PWD' && cd '$PWD'"
ip netns exec "$B" unshare -m --propagation private sh -c "$PRIV && ($R/wmr-gateway --run-id $ID --side controller --connect $EP $GSEC $GRT > $OUT/gateway-controller.out 2> $OUT/gateway-controller.err &) && exec $R/controller-proc --run-id $ID --scenario scenarios/u-shape.toml --controller fpp-nftsmc $CRT" 2> "$OUT/controller.err" &
CPID=$!
set +e
ip netns exec "$A" unshare -m --propagation private sh -c "$PRIV && exec $R/supervisor run --run-id $ID --remote-controller $EP $SSEC --no-plots --json --out $OUT/run $*" 2> "$OUT/supervisor.err"
RC=$?
# the controller side ends on the run's FINAL or STOP; after a lost link neither reaches it, so
# it gets 10 s, then its namespace is emptied (the trap)
for _ in $(seq 100); do kill -0 "$CPID" 2>/dev/null || break; sleep 0.1; done
wait "$CPID" 2>/dev/null || true
echo "netns-pair: supervisor exit $RC; run folder $OUT/run" >&2
exit $RC
