#!/usr/bin/env bash
# Installs every Debian package binpick needs. The single source of
# dependencies; idempotent (installs only what is missing). Run as root.
set -euo pipefail

PACKAGES=(
  cmake ninja-build g++ pkg-config
  libgtest-dev libbenchmark-dev
  libembree-dev libbullet-dev libbullet-extras-dev libpcl-dev
  libopencv-dev libopencv-contrib-dev libassimp-dev libeigen3-dev darknet
  libcli11-dev nlohmann-json3-dev libyaml-cpp-dev libspdlog-dev libtbb-dev
  libnanoflann-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
