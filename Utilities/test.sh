#!/usr/bin/env bash
# The README's second command: install, build, run every test with CTest, then
# rebuild the unit tests with AddressSanitizer + UndefinedBehaviorSanitizer and
# run them again.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/Utilities/install-dependencies.sh"
start=$(date +%s)
bash "$here/Utilities/build.sh"
echo "test: release build took $(( $(date +%s) - start )) s"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Off-screen VTK rendering (Modules/Visualization, the demo's 3D pictures)
# needs an X display with Debian's VTK: without one, run the tests on Xvfb,
# and make the rendering tests fail rather than skip when it is there.
display=()
if [ -z "${DISPLAY:-}" ] && command -v xvfb-run >/dev/null 2>&1; then
  display=(xvfb-run -a -s "-screen 0 1280x1024x24 -noreset")
fi
if [ -n "${DISPLAY:-}" ] || [ ${#display[@]} -gt 0 ]; then
  export SPINEREG_REQUIRE_RENDERING=1
fi
( cd "$here/build" && "${display[@]}" ctest --output-on-failure -j "$(nproc)" --timeout 900 )
echo "test: release tests done after $(( $(date +%s) - start )) s"
if [ "${SPINEREG_SKIP_SANITIZERS:-0}" != "1" ]; then
  asan="$here/build-asan"
  mkdir -p "$asan"
  cmake -S "$here" -B "$asan" -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -DNDEBUG" -DSPINEREG_USE_SANITIZERS=ON \
    -DSPINEREG_BUILD_EXAMPLES=OFF -DSPINEREG_BUILD_BENCHMARKS=OFF >"$asan/configure.log" 2>&1 || {
    cat "$asan/configure.log"; exit 1; }
  # Every executable that carries "unit" tests: the per-module drivers and
  # stand-alone test programs (the MPI test runs under mpirun).
  drivers=$(cmake --build "$asan" --target help | sed -n 's/^\.\.\. \(SpineReg[A-Za-z]*TestDriver\|itk[A-Za-z]*Test\)$/\1/p')
  cmake --build "$asan" -j "$(nproc)" --target $drivers
  export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  ( cd "$asan" && "${display[@]}" ctest --output-on-failure -j "$(nproc)" -L unit --timeout 900 )
  echo "test: sanitizer unit tests done after $(( $(date +%s) - start )) s"
fi
