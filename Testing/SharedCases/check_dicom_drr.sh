#!/usr/bin/env bash
# A CT read from a folder of DICOM slices must render the same DRR as the same
# CT written as NIfTI by `spinereg convert` (mean relative difference < 1e-3),
# and the DRR must see the CT. Exit 77 (skipped) without the DICOM folder.
#   check_dicom_drr.sh SPINEREG DICOM_DIR WORK
set -euo pipefail
spinereg=$1; dicom=$2; work=$3
if [ ! -d "$dicom" ]; then echo "skipped: no DICOM folder $dicom"; exit 77; fi
rm -rf "$work"; mkdir -p "$work"
"$spinereg" convert --in "$dicom" --out "$work/ct.nii.gz"
# An AP view through the CT's centre (from the NIfTI header's sform).
centre=$(/usr/bin/python3 - "$work/ct.nii.gz" <<'PY'
import gzip, struct, sys
h = gzip.open(sys.argv[1]).read(348)
dim = struct.unpack("<8h", h[40:56]); pix = struct.unpack("<8f", h[76:108])
srow = [struct.unpack("<4f", h[280 + 16 * r:296 + 16 * r]) for r in range(3)]
c = [(dim[1] - 1) / 2, (dim[2] - 1) / 2, (dim[3] - 1) / 2]
ras = [sum(srow[r][k] * c[k] for k in range(3)) + srow[r][3] for r in range(3)]
print("%.3f,%.3f,%.3f" % (-ras[0], -ras[1], ras[2]))  # NIfTI RAS -> ITK LPS
PY
)
"$spinereg" geometry --out "$work/view.json" --isocenter "$centre" --size 160,40 --spacing 4,4
"$spinereg" drr --ct "$dicom" --view "$work/view.json" --out "$work/drr_dicom.mha"
"$spinereg" drr --ct "$work/ct.nii.gz" --view "$work/view.json" --out "$work/drr_nifti.mha"
/usr/bin/python3 - "$work/drr_dicom.mha" "$work/drr_nifti.mha" <<'PY'
import struct, sys, zlib
def read(path):
    data = open(path, "rb").read()
    head, _, rest = data.partition(b"ElementDataFile = LOCAL\n")
    fields = dict(l.split(" = ", 1) for l in head.decode().splitlines() if " = " in l)
    if fields.get("CompressedData") == "True":
        rest = zlib.decompress(rest)
    return struct.unpack("<%df" % (len(rest) // 4), rest)
a, b = read(sys.argv[1]), read(sys.argv[2])
assert len(a) == len(b), "the two DRRs differ in size"
seen = sum(1 for v in a if v > 0)
rel = sum(abs(x - y) for x, y in zip(a, b)) / max(sum(abs(y) for y in b), 1e-30)
print("DICOM vs NIfTI DRR: %d of %d pixels see the CT, mean relative difference %.2e" % (seen, len(a), rel))
sys.exit(0 if seen > len(a) // 4 and rel < 1e-3 else 1)
PY
