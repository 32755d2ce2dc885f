#!/usr/bin/env python3
"""The bad-input suite: spinereg given malformed views, transforms, label maps,
images, truncated files and unusable folders. Every case must end with a
non-zero exit (not a crash), exactly one line on stderr of the form
"spinereg <command>: error: ..." that names the problem (a regular
expression per case), and no output file or folder.

    spinereg_bad_input_suite.py SPINEREG CASE WORK

CASE is a small phantom case (spinereg phantom --size small), WORK an empty
scratch folder. Prints one line per case and how many cases it ran.
"""
import gzip
import os
import re
import shutil
import struct
import subprocess
import sys
import zlib

spinereg, case, work = sys.argv[1:4]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)


def w(name):
    return os.path.join(work, name)


def c(name):
    return os.path.join(case, name)


# ------------------------------------------------------------ MetaImage files


def read_mha(path):
    """Header (ordered key/value list) and raw pixel bytes of a MetaImage."""
    with open(path, "rb") as f:
        data = f.read()
    header, pos = [], 0
    while True:
        end = data.index(b"\n", pos)
        key, _, value = data[pos:end].decode().partition("=")
        header.append((key.strip(), value.strip()))
        pos = end + 1
        if key.strip() == "ElementDataFile":
            break
    pixels = data[pos:]
    if dict(header).get("CompressedData") == "True":
        pixels = zlib.decompress(pixels)
    return header, pixels


def write_mha(path, header, pixels, **changes):
    values = dict(header)
    values.update({k: str(v) for k, v in changes.items()})
    values["CompressedData"] = "False"
    values.pop("CompressedDataSize", None)
    keys = [k for k, _ in header if k in values] + [k for k in changes if k not in dict(header)]
    keys = [k for k in keys if k != "ElementDataFile"] + ["ElementDataFile"]
    values["ElementDataFile"] = "LOCAL"
    with open(path, "wb") as f:
        for k in keys:
            f.write(("%s = %s\n" % (k, values[k])).encode())
        f.write(pixels)


def floats(pixels):
    return list(struct.unpack("<%df" % (len(pixels) // 4), pixels))


def pack_floats(values):
    return struct.pack("<%df" % len(values), *values)


def run(args):
    return subprocess.run([spinereg] + args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


# The case's CT and labels as uncompressed float MetaImages on the CT grid.
assert run(["convert", "--in", c("ct.nii.gz"), "--out", w("ct.mha")]).returncode == 0
assert run(["convert", "--in", c("labels.nii.gz"), "--out", w("labels_float.mha")]).returncode == 0
ct_header, ct_pixels = read_mha(w("ct.mha"))
lab_header, lab_pixels = read_mha(w("labels_float.mha"))
voxels = floats(ct_pixels)

nan_ct = list(voxels)
nan_ct[len(nan_ct) // 2] = float("nan")
write_mha(w("nan_ct.mha"), ct_header, pack_floats(nan_ct))
open(w("zero_bytes.nii.gz"), "wb").close()
write_mha(w("zero_size.mha"), ct_header, b"", DimSize="0 0 0")
with open(c("ct.nii.gz"), "rb") as f:
    whole = f.read()
with open(w("truncated_ct.nii.gz"), "wb") as f:
    f.write(whole[: len(whole) // 2])
write_mha(w("truncated_ct.mha"), ct_header, ct_pixels[: len(ct_pixels) // 3])
with open(w("corrupt_ct.nii.gz"), "wb") as f:
    damaged = bytearray(whole)
    damaged[len(damaged) // 2] ^= 0xFF
    f.write(bytes(damaged))
with open(w("text.nii.gz"), "w") as f:
    f.write("this is not an image\n")
os.makedirs(w("no_dicom"), exist_ok=True)
with open(w("no_dicom/readme.txt"), "w") as f:
    f.write("no DICOM here\n")

labels = floats(lab_pixels)
write_mha(w("labels_empty.mha"), lab_header, pack_floats([0.0] * len(labels)))
half = list(labels)
first = next(i for i, v in enumerate(half) if v > 0)
half[first] += 0.5
write_mha(w("labels_fraction.mha"), lab_header, pack_floats(half))
offset = [float(x) for x in dict(lab_header)["Offset"].split()]
write_mha(w("labels_shifted.mha"), lab_header, lab_pixels, Offset=" ".join(str(x + 7.0) for x in offset))

xr_header, xr_pixels = read_mha(c("xray_ap.mha"))
xr = floats(xr_pixels)
xr[len(xr) // 3] = float("inf")
write_mha(w("xray_inf.mha"), xr_header, pack_floats(xr))

with open(w("view_not_json.json"), "w") as f:
    f.write("{ source: [0, -700, 0 ")
with open(w("view_no_detector.json"), "w") as f:
    f.write('{"source": [0, -700, 0]}\n')
with open(w("view_bad_size.json"), "w") as f:
    f.write('{"source": [0, -700, 0], "detector": {"origin": [0,400,0], "u": [1,0,0], "v": [0,0,-1], '
            '"spacing": [1,1], "size": ["big", 8]}}\n')
with open(w("view_zero_spacing.json"), "w") as f:
    f.write('{"source": [0, -700, 0], "detector": {"origin": [0,400,0], "u": [1,0,0], "v": [0,0,-1], '
            '"spacing": [0,1], "size": [8,8]}}\n')

shutil.copy(c("view_ap.json"), w("view_ap.json"))  # the stem of the case's own AP view

tfm = "#Insight Transform File V1.0\n#Transform 0\nTransform: %s\nParameters: %s\nFixedParameters: 0 0 0\n"
with open(w("affine.tfm"), "w") as f:
    f.write(tfm % ("AffineTransform_double_3_3", "1.2 0 0 0 1 0 0 0 1 0 0 0"))
with open(w("nan.tfm"), "w") as f:
    f.write(tfm % ("Euler3DTransform_double_3_3", "0 nan 0 0 0 0"))
with open(w("short.tfm"), "w") as f:
    f.write(tfm % ("Euler3DTransform_double_3_3", "0 0 0 0 0"))
with open(w("not_a_transform.tfm"), "w") as f:
    f.write("hello\n")

view = c("view_ap.json")
xray = c("xray_ap.mha")
drr = ["drr", "--view", view]
xreg = ["register-xray", "--xray", xray, "--view", view, "--method", "vgc", "--max-evaluations", "5"]
usreg = ["register-us", "--ct", c("ct.nii.gz"), "--beam-direction", "0,-1,0"]

# (name, arguments, what the message must name, output that must not appear)
cases = [
    ("CT with a NaN voxel", drr + ["--ct", w("nan_ct.mha"), "--out", w("o.mha")], r"non-finite|NaN", w("o.mha")),
    ("CT of zero bytes", drr + ["--ct", w("zero_bytes.nii.gz"), "--out", w("o.mha")], r"empty \(0 bytes\)", w("o.mha")),
    ("CT of zero voxels", drr + ["--ct", w("zero_size.mha"), "--out", w("o.mha")], r"zero_size.mha", w("o.mha")),
    ("2D image as the CT", drr + ["--ct", xray, "--out", w("o.mha")], r"dimensions", w("o.mha")),
    ("truncated .nii.gz CT", drr + ["--ct", w("truncated_ct.nii.gz"), "--out", w("o.mha")], r"truncated",
     w("o.mha")),
    ("truncated .mha CT", drr + ["--ct", w("truncated_ct.mha"), "--out", w("o.mha")], r"truncated", w("o.mha")),
    ("damaged gzip stream", drr + ["--ct", w("corrupt_ct.nii.gz"), "--out", w("o.mha")], r"corrupt|damaged",
     w("o.mha")),
    ("text file as the CT", drr + ["--ct", w("text.nii.gz"), "--out", w("o.mha")], r"no ITK image reader",
     w("o.mha")),
    ("missing CT", drr + ["--ct", w("none.nii.gz"), "--out", w("o.mha")], r"no such readable file", w("o.mha")),
    ("folder without DICOM", drr + ["--ct", w("no_dicom"), "--out", w("o.mha")], r"no DICOM series", w("o.mha")),
    ("--series with a file", drr + ["--ct", c("ct.nii.gz"), "--series", "1.2.3", "--out", w("o.mha")],
     r"--series", w("o.mha")),
    ("view not JSON", ["drr", "--ct", c("ct.nii.gz"), "--view", w("view_not_json.json"), "--out", w("o.mha")],
     r"view_not_json.json", w("o.mha")),
    ("view without detector", ["drr", "--ct", c("ct.nii.gz"), "--view", w("view_no_detector.json"), "--out",
                               w("o.mha")], r"detector", w("o.mha")),
    ("view size not a number", ["drr", "--ct", c("ct.nii.gz"), "--view", w("view_bad_size.json"), "--out",
                                w("o.mha")], r"size", w("o.mha")),
    ("view of zero spacing", ["drr", "--ct", c("ct.nii.gz"), "--view", w("view_zero_spacing.json"), "--out",
                              w("o.mha")], r"spacing", w("o.mha")),
    ("scaling affine as --init", xreg + ["--ct", c("ct.nii.gz"), "--init", w("affine.tfm"), "--out", w("o.tfm")],
     r"affine.tfm", w("o.tfm")),
    ("transform with NaN", xreg + ["--ct", c("ct.nii.gz"), "--init", w("nan.tfm"), "--out", w("o.tfm")],
     r"nan.tfm", w("o.tfm")),
    ("transform with 5 parameters", xreg + ["--ct", c("ct.nii.gz"), "--init", w("short.tfm"), "--out",
                                            w("o.tfm")], r"short.tfm", w("o.tfm")),
    ("text as a transform", xreg + ["--ct", c("ct.nii.gz"), "--init", w("not_a_transform.tfm"), "--out",
                                    w("o.tfm")], r"not_a_transform.tfm", w("o.tfm")),
    ("X-ray with infinity", ["register-xray", "--ct", c("ct.nii.gz"), "--xray", w("xray_inf.mha"), "--view", view,
                             "--method", "vgc", "--out", w("o.tfm")], r"non-finite", w("o.tfm")),
    ("3D image as the X-ray", ["register-xray", "--ct", c("ct.nii.gz"), "--xray", c("ct.nii.gz"), "--view", view,
                               "--method", "vgc", "--out", w("o.tfm")], r"dimensions", w("o.tfm")),
    ("empty label map", xreg + ["--ct", c("ct.nii.gz"), "--labels", w("labels_empty.mha"), "--level", "L3",
                                "--out", w("o.tfm")], r"label", w("o.tfm")),
    ("label map with a fraction", xreg + ["--ct", c("ct.nii.gz"), "--labels", w("labels_fraction.mha"), "--level",
                                          "L3", "--out", w("o.tfm")], r"integers", w("o.tfm")),
    ("label map on another grid", xreg + ["--ct", c("ct.nii.gz"), "--labels", w("labels_shifted.mha"), "--level",
                                          "L3", "--out", w("o.tfm")], r"grid|match", w("o.tfm")),
    ("truncated ultrasound", usreg + ["--us", w("truncated_ct.nii.gz"), "--mode", "rigid", "--out", w("o.tfm")],
     r"truncated", w("o.tfm")),
    ("--out in a missing folder", drr + ["--ct", c("ct.nii.gz"), "--out", w("missing/o.mha")], r"does not exist",
     w("missing")),
    ("--report in a missing folder", xreg + ["--ct", c("ct.nii.gz"), "--out", w("o.tfm"), "--report",
                                             w("missing/r.json")], r"--report", w("o.tfm")),
    ("--out is a folder", drr + ["--ct", c("ct.nii.gz"), "--out", w("no_dicom")], r"is a folder", w("o.mha")),
    ("negative --threads", drr + ["--ct", c("ct.nii.gz"), "--out", w("o.mha"), "--threads", "-1"], r"--threads",
     w("o.mha")),
    ("--max-evaluations not a number", xreg[:-2] + ["--ct", c("ct.nii.gz"), "--max-evaluations", "many", "--out",
                                                    w("o.tfm")], r"--max-evaluations", w("o.tfm")),
    ("NaN --beam-direction", usreg[:-2] + ["--us", c("us.nii.gz"), "--beam-direction", "nan,1,0", "--mode", "rigid",
                                           "--out", w("o.tfm")],
     r"--beam-direction", w("o.tfm")),
    ("negative --photons", ["phantom", "--out", w("bad_case"), "--size", "small", "--photons", "-5"],
     r"--photons", w("bad_case")),
    ("phantom --kvp 0", ["phantom", "--out", w("bad_case"), "--size", "small", "--kvp", "0"], r"--kvp",
     w("bad_case")),
    ("unknown option", drr + ["--ct", c("ct.nii.gz"), "--out", w("o.mha"), "--colour", "red"], r"--colour",
     w("o.mha")),
    ("--out-dir together with --out", drr + ["--ct", c("ct.nii.gz"), "--out", w("o.mha"), "--out-dir", w("views")],
     r"--out-dir", w("views")),
    ("--out with two views", drr + ["--ct", c("ct.nii.gz"), "--view", c("view_lat.json"), "--out", w("o.mha")],
     r"--out-dir", w("o.mha")),
    ("two views with one stem", drr + ["--ct", c("ct.nii.gz"), "--view", w("view_ap.json"), "--out-dir",
                                       w("views")], r"view_ap.mha", w("views")),
    ("--out-dir is a file", drr + ["--ct", c("ct.nii.gz"), "--out-dir", w("text.nii.gz")], r"is a file",
     w("views")),
    ("--out-dir view missing", drr + ["--ct", c("ct.nii.gz"), "--view", w("none.json"), "--out-dir", w("views")],
     r"none.json", w("views")),
]

progress = re.compile(r"^spinereg [a-z -]+: .* +[0-9]+%$")
failures = []
for name, args, pattern, output in cases:
    r = run(args)
    lines = [l for l in r.stderr.splitlines() if l.strip() and not progress.match(l)]
    problems = []
    if r.returncode == 0:
        problems.append("exit 0")
    elif r.returncode < 0 or r.returncode >= 128:
        problems.append("crashed (exit %d)" % r.returncode)
    if len(lines) != 1:
        problems.append("%d lines on stderr" % len(lines))
    elif not re.match(r"^spinereg [a-z-]+: error: ", lines[0]):
        problems.append("not a spinereg error line")
    elif not re.search(pattern, lines[0], re.IGNORECASE):
        problems.append("the message does not name the problem (/%s/)" % pattern)
    if os.path.exists(output):
        problems.append("%s was written" % os.path.basename(output))
        shutil.rmtree(output, ignore_errors=True) if os.path.isdir(output) else os.remove(output)
    leftovers = [f for f in os.listdir(work) if ".tmp" in f]
    if leftovers:
        problems.append("temporary files left: %s" % leftovers)
    message = lines[0] if len(lines) == 1 else " | ".join(lines)
    print("%-4s %-32s %s" % ("ok" if not problems else "FAIL", name, message if not problems else
                             "; ".join(problems) + " :: " + message))
    if problems:
        failures.append(name)

print("bad-input suite: %d cases, %d handled, %d failed" % (len(cases), len(cases) - len(failures), len(failures)))
sys.exit(1 if failures else 0)
