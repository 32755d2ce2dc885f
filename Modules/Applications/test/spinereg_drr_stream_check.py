#!/usr/bin/env python3
"""spinereg drr reads an uncompressed MetaImage CT in pieces (streamed into the
DRR's attenuation cache) and any other CT whole: both must give the same DRR,
bit for bit, one view (--out) and several (--out-dir). A CT of integer HU
must give the same DRR whether its file stores them as 16-bit integers
(streamed as they are), as float (streamed), or compressed (read whole).

    spinereg_drr_stream_check.py SPINEREG CASE WORK
"""
import array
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


def write_metaimage(path, like, element_type, values, compress):
    """A MetaImage with the header of `like` (a MetaImage path), the given element type and pixels."""
    with open(like, "rb") as f:
        head, _, _ = f.read().partition(b"ElementDataFile")
    keep = [l for l in head.decode().splitlines()
            if l.split("=")[0].strip() not in ("CompressedData", "CompressedDataSize", "ElementType")]
    raw = values.tobytes()
    body = zlib.compress(raw) if compress else raw
    extra = ["CompressedData = True", "CompressedDataSize = %d" % len(body)] if compress else ["CompressedData = False"]
    with open(path, "wb") as f:
        f.write(("\n".join(keep + extra + ["ElementType = " + element_type, "ElementDataFile = LOCAL"]) + "\n").encode())
        f.write(body)


hu = array.array("f")
hu.frombytes(pixels(os.path.join(work, "ct.mha")))
rounded = array.array("h", (max(-32768, min(32767, round(v))) for v in hu))
write_metaimage(os.path.join(work, "ct_int_float.mha"), os.path.join(work, "ct.mha"), "MET_FLOAT",
                array.array("f", rounded), False)
write_metaimage(os.path.join(work, "ct_int_short.mha"), os.path.join(work, "ct.mha"), "MET_SHORT", rounded, False)
write_metaimage(os.path.join(work, "ct_int_short_z.mha"), os.path.join(work, "ct.mha"), "MET_SHORT", rounded, True)

views = [os.path.join(case, "view_ap.json"), os.path.join(case, "view_lat.json")]
failures = 0
checks = 0
for ct in ("ct.nii.gz", "ct.mha", "ct_int_float.mha", "ct_int_short.mha", "ct_int_short_z.mha"):
    source = os.path.join(case if ct.endswith(".gz") else work, ct)
    run("drr", "--ct", source, "--view", views[0], "--out", os.path.join(work, ct + ".drr.mha"), "--threshold", "-500")
    run("drr", "--ct", source, "--view", views[0], "--view", views[1], "--out-dir", os.path.join(work, ct + ".views"),
        "--threshold", "-500")
for first, second, what in (("ct.nii.gz", "ct.mha", "whole and streamed CT"),
                            ("ct_int_float.mha", "ct_int_short.mha", "integer HU as float and as 16-bit"),
                            ("ct_int_float.mha", "ct_int_short_z.mha", "integer HU streamed and read whole")):
    for name in ("drr.mha", "views/view_ap.mha", "views/view_lat.mha"):
        a = pixels(os.path.join(work, first + "." + name))
        b = pixels(os.path.join(work, second + "." + name))
        same = a == b and len(a) > 0 and any(a)
        print("%-4s %s: %s %s" % ("ok" if same else "FAIL", name, what, "agree" if same else "differ"))
        failures += not same
        checks += 1
print("drr stream check: %d passed, %d failed" % (checks - failures, failures))
sys.exit(1 if failures else 0)
