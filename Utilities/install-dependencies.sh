#!/usr/bin/env bash
# Installs what SpineReg needs on Debian 12 (bookworm) from Debian's archive.
# Runs as root (CI, containers) or through sudo. Idempotent.
# libvtk9-dev is optional for the build (Modules/Visualization is skipped
# without it); xvfb gives its off-screen renderings an X display in CI.
# python3-dev, pybind11-dev, python3-pybind11, python3-pytest: the `spinereg`
# Python module (Wrapping/Python) and its pytest tests.
set -euo pipefail
packages=(
  build-essential cmake pkg-config git
  libinsighttoolkit5-dev libeigen3-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libopenmpi-dev openmpi-bin
  plastimatch
  python3 python3-numpy python3-cmaes
  python3-dev pybind11-dev python3-pybind11 python3-pytest
  libvtk9-dev xvfb xauth
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-dependencies: all ${#packages[@]} packages present"
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi
echo "install-dependencies: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-dependencies: done"
