#!/usr/bin/env bash
# DRR benchmark: ours (Siddon and trilinear DRRImageFilter) against
# `plastimatch drr -i exact` on matched geometry and attenuation model, and
# against ITK's RayCastInterpolateImageFunction through ResampleImageFilter.
#
#   run_drr_benchmark.sh [--small] [--bench PATH] [--spinereg PATH] [--work DIR]
#                        [--repeat R] [--threads T] [--views N] [--no-itk]
#                        [--fractional-hu]
#
# Full size (default): a 512 x 512 x 256 body CT (0.8 x 0.8 x 1.25 mm) and a
# 512 x 512 DRR. --small: 128 x 128 x 64 (3.2 x 3.2 x 5 mm), 128 x 128 DRR,
# which is what the CTest entry (label "benchmark") runs. The CT holds integer
# HU and is written as 16-bit integers, as a scanner stores it;
# --fractional-hu keeps the noise's fractions and writes float (DRRImageFilter
# then caches float mu instead of 16-bit values).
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
#  * whole processes (with --spinereg, found beside the bench by default):
#    `spinereg drr` on the same uncompressed MetaImage CT and view against the
#    whole plastimatch command (reading, converting, rendering, writing); N
#    views (default 20, 360/N degrees apart) in one `spinereg drr --out-dir`
#    process, per view, against plastimatch per view (one process per view,
#    and its own N-angle run `-a N`).
#  * scaling: ray casting alone (ours cached, plastimatch's "Total time") for
#    detectors of 128^2 to 1024^2 pixels (32^2 to 256^2 with --small) over the
#    same physical panel, and for the same body sampled by CTs of a quarter
#    and a half of the main CT's voxels along each axis (the same 512^2
#    detector, 128^2 with --small).
set -euo pipefail

small=0
bench=""
spinereg=""
work=""
views=20""
repeat=3
threads=""
extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --small) small=1 ;;
    --bench) bench="$2"; shift ;;
    --spinereg) spinereg="$2"; shift ;;
    --views) views="$2"; shift ;;
    --work) work="$2"; shift ;;
    --repeat) repeat="$2"; shift ;;
    --threads) threads="$2"; shift ;;
    --no-itk) extra+=(--no-itk) ;;
    --fractional-hu) extra+=(--fractional-hu) ;;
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

if [[ -z "$spinereg" ]]; then
  c="$(dirname "$bench")/spinereg"
  if [[ -x "$c" ]]; then spinereg="$c"; fi
fi

if [[ $small -eq 1 ]]; then
  args=(--size 128 128 64 --spacing 3.2 3.2 5.0 --det 128 --scaling 32,64,128,256)
  det=128
  ct_sizes=("32 32 16 12.8 12.8 20.0" "64 64 32 6.4 6.4 10.0")
else
  args=(--size 512 512 256 --spacing 0.8 0.8 1.25 --det 512 --scaling 128,256,512,1024)
  det=512
  ct_sizes=("128 128 64 3.2 3.2 5.0" "256 256 128 1.6 1.6 2.5")
fi
args+=(--repeat "$repeat" --out "$work" --views "$views")
thread_args=()
if [[ -n "$threads" ]]; then
  args+=(--threads "$threads")
  thread_args=(--threads "$threads")
  export OMP_NUM_THREADS="$threads"
fi

echo "== ours and ITK (spinereg_bench_drr ${args[*]} ${extra[*]:-})"
"$bench" "${args[@]}" "${extra[@]}"
# shellcheck disable=SC1091
source "$work/plastimatch_geometry.sh"
# shellcheck disable=SC1091
source "$work/ours_times.sh"

# Wall time of one command (its output discarded), and the best of $repeat.
wall_of() {
  local t0 t1
  t0=$(date +%s.%N)
  "$@" > "$work/cmd.log" 2>&1 || { echo "failed: $*" >&2; cat "$work/cmd.log" >&2; return 1; }
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }'
}
best_wall_of() {
  local best="" t k
  for ((k = 0; k < repeat; ++k)); do
    t=$(wall_of "$@")
    best=$(awk -v a="$t" -v b="$best" 'BEGIN { print (b == "" || a < b) ? a : b }')
  done
  echo "$best"
}
shopt -s nullglob
view_files=("$work"/view_[0-9][0-9].json)
shopt -u nullglob
ours_whole=""
ours_views=""
if [[ -n "$spinereg" && -x "$spinereg" ]]; then
  echo
  echo "== spinereg drr as a whole process (read the CT, convert, render, write)"
  drr_args=(--ct "$work/ct.mha" --threshold -800 --mu-water 0.022 --quiet "${thread_args[@]}")
  ours_whole=$(best_wall_of "$spinereg" drr "${drr_args[@]}" --view "$work/view.json" --out "$work/ours_cli.mha")
  printf 'spinereg drr, one view: %.3f s wall (best of %d)\n' "$ours_whole" "$repeat"
  if [[ ${#view_files[@]} -gt 0 ]]; then
    view_args=()
    for v in "${view_files[@]}"; do view_args+=(--view "$v"); done
    rm -rf "$work/ours_views"
    ours_views=$(best_wall_of "$spinereg" drr "${drr_args[@]}" "${view_args[@]}" --out-dir "$work/ours_views")
    printf '%d views in one spinereg drr process: %.3f s, %.4f s per view\n' "${#view_files[@]}" "$ours_views" \
      "$(awk -v t="$ours_views" -v n="${#view_files[@]}" 'BEGIN { print t / n }')"
  fi
else
  echo
  echo "== spinereg not found beside the bench (pass --spinereg PATH): no whole-process numbers"
fi

echo
if ! command -v plastimatch > /dev/null 2>&1; then
  echo "== plastimatch: NOT FOUND (apt-get install -y plastimatch); only our part and ITK's were run"
  exit 0
fi
echo "== plastimatch drr -i exact ($(plastimatch --version 2>/dev/null | head -n1 || echo version unknown))"
# One plastimatch run: prints "<its Total time> <wall> <user+sys CPU>".
# Arguments after the fourth replace the view direction (-n, default the AP view).
run_plastimatch() {
  local res="$1" size="$2" prefix="$3" log="$4"
  shift 4
  local direction=(-n "$PLM_NRM")
  if [[ $# -gt 0 ]]; then direction=("$@"); fi
  local center
  center=$(awk -v r="${res%% *}" 'BEGIN { c = (r - 1) / 2; print c, c }')
  local t0 t1 cpu
  local TIMEFORMAT='%U %S'
  t0=$(date +%s.%N)
  cpu=$( { time plastimatch drr -i exact -P preprocess -t raw -A cpu \
    --sad "$PLM_SAD" --sid "$PLM_SID" -r "$res" -z "$size" -c "$center" \
    "${direction[@]}" --vup "$PLM_VUP" -o "$PLM_ISO" -O "$prefix" "${plm_ct:-$work/ct.mha}" > "$log" 2>&1 ; } 2>&1 ) || {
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

# plastimatch for the many views: its own N-angle run (the gantry stepped by
# 360/N degrees about vup) as one process.
plm_views=""
if [[ ${#view_files[@]} -gt 0 ]]; then
  read -r _ plm_views _ < <(run_plastimatch "$PLM_RES" "$PLM_SIZE" "$work/plm_views" "$work/plastimatch_views.log" \
    -a "${#view_files[@]}" -N "$(awk -v n="${#view_files[@]}" 'BEGIN { print 360 / n }')")
fi
# Ray casting against the detector size, the same physical panel.
scaling_lines=()
for entry in $OURS_SCALING; do
  n=${entry%%:*} ours_t=${entry#*:}
  read -r plm_t _ _ < <(run_plastimatch "$n $n" "$PLM_SIZE" "$work/plm_scale" "$work/plastimatch_scale.log")
  scaling_lines+=("$(awk -v n="$n" -v o="$ours_t" -v p="$plm_t" \
    'BEGIN { printf "  %4d^2: ours %.4f s, plastimatch %.4f s (its Total time): %.2fx", n, o, p, p / o }')")
done
# Ray casting against the CT size: the same body and physical extent in
# fewer voxels, each CT made and timed by the bench (cached Siddon, best of
# $repeat) and rendered once by plastimatch, the main view and detector.
ct_lines=()
for entry in "${ct_sizes[@]}"; do
  read -r nx ny nz sx sy sz <<< "$entry"
  dir="$work/ct_$nx"
  mkdir -p "$dir"
  "$bench" --size "$nx" "$ny" "$nz" --spacing "$sx" "$sy" "$sz" --det "$det" --repeat "$repeat" --out "$dir" \
    --views 0 --no-itk --no-trilinear "${thread_args[@]}" "${extra[@]}" > "$dir/bench.log" 2>&1 || {
    echo "spinereg_bench_drr failed for the $nx x $ny x $nz CT:" >&2; cat "$dir/bench.log" >&2; exit 1; }
  ours_t=$(sed -n 's/^OURS_SIDDON_BEST=//p' "$dir/ours_times.sh")
  read -r plm_t _ _ < <(plm_ct="$dir/ct.mha" run_plastimatch "$PLM_RES" "$PLM_SIZE" "$dir/plm" "$dir/plastimatch.log")
  ct_lines+=("$(awk -v n="$nx x $ny x $nz" -v o="$ours_t" -v p="$plm_t" \
    'BEGIN { printf "  %-15s ours %.4f s, plastimatch %.4f s (its Total time): %.2fx", n, o, p, p / o }')")
done
ct_lines+=("$(awk -v n="${args[1]} x ${args[2]} x ${args[3]}" -v o="$OURS_SIDDON_BEST" -v p="$best_total" \
  'BEGIN { printf "  %-15s ours %.4f s, plastimatch %.4f s (its Total time): %.2fx (the main CT)", n, o, p, p / o }')")

echo
echo "== summary: plastimatch drr -i exact / ours, wall time, one run of this script (targets in brackets)"
if [[ -n "$ours_whole" ]]; then
  awk -v p="$best_wall" -v o="$ours_whole" 'BEGIN {
    printf "whole process, one view (spinereg drr vs plastimatch drr, read to write): %.3f s vs %.3f s: %.2fx [>= 5x]\n", o, p, p / o }'
fi
awk -v p="$best_total" -v o="$OURS_SIDDON_BEST" 'BEGIN {
  printf "ray casting only (ours cached Siddon vs its Total time): %.4f s vs %.4f s: %.2fx [>= 10x]\n", o, p, p / o }'
if [[ -n "$ours_views" && -n "$plm_views" ]]; then
  awk -v n="${#view_files[@]}" -v o="$ours_views" -v p1="$best_wall" -v pn="$plm_views" 'BEGIN {
    printf "%d views in one spinereg process, per view: %.4f s; vs plastimatch one process per view %.3f s: %.2fx [>= 10x];\n", n, o / n, p1, p1 / (o / n)
    printf "  vs plastimatch -a %d in one process, per view %.4f s: %.2fx\n", n, pn / n, (pn / n) / (o / n) }'
fi
if [[ ${#scaling_lines[@]} -gt 0 ]]; then
  echo "ray casting against the detector size (best of $repeat for ours, one plastimatch run each):"
  printf '%s\n' "${scaling_lines[@]}"
fi
echo "ray casting against the CT size, the same body, ${det}^2 detector (best of $repeat for ours, one plastimatch run each):"
printf '%s\n' "${ct_lines[@]}"
