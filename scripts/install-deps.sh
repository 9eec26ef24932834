#!/usr/bin/env bash
# Installs slidemap's build and test dependencies from Debian 12's packages. Idempotent: when every
# package is already installed it does nothing (no apt-get update, no network).
# Usage: bash scripts/install-deps.sh [--bench]   (run as root, or with sudo available)
set -euo pipefail
packages=(
  cmake g++ make pkg-config
  libcgal-dev libgmp-dev libmpfr-dev libeigen3-dev libboost-dev
  libopenmesh-dev libnanoflann-dev libtbb-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev
  # mapping: the pose graph solver
  libceres-dev
  # tests: PCL's and Open3D's own readers/writers for round trips, matplotlib for figures
  pcl-tools python3-open3d python3-matplotlib python3-numpy
  # the Python module (python/) and its pytest suite
  pybind11-dev python3-pybind11 python3-pytest python3-pip python3-setuptools python3-wheel
  # fuzzing: clang with libFuzzer and the sanitizer runtime
  clang libclang-rt-14-dev
)
if [[ "${1:-}" == "--bench" ]]; then
  packages+=(libpcl-dev libbenchmark-dev)
fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if (( ${#missing[@]} == 0 )); then
  exit 0
fi
echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
