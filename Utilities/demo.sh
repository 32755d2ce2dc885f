#!/usr/bin/env bash
# The README's first command: install, build, run the demo on the built-in phantom.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bash "$here/Utilities/install-dependencies.sh"
bash "$here/Utilities/build.sh"
out=${SPINEREG_DEMO_OUT:-$here/demo-output}
"$here/build/bin/spinereg" demo --out "$out"
