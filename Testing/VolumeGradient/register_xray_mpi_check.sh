#!/bin/bash
# register-xray under mpirun gives the same transform as one process:
#   register_xray_mpi_check.sh SPINEREG MPIEXEC WORKDIR
# Makes a small phantom case, registers it (vgc) with cmaes and best-neighbor
# in one process (1 and 2 threads) and under `mpirun -np 2`, and compares
# the written transform files byte for byte.
set -euo pipefail
sr=$1
mpiexec=$2
w=$3
rm -rf "$w"
mkdir -p "$w"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export OMPI_MCA_btl_vader_single_copy_mechanism=none
"$sr" phantom --out "$w/case" --size small --seed 5 --levels L2-L4 --no-ultrasound --threads 2 > /dev/null
# a start 4 mm / 3 degrees away from the truth is the case's own init: identity
args=(register-xray --ct "$w/case/ct.nii.gz" --labels "$w/case/labels.nii.gz"
  --xray "$w/case/xray_ap.mha" --view "$w/case/view_ap.json"
  --xray "$w/case/xray_lat.mha" --view "$w/case/view_lat.json" --method vgc --seed 3)
status=0
for opt in cmaes best-neighbor; do
  "$sr" "${args[@]}" --optimizer $opt --threads 1 --out "$w/serial_$opt.tfm" --report "$w/serial_$opt.json"
  "$sr" "${args[@]}" --optimizer $opt --threads 2 --out "$w/threads2_$opt.tfm"
  "$mpiexec" --allow-run-as-root --oversubscribe -np 2 "$sr" "${args[@]}" --optimizer $opt --threads 1 \
    --out "$w/mpi2_$opt.tfm" --report "$w/mpi2_$opt.json"
  for other in threads2 mpi2; do
    if cmp -s "$w/serial_$opt.tfm" "$w/${other}_$opt.tfm"; then
      echo "$opt: $other result identical to the serial one"
    else
      echo "$opt: $other result DIFFERS from the serial one:" >&2
      diff "$w/serial_$opt.tfm" "$w/${other}_$opt.tfm" >&2 || true
      status=1
    fi
  done
  grep -q '"evaluations"' "$w/mpi2_$opt.json" || { echo "no report from the MPI run" >&2; status=1; }
done
exit $status
