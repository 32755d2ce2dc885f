#!/usr/bin/env bash
# check_evaluate.sh SPINEREG MODE CASE_DIR WORK TRIALS MIN_SUCCESSES MAX_MEAN_TRE_MM
#                   [--max-voxel-tre MM] [--max-vertebra-tre MM] [evaluate options...]
# Runs `spinereg evaluate MODE --data CASE_DIR --trials TRIALS --seed 1` and
# fails unless at least MIN_SUCCESSES trials succeed and the successes' mean
# TRE is at most MAX_MEAN_TRE_MM (groupwise: the last row, the last --sigmas
# value; a trial succeeds when every scored vertebra is under 3 mm, and it
# must not do worse than the rigid row). --max-voxel-tre (xray and gaussian
# with --level): also every trial's mTRE over the vertebra's voxels must be
# at most MM. --max-vertebra-tre (groupwise): also every vertebra of every
# trial of the last row must end at most MM off. Exit 77 (skipped) when the
# case is absent.
set -euo pipefail
spinereg=$1 mode=$2 case=$3 work=$4 trials=$5 minSuccesses=$6 maxTRE=$7
shift 7
maxVoxelTRE="" maxVertebraTRE=""
while [ "${1:-}" = "--max-voxel-tre" ] || [ "${1:-}" = "--max-vertebra-tre" ]; do
  if [ "$1" = "--max-voxel-tre" ]; then maxVoxelTRE=$2; else maxVertebraTRE=$2; fi
  shift 2
done
if [ ! -d "$case" ]; then
  echo "skipped: no case directory $case (the shared development cases are not beside this checkout)"
  exit 77
fi
mkdir -p "$work"
"$spinereg" evaluate "$mode" --data "$case" --trials "$trials" --seed 1 --json "$work/result.json" \
  --out "$work/result.md" "$@"
cat "$work/result.md"
python3 - "$work/result.json" "$minSuccesses" "$maxTRE" "$maxVoxelTRE" "$maxVertebraTRE" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
need, bound = int(sys.argv[2]), float(sys.argv[3])
if sys.argv[4]:
    worst = max(r["trial_voxel_tre"])
    print("largest mTRE over the vertebra's voxels %.3f mm (bound %s)" % (worst, sys.argv[4]))
    if not worst <= float(sys.argv[4]):
        sys.exit(1)
if "rows" in r:  # groupwise: per trial, one TRE per vertebra
    def successes(row):
        return [sum(e) / len(e) for e in row["trial_tre"] if max(e) < 3.0]
    rigid, ok = successes(r["rows"][0]), successes(r["rows"][-1])
    print("rigid row: %d/%d successes" % (len(rigid), r["trials"]))
    if sys.argv[5]:
        worst = max(max(e) for e in r["rows"][-1]["trial_tre"])
        print("largest vertebra TRE %.3f mm (bound %s)" % (worst, sys.argv[5]))
        if not worst <= float(sys.argv[5]):
            sys.exit(1)
    if len(ok) < len(rigid):
        print("the groupwise row succeeds less often than the rigid row")
        sys.exit(1)
else:
    ok = [t for t, s in zip(r["trial_final_tre"], r["trial_success"]) if s]
mean = sum(ok) / len(ok) if ok else float("inf")
print("successes %d/%d (need %d), mean TRE of the successes %.3f mm (bound %.3f)" % (len(ok), r["trials"], need, mean, bound))
sys.exit(0 if len(ok) >= need and mean <= bound else 1)
PY
