#!/usr/bin/env bash
# check_ct_phantom.sh SPINEREG CT LABELS WORK MODE TRIALS MIN_SUCCESSES MAX_MEAN_TRE_MM [evaluate options...]
# SpineReg's own X-ray simulator on a real patient CT: `spinereg phantom --ct
# CT --labels LABELS` (TotalSegmentator labels; a 10 mm / 5 deg global pose;
# the CT written cropped 30 mm across the spine while the X-rays image the
# whole abdomen), then check_evaluate.sh on that case. Exit 77 (skipped)
# without the CT.
set -euo pipefail
spinereg=$1 ct=$2 labels=$3 work=$4 mode=$5
shift 5
if [ ! -f "$ct" ] || [ ! -f "$labels" ]; then
  echo "skipped: no CT $ct (the shared real data is not beside this checkout)"
  exit 77
fi
rm -rf "$work"
mkdir -p "$work"
"$spinereg" phantom --out "$work/case" --ct "$ct" --labels "$labels" --label-convention totalsegmentator \
  --ct-crop-mm 30 --global-mm 10 --global-deg 5 --seed 1 --threads 2 --quiet
exec bash "$(dirname "$0")/check_evaluate.sh" "$spinereg" "$mode" "$work/case" "$work/eval" "$@"
