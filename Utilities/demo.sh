#!/usr/bin/env bash
# The README's first command: install, build, run the demo on the built-in phantom.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/Utilities/install-dependencies.sh"
bash "$here/Utilities/build.sh"
out=${SPINEREG_DEMO_OUT:-$here/demo-output}
# The report's 3D renderings need an X display (Debian's VTK renders through X
# only): without one, run the demo on a virtual framebuffer when xvfb-run is
# there; otherwise the demo still runs and the report says why the 3D section
# is missing.
if [ -z "${DISPLAY:-}" ] && command -v xvfb-run >/dev/null 2>&1; then
  xvfb-run -a -s "-screen 0 1280x1024x24 -noreset" "$here/build/bin/spinereg" demo --out "$out"
else
  "$here/build/bin/spinereg" demo --out "$out"
fi
