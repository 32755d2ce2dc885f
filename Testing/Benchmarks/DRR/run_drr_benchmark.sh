#!/usr/bin/env bash
# DRR benchmark: ours (Siddon and trilinear DRRImageFilter) against
# `plastimatch drr -i exact` on matched geometry and attenuation model, and
# against ITK's RayCastInterpolateImageFunction through ResampleImageFilter.
#
#   run_drr_benchmark.sh [--small] [--bench PATH] [--work DIR] [--repeat R]
#                        [--threads T] [--no-itk]
#
# Full size (default): a 512 x 512 x 256 body CT (0.8 x 0.8 x 1.25 mm) and a
# 512 x 512 DRR. --small: 128 x 128 x 64 (3.2 x 3.2 x 5 mm), 128 x 128 DRR,
# which is what the CTest entry (label "benchmark") runs.
#
# What is matched (see spinereg_bench_drr.cxx):
#  * geometry: plastimatch places the source at iso + SAD * nrm and the panel
#    centre at source - SID * nrm; with nrm = (0,-1,0) and vup = (0,0,1) its
#    columns run along +x and its rows along -z, the image centre is pixel
#    ((N-1)/2, (N-1)/2) and the pixel pitch is detector size / resolution.
#    That is our XRayViewGeometry::FromCArm at gantry 0 (SAD 1000, SID 1500,
#    isocentre at the CT centre, the world origin). The comparison checks that
#    this layout fits best among the 8 flips/transposes of plastimatch's image.
#  * attenuation: plastimatch ("-P preprocess") uses mu = 0.022 (1 + HU/1000)
#    for HU > -800, else 0, and writes the line integral / 10; we render with
#    MuWater 0.022 and Threshold -800 HU and multiply its output by 10.
#  * times: plastimatch's own "Total time" (rendering and writing the DRR,
#    after it has loaded and converted the CT) against our best re-render
#    (attenuation cache built) and our first render (cache built inside),
#    best of --repeat runs each. Because the machine may be shared, CPU times
#    are given too: ours from getrusage around the render, plastimatch's as
#    the CPU time of the full command minus that of the same command with a
#    4 x 4 detector (loading and converting the CT only).
set -euo pipefail

small=0
bench=""
work=""
repeat=3
threads=""
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --small) small=1 ;;
    --bench) bench="$2"; shift ;;
    --work) work="$2"; shift ;;
    --repeat) repeat="$2"; shift ;;
    --threads) threads="$2"; shift ;;
    --no-itk) extra+=(--no-itk) ;;
    *) echo "run_drr_benchmark.sh: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done

if [[ -z "$bench" ]]; then
  for c in ./bin/spinereg_bench_drr ../bin/spinereg_bench_drr "$(command -v spinereg_bench_drr || true)"; do
    if [[ -n "$c" && -x "$c" ]]; then bench="$c"; break; fi
  done
fi
if [[ -z "$bench" || ! -x "$bench" ]]; then
  echo "run_drr_benchmark.sh: spinereg_bench_drr not found; build it (make spinereg_bench_drr) and pass --bench PATH" >&2
  exit 2
fi
if [[ -z "$work" ]]; then
  work="$(mktemp -d "${TMPDIR:-/tmp}/spinereg_drr_bench.XXXXXX")"
fi
mkdir -p "$work"

if [[ $small -eq 1 ]]; then
  args=(--size 128 128 64 --spacing 3.2 3.2 5.0 --det 128)
else
  args=(--size 512 512 256 --spacing 0.8 0.8 1.25 --det 512)
fi
args+=(--repeat "$repeat" --out "$work")
if [[ -n "$threads" ]]; then
  args+=(--threads "$threads")
  export OMP_NUM_THREADS="$threads"
fi

echo "== ours and ITK (spinereg_bench_drr ${args[*]} ${extra[*]:-})"
"$bench" "${args[@]}" "${extra[@]}"
# shellcheck disable=SC1091
source "$work/plastimatch_geometry.sh"
# shellcheck disable=SC1091
source "$work/ours_times.sh"

echo
if ! command -v plastimatch > /dev/null 2>&1; then
  echo "== plastimatch: NOT FOUND (apt-get install -y plastimatch); only our part and ITK's were run"
  exit 0
fi
echo "== plastimatch drr -i exact ($(plastimatch --version 2>/dev/null | head -n1 || echo version unknown))"
# One plastimatch run: prints "<its Total time> <wall> <user+sys CPU>".
run_plastimatch() {
  local res="$1" size="$2" prefix="$3" log="$4"
  local t0 t1 cpu
  local TIMEFORMAT='%U %S'
  t0=$(date +%s.%N)
  cpu=$( { time plastimatch drr -i exact -P preprocess -t raw -A cpu \
    --sad "$PLM_SAD" --sid "$PLM_SID" -r "$res" -z "$size" -c "$PLM_CENTER" \
    -n "$PLM_NRM" --vup "$PLM_VUP" -o "$PLM_ISO" -O "$prefix" "$work/ct.mha" > "$log" 2>&1 ; } 2>&1 ) || {
    echo "plastimatch failed:" >&2; cat "$log" >&2; return 1; }
  t1=$(date +%s.%N)
  local total
  total=$(sed -n 's/^Total time: *\([0-9.eE+-]*\).*/\1/p' "$log" | tail -n1)
  awk -v tot="${total:-nan}" -v a="$t0" -v b="$t1" -v c="$cpu" \
    'BEGIN { split(c, u, " "); print tot, b - a, u[1] + u[2] }'
}
rm -f "$work"/plm0000.raw "$work"/plm0000.txt
best_total=""; best_wall=""; best_cpu=""
for ((k = 0; k < repeat; ++k)); do
  read -r tot wall cpu < <(run_plastimatch "$PLM_RES" "$PLM_SIZE" "$work/plm" "$work/plastimatch.log")
  best_total=$(awk -v a="$tot" -v b="$best_total" 'BEGIN { print (b == "" || a < b) ? a : b }')
  best_wall=$(awk -v a="$wall" -v b="$best_wall" 'BEGIN { print (b == "" || a < b) ? a : b }')
  best_cpu=$(awk -v a="$cpu" -v b="$best_cpu" 'BEGIN { print (b == "" || a < b) ? a : b }')
done
# The same command with a 4 x 4 detector: loading and converting the CT
# without rendering, to isolate the rendering's CPU time.
load_cpu=""
for ((k = 0; k < repeat; ++k)); do
  read -r _ _ cpu < <(run_plastimatch "4 4" "$(awk -v s="${PLM_SIZE%% *}" -v r="${PLM_RES%% *}" 'BEGIN { p = s / r * 4; print p, p }')" \
    "$work/plm_tiny" "$work/plastimatch_tiny.log")
  load_cpu=$(awk -v a="$cpu" -v b="$load_cpu" 'BEGIN { print (b == "" || a < b) ? a : b }')
done
raw="$work/plm0000.raw"
if [[ ! -f "$raw" ]]; then
  echo "plastimatch wrote no $raw:"; cat "$work/plastimatch.log"; exit 1
fi
render_cpu=$(awk -v a="$best_cpu" -v b="$load_cpu" 'BEGIN { print a - b }')
printf 'plastimatch (best of %d): render %.4f s wall (its "Total time"); whole command %.3f s wall, %.3f s CPU;\n' \
  "$repeat" "$best_total" "$best_wall" "$best_cpu"
printf '  the same with a 4 x 4 detector (load + convert only) %.3f s CPU, so rendering takes %.4f s CPU\n' \
  "$load_cpu" "$render_cpu"
printf 'ours Siddon best %.4f s wall / %.4f s CPU, first render %.4f s wall / %.4f s CPU (with the HU->mu cache);\n' \
  "$OURS_SIDDON_BEST" "$OURS_SIDDON_BEST_CPU" "$OURS_SIDDON_FIRST" "$OURS_SIDDON_FIRST_CPU"
printf '  trilinear best %.4f s wall / %.4f s CPU\n' "$OURS_TRILINEAR_BEST" "$OURS_TRILINEAR_BEST_CPU"
awk -v p="$best_total" -v pc="$render_cpu" -v sb="$OURS_SIDDON_BEST" -v sf="$OURS_SIDDON_FIRST" \
  -v sbc="$OURS_SIDDON_BEST_CPU" -v sfc="$OURS_SIDDON_FIRST_CPU" -v tb="$OURS_TRILINEAR_BEST" -v tbc="$OURS_TRILINEAR_BEST_CPU" 'BEGIN {
  printf "speed-up plastimatch / ours (target >= 5x):\n"
  printf "  wall: Siddon %.2fx (first render %.2fx), trilinear %.2fx\n", p / sb, p / sf, p / tb
  printf "  CPU:  Siddon %.2fx (first render %.2fx), trilinear %.2fx\n", pc / sbc, pc / sfc, pc / tbc }'
"$bench" --out "$work" --compare-plastimatch "$raw"
