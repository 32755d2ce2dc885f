#!/usr/bin/env python3
"""spinereg drr reads an uncompressed MetaImage CT in pieces (streamed into the
DRR's attenuation cache) and any other CT whole: both must give the same DRR,
bit for bit, one view (--out) and several (--out-dir).

    spinereg_drr_stream_check.py SPINEREG CASE WORK
"""
import os
import shutil
import subprocess
import sys
import zlib

spinereg, case, work = sys.argv[1:4]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)


def run(*args):
    r = subprocess.run([spinereg, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit("spinereg %s failed: %s" % (" ".join(args), r.stderr.strip()))


def pixels(path):
    """The pixel bytes of a MetaImage (decompressed)."""
    with open(path, "rb") as f:
        data = f.read()
    pos, header = 0, {}
    while True:
        end = data.index(b"\n", pos)
        key, _, value = data[pos:end].decode().partition("=")
        header[key.strip()] = value.strip()
        pos = end + 1
        if key.strip() == "ElementDataFile":
            break
    raw = data[pos:]
    return zlib.decompress(raw) if header.get("CompressedData") == "True" else raw


# An uncompressed float MetaImage of the case's CT (convert writes it compressed).
run("convert", "--in", os.path.join(case, "ct.nii.gz"), "--out", os.path.join(work, "ct_z.mha"))
with open(os.path.join(work, "ct_z.mha"), "rb") as f:
    data = f.read()
head, _, _ = data.partition(b"ElementDataFile")
lines = [l for l in head.decode().splitlines() if l.split("=")[0].strip() not in ("CompressedData", "CompressedDataSize")]
with open(os.path.join(work, "ct.mha"), "wb") as f:
    f.write(("\n".join(lines + ["CompressedData = False", "ElementDataFile = LOCAL"]) + "\n").encode())
    f.write(pixels(os.path.join(work, "ct_z.mha")))

views = [os.path.join(case, "view_ap.json"), os.path.join(case, "view_lat.json")]
failures = 0
for ct in ("ct.nii.gz", "ct.mha"):
    source = os.path.join(case if ct.endswith(".gz") else work, ct)
    run("drr", "--ct", source, "--view", views[0], "--out", os.path.join(work, ct + ".drr.mha"), "--threshold", "-500")
    run("drr", "--ct", source, "--view", views[0], "--view", views[1], "--out-dir", os.path.join(work, ct + ".views"),
        "--threshold", "-500")
for name in ("drr.mha", "views/view_ap.mha", "views/view_lat.mha"):
    a = pixels(os.path.join(work, "ct.nii.gz." + name))
    b = pixels(os.path.join(work, "ct.mha." + name))
    same = a == b and len(a) > 0
    print("%-4s %s: whole and streamed CT %s" % ("ok" if same else "FAIL", name, "agree" if same else "differ"))
    failures += not same
print("drr stream check: %d passed, %d failed" % (3 - failures, failures))
sys.exit(1 if failures else 0)
