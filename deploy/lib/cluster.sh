# shellcheck shell=bash
# shellcheck disable=SC2034 # SECRET_FILE, NODES, PORT, LISTENER, RC are for the sourcing script
# The local cluster deploy/simulate.sh and deploy/calibrate-sim.sh both run: the cluster secret,
# a master-side process listening on an ephemeral port, and one speculum-node process per tile
# on localhost, all stopped on exit or Ctrl-C. Sourced (never run) by a script that has
# `set -euo pipefail`; every function runs in that script's shell, so PIDS, PORT_FILE, PORT,
# NODES, SECRET_FILE, LISTENER and RC are its variables. NAME arguments are the script's name for its
# messages ("simulate.sh").

# cluster_secret NAME MASTER_EXE WALL: sets SECRET_FILE and NODES from the wall; the secret
# lives in the file the wall config names; makes one if this wall has none yet.
cluster_secret() {
    SECRET_FILE=$("$2" --wall "$3" --query secret-file)
    NODES=$("$2" --wall "$3" --query nodes)
    if [ ! -s "$SECRET_FILE" ]; then
        umask 077
        openssl rand -hex 32 > "$SECRET_FILE"
        echo "$1: created cluster secret $SECRET_FILE"
    fi
}

# cluster_traps MESSAGE: a fresh PORT_FILE path (not created: the master side writes it once it
# listens) and an empty PIDS; on exit every process in PIDS is stopped and the port file
# removed; SIGINT / SIGTERM print MESSAGE and exit 130.
cluster_traps() {
    PORT_FILE=$(mktemp)
    rm -f "$PORT_FILE"
    PIDS=()
    trap cluster_cleanup EXIT
    # shellcheck disable=SC2064 # MESSAGE is fixed now, on purpose
    trap "echo '$1' >&2; exit 130" INT TERM
}

cluster_cleanup() {
    for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -f "$PORT_FILE"
}

# cluster_listen TRIES COMMAND...: starts the master side (COMMAND, which writes PORT_FILE once
# it listens) in the background as LISTENER and waits up to TRIES tenths of a second for it to
# listen (giving up early if it ends); sets PORT. Fails, with RC set to its exit status, if it
# never listened.
cluster_listen() {
    local tries=$1
    shift
    "$@" &
    LISTENER=$!
    PIDS+=("$LISTENER")
    for _ in $(seq "$tries"); do [ -s "$PORT_FILE" ] && break; kill -0 "$LISTENER" 2>/dev/null || break; sleep 0.1; done
    if [ ! -s "$PORT_FILE" ]; then
        cluster_wait "$LISTENER"
        return 1
    fi
    PORT=$(cat "$PORT_FILE")
}

# cluster_start_nodes BUILD WALL THREADS [CACHE_ROOT]: NODES speculum-node processes (llvmpipe
# with THREADS threads each) joining 127.0.0.1:PORT, each caching in CACHE_ROOT/node<id> if given.
cluster_start_nodes() {
    local id
    local cache=()
    for id in $(seq 0 $((NODES - 1))); do
        if [ $# -ge 4 ]; then
            cache=(--cache-dir "$4/node$id")
        fi
        LP_NUM_THREADS="$3" "$1/renderer-node/speculum-node" --id "$id" --wall "$2" \
            --master "127.0.0.1:$PORT" "${cache[@]}" &
        PIDS+=("$!")
    done
}

# cluster_wait PID: waits for PID and sets RC to its exit status, without `set -e` ending the
# script on a failure.
cluster_wait() {
    set +e
    wait "$1"
    RC=$?
    set -e
}
