#!/usr/bin/env bash
# Configures and builds SpineReg (Release) in ${SPINEREG_BUILD_DIR:-build}.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${SPINEREG_BUILD_DIR:-$here/build}
jobs=${SPINEREG_JOBS:-$(nproc)}
# The configure log goes inside the (ignored) build folder, not beside it in the checkout.
mkdir -p "$build"
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release "$@" >"$build/configure.log" 2>&1 || {
  cat "$build/configure.log"; echo "build: configure failed"; exit 1; }
cmake --build "$build" -j "$jobs"
