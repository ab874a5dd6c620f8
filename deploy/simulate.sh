#!/usr/bin/env bash
# The main job: a master and six renderer nodes as separate processes on localhost, real TCP
# between them, rendering N frames of a scene. Writes out/tiles/node*.png, out/eye-view.png (the
# default dome seen from the viewer's eye) or out/wall.png (a planar wall's stitch), and
# the stats table (out/stats.txt, out/stats.csv). Sets up everything it needs on a fresh
# Debian 12 machine (packages, build, cluster secret) first.
#
#   deploy/simulate.sh [--frames N] [--scale S] [--scene FILE] [--wall FILE] [--out DIR]
#                      [--region MODE] [--env-res N] [--no-install] [--threads-per-node T]
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
FRAMES=10
SCALE=1
SCENE=""
WALL="$ROOT/deploy/config/paper-dome.toml"
OUT="$ROOT/out"
BUILD="${SPECULUM_BUILD_DIR:-$ROOT/build}"
INSTALL=1
THREADS=1 # llvmpipe threads per node: six nodes share this machine's cores
MASTER_ARGS=()

while [ $# -gt 0 ]; do
    case "$1" in
        --frames) FRAMES="$2"; shift 2 ;;
        --scale) SCALE="$2"; shift 2 ;;
        --scene) SCENE="$(realpath "$2")"; shift 2 ;;
        --wall) WALL="$(realpath "$2")"; shift 2 ;;
        --out) OUT="$(realpath -m "$2")"; shift 2 ;;
        --region) MASTER_ARGS+=(--region "$2"); shift 2 ;;
        --env-res) MASTER_ARGS+=(--env-res "$2"); shift 2 ;;
        --no-install) INSTALL=0; shift ;;
        --threads-per-node) THREADS="$2"; shift 2 ;;
        -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
        *) echo "simulate.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ "$INSTALL" = 1 ]; then
    bash "$ROOT/deploy/install-deps.sh"
fi
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" --target speculum-master speculum-node

# The secret lives in the file the wall config names; make one if this wall has none yet.
MASTER_EXE="$BUILD/master/speculum-master"
SECRET_FILE=$("$MASTER_EXE" --wall "$WALL" --query secret-file)
NODES=$("$MASTER_EXE" --wall "$WALL" --query nodes)
if [ ! -s "$SECRET_FILE" ]; then
    umask 077
    openssl rand -hex 32 > "$SECRET_FILE"
    echo "simulate.sh: created cluster secret $SECRET_FILE"
fi

mkdir -p "$OUT"
# A dome run writes no wall.png and a planar run no eye-view.png: never leave an old one
# looking current.
rm -f "$OUT/wall.png" "$OUT/eye-view.png"
PORT_FILE=$(mktemp)
rm -f "$PORT_FILE"
PIDS=()
cleanup() {
    for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -f "$PORT_FILE"
}
trap cleanup EXIT
trap 'echo "simulate.sh: interrupted, stopping the cluster" >&2; exit 130' INT TERM

SCENE_ARGS=()
[ -n "$SCENE" ] && SCENE_ARGS=(--scene "$SCENE")
"$MASTER_EXE" --wall "$WALL" "${SCENE_ARGS[@]}" --frames "$FRAMES" \
    --scale "$SCALE" --out "$OUT" --port 0 --port-file "$PORT_FILE" "${MASTER_ARGS[@]}" &
MASTER=$!
PIDS+=("$MASTER")
for _ in $(seq 100); do [ -s "$PORT_FILE" ] && break; kill -0 "$MASTER" 2>/dev/null || break; sleep 0.1; done
if [ ! -s "$PORT_FILE" ]; then
    wait "$MASTER" || true
    echo "simulate.sh: the master did not start listening" >&2
    exit 1
fi
PORT=$(cat "$PORT_FILE")
for id in $(seq 0 $((NODES - 1))); do
    LP_NUM_THREADS="$THREADS" "$BUILD/renderer-node/speculum-node" --id "$id" --wall "$WALL" \
        --master "127.0.0.1:$PORT" --cache-dir "$OUT/cache/node$id" &
    PIDS+=("$!")
done
set +e
wait "$MASTER"
RC=$?
set -e
if [ "$RC" = 0 ]; then
    WROTE="$OUT/tiles/, $OUT/stats.txt"
    [ -f "$OUT/wall.png" ] && WROTE="$OUT/wall.png, $WROTE"
    [ -f "$OUT/eye-view.png" ] && WROTE="$OUT/eye-view.png, $WROTE"
    echo "simulate.sh: wrote $WROTE"
else
    echo "simulate.sh: the master failed (exit $RC)" >&2
fi
exit "$RC"
