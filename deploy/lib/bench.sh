# shellcheck shell=bash
# What the bench-*.sh wrappers and check-heldout-rigs.sh share: the --help text from the calling
# script's header, the optional dependency install, the build of the bench's targets and the
# interpreter Debian's matplotlib belongs to. Sourced (never run) by a script with
# `set -euo pipefail`.

# script_help SCRIPT: prints SCRIPT's header comment (after the #! line) as its --help text.
script_help() {
    awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$1"
}

# build_targets ROOT BUILD INSTALL TARGETS...: the dependency install when INSTALL is 1, then
# configures BUILD and builds only TARGETS.
build_targets() {
    local root="$1" build="$2" install="$3"
    shift 3
    if [ "$install" = 1 ]; then
        bash "$root/deploy/install-deps.sh"
    fi
    cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
    cmake --build "$build" --target "$@"
}

# require_counts SCRIPT FLAG:VALUE...: exits 2, naming SCRIPT and the flag, unless every VALUE is
# an integer >= 1.
require_counts() {
    local script="$1" v
    shift
    for v in "$@"; do
        case "${v#*:}" in
            '' | *[!0-9]* | 0)
                echo "$script: ${v%%:*} wants an integer >= 1, not '${v#*:}'" >&2
                exit 2 ;;
        esac
    done
}

# plot_python: the interpreter for the benches' Python (tables and matplotlib plots). Debian's
# python3-matplotlib belongs to the system interpreter, not to a pyenv or venv one.
plot_python() {
    if [ -x /usr/bin/python3 ]; then
        echo /usr/bin/python3
    else
        echo python3
    fi
}
# python_for_plots SCRIPT ARGS...: runs SCRIPT with plot_python.
python_for_plots() {
    "$(plot_python)" "$@"
}

# bench_main SCRIPT PYTHON_BENCH INSTALL_DEFAULT TARGETS... -- ARGS...: handles --help and
# --no-install (when INSTALL_DEFAULT is 1, the deps script runs unless --no-install is given),
# builds TARGETS, then execs the Python bench with --build and the remaining ARGS.
bench_main() {
    local script="$1" bench="$2" install="$3"
    shift 3
    local targets=()
    while [ $# -gt 0 ] && [ "$1" != "--" ]; do
        targets+=("$1")
        shift
    done
    [ $# -gt 0 ] && shift
    local root build args=()
    root=$(cd "$(dirname "$script")/.." && pwd)
    build="${SPECULUM_BUILD_DIR:-$root/build}"
    local py
    py=$(plot_python)
    for a in "$@"; do
        case "$a" in
            --no-install) install=0 ;;
            -h|--help)
                script_help "$script"
                exec "$py" "$root/deploy/bench/$bench" --help ;;
            *) args+=("$a") ;;
        esac
    done
    build_targets "$root" "$build" "$install" "${targets[@]}"
    SPECULUM_BUILD_DIR="$build" exec "$py" "$root/deploy/bench/$bench" --build "$build" "${args[@]}"
}
