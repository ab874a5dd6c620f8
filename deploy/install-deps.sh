#!/usr/bin/env bash
# Installs every build and runtime dependency of Speculum from Debian 12's own packages.
# Idempotent: packages already present are left alone, so re-running it is cheap. Uses sudo
# when not root.
#   deploy/install-deps.sh
set -euo pipefail
case "${1:-}" in
    -h|--help) awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 0 ;;
esac

PACKAGES=(
    build-essential cmake ninja-build pkg-config git
    libglfw3-dev libglm-dev libegl-dev libegl-mesa0 libgl1-mesa-dri libgbm1 libepoxy-dev mesa-utils
    libopencv-dev libopencv-contrib-dev
    libceres-dev libeigen3-dev libembree-dev
    libpng-dev libjpeg62-turbo-dev libopenexr-dev
    libusb-1.0-0-dev umockdev libumockdev-dev
    libasio-dev
    libflatbuffers-dev flatbuffers-compiler
    libtomlplusplus-dev libcli11-dev libspdlog-dev libtinyobjloader-dev
    libssl-dev zlib1g-dev
    libzip-dev libpugixml-dev
    libgtest-dev libgmock-dev libbenchmark-dev
    clang-format clang-tidy
    clang libclang-rt-14-dev
    procps openssl
    xvfb x11-apps util-linux iproute2 openssh-server openssh-client systemd
    xserver-xorg-core xserver-xorg-video-dummy x11-xserver-utils
    python3 python3-matplotlib
)

missing=()
for p in "${PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$p")
    fi
done

if [ ${#missing[@]} -eq 0 ]; then
    echo "install-deps: all ${#PACKAGES[@]} packages already installed"
    exit 0
fi

echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
