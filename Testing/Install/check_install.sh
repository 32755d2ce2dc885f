#!/usr/bin/env bash
# The installed package is complete: install the build to a fresh prefix,
# build a user's program against it with find_package(SpineReg) (nothing from
# the build tree), run it (lazy pipelines, a registration with an observer)
# and the installed spinereg.
#   check_install.sh BUILD_DIR CONSUMER_SOURCE WORK
set -euo pipefail
build=$1; consumer=$2; work=$3
rm -rf "$work"; mkdir -p "$work"
cmake --install "$build" --prefix "$work/prefix" >"$work/install.log"
cmake -S "$consumer" -B "$work/consumer-build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$work/prefix" \
  >"$work/configure.log" 2>&1 || { cat "$work/configure.log"; exit 1; }
cmake --build "$work/consumer-build" -j 2 >"$work/build.log" 2>&1 || { tail -40 "$work/build.log"; exit 1; }
"$work/consumer-build/consumer" "$work"
"$work/prefix/bin/spinereg" --version
