#!/usr/bin/env bash
# The main job over real, kernel-shaped links: the master in this network namespace, each
# renderer node in a namespace of its own, joined to the master by a veth pair whose two ends
# are shaped with tc netem (delay + rate), so every cluster link behaves like the paper's
# 100BASE-T (or whatever is asked) in both directions. The in-process alternative, which needs
# no root, is deploy/simulate.sh --link-rate R --link-latency-ms X (protocol/link_shaper.h).
# Needs root (ip netns, tc) and a built tree (deploy/simulate.sh builds one).
#
#   sudo deploy/netns-cluster.sh [--frames N] [--scale S] [--env-strategy S] [--env-res N]
#                                [--rate 100mbit] [--delay-ms 1] [--out DIR]
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck source=SCRIPTDIR/lib/cluster.sh
. "$ROOT/deploy/lib/cluster.sh"
FRAMES=10
SCALE=1
RATE=100mbit
DELAY_MS=1
OUT="$ROOT/out"
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
MASTER_ARGS=()
SUBNET=10.199 # node i: 10.199.i.2, its master end 10.199.i.1

while [ $# -gt 0 ]; do
    case "$1" in
        --frames) FRAMES="$2"; shift 2 ;;
        --scale) SCALE="$2"; shift 2 ;;
        --env-strategy) MASTER_ARGS+=(--env-strategy "$2"); shift 2 ;;
        --env-res) MASTER_ARGS+=(--env-res "$2"); shift 2 ;;
        --rate) RATE="$2"; shift 2 ;;
        --delay-ms) DELAY_MS="$2"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
        *) echo "netns-cluster.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ "$(id -u)" != 0 ]; then
    echo "netns-cluster.sh: needs root for ip netns and tc (run it with sudo); without root use" \
        "deploy/simulate.sh --link-rate R --link-latency-ms X" >&2
    exit 2
fi
for tool in ip tc; do
    command -v "$tool" >/dev/null || { echo "netns-cluster.sh: '$tool' not found (iproute2)" >&2; exit 2; }
done
MASTER_EXE="$BUILD/master/speculum-master"
NODE_EXE="$BUILD/renderer-node/speculum-node"
for exe in "$MASTER_EXE" "$NODE_EXE"; do
    [ -x "$exe" ] || { echo "netns-cluster.sh: $exe missing: build first (deploy/simulate.sh)" >&2; exit 2; }
done

# The paper's dome, listening on every address (the nodes come from their own namespaces), the
# secret named absolutely so the copied wall finds it.
WALL_SRC="$ROOT/deploy/config/paper-dome.toml"
cluster_secret netns-cluster.sh "$MASTER_EXE" "$WALL_SRC"
WORK=$(mktemp -d)
WALL="$WORK/wall.toml"
sed -e 's|^listen_address *=.*|listen_address = "0.0.0.0"|' \
    -e "s|^secret_file *=.*|secret_file = \"$SECRET_FILE\"|" "$WALL_SRC" > "$WALL"

NAMESPACES=()
# shellcheck disable=SC2317 # run by the EXIT trap
netns_cleanup() {
    cluster_cleanup
    # Deleting a namespace deletes its veth end, and with it the pair.
    for ns in "${NAMESPACES[@]}"; do ip netns delete "$ns" 2>/dev/null || true; done
    rm -rf "$WORK"
}
cluster_traps "netns-cluster.sh: interrupted, stopping the cluster"
trap netns_cleanup EXIT

for id in $(seq 0 $((NODES - 1))); do
    ns="speculum-n$id"
    ip netns add "$ns"
    NAMESPACES+=("$ns")
    ip link add "spc-m$id" type veth peer name "spc-n$id"
    ip link set "spc-n$id" netns "$ns"
    ip addr add "$SUBNET.$id.1/24" dev "spc-m$id"
    ip link set "spc-m$id" up
    ip netns exec "$ns" ip addr add "$SUBNET.$id.2/24" dev "spc-n$id"
    ip netns exec "$ns" ip link set "spc-n$id" up
    ip netns exec "$ns" ip link set lo up
    # Each end shapes what it sends: both directions of the link.
    tc qdisc add dev "spc-m$id" root netem delay "${DELAY_MS}ms" rate "$RATE"
    ip netns exec "$ns" tc qdisc add dev "spc-n$id" root netem delay "${DELAY_MS}ms" rate "$RATE"
done
echo "netns-cluster.sh: $NODES namespaces, links $RATE, ${DELAY_MS} ms one way"

mkdir -p "$OUT"
rm -f "$OUT/wall.png" "$OUT/eye-view.png"
if ! cluster_listen 100 "$MASTER_EXE" --wall "$WALL" --frames "$FRAMES" --scale "$SCALE" \
    --out "$OUT" --port 0 --port-file "$PORT_FILE" "${MASTER_ARGS[@]}"; then
    echo "netns-cluster.sh: the master did not start listening" >&2
    exit 1
fi
for id in $(seq 0 $((NODES - 1))); do
    LP_NUM_THREADS=1 ip netns exec "speculum-n$id" "$NODE_EXE" --id "$id" --wall "$WALL" \
        --master "$SUBNET.$id.1:$PORT" --cache-dir "$OUT/cache/node$id" &
    PIDS+=("$!")
done
cluster_wait "$LISTENER"
if [ "$RC" = 0 ]; then
    echo "netns-cluster.sh: wrote $OUT/tiles/, $OUT/stats.txt"
else
    echo "netns-cluster.sh: the master failed (exit $RC)" >&2
fi
exit "$RC"
