#!/usr/bin/env python3
"""Times the same DRR from Python (spinereg.render_drr) and from C++
(spinereg_bench_render_drr: RenderDRR, the call behind `spinereg drr`) on one
case, and prints the ratio. Target (issue 26): Python costs at most 5 % more.

    PYTHONPATH=build/python /usr/bin/python3 Testing/Benchmarks/Python/bench_drr.py \\
        --bench build/bin/spinereg_bench_render_drr [--case DIR | --size full|small] [--repeat N]

Both sides run in turn (C++, Python, C++, Python, ...) so that a busy machine
slows both alike; each side reports its best and median of the runs. The
Python time is the whole call from Python: argument conversion, the GIL
release, RenderDRR, the CLI's "the view sees the CT" check and the wrapping
of the result. A benchmark, not a test: it prints numbers and only fails if a
side fails or the two DRRs differ.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

import spinereg


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", required=True, help="the spinereg_bench_render_drr executable")
    p.add_argument("--case", help="an existing case directory (ct.nii.gz, view_ap.json)")
    p.add_argument("--size", choices=["full", "small"], default="full", help="phantom to write without --case")
    p.add_argument("--work", default="bench-drr-work", help="where the phantom is written without --case")
    p.add_argument("--repeat", type=int, default=10, help="rounds (each: one C++ and one Python batch)")
    p.add_argument("--batch", type=int, default=3, help="renders per batch")
    p.add_argument("--method", default="siddon", choices=["siddon", "trilinear"])
    p.add_argument("--threads", type=int, default=0)
    a = p.parse_args()

    if a.case:
        case = spinereg.read_case(a.case)
    else:
        d = os.path.join(a.work, a.size)
        case = spinereg.read_case(d) if os.path.exists(os.path.join(d, "ct.nii.gz")) else \
            spinereg.phantom(d, size=a.size, ultrasound=False)
    ct_path, view_path = case.path("ct.nii.gz"), case.path("view_ap.json")
    ct, view = case.ct, case.views[0]

    cpp_ms, py_ms = [], []
    for _ in range(a.repeat):
        out = subprocess.run([a.bench, ct_path, view_path, str(a.batch), a.method, str(a.threads)],
                             check=True, capture_output=True, text=True).stdout
        cpp_ms.append(json.loads(out)["best_ms"])
        times = []
        for _ in range(a.batch):
            t0 = time.perf_counter()
            drr = spinereg.render_drr(ct, view, method=a.method, threads=a.threads)
            times.append((time.perf_counter() - t0) * 1000.0)
        py_ms.append(min(times))
    total = float(np.sum(drr.to_numpy(), dtype=np.float64))
    if not np.isclose(total, json.loads(out)["pixel_sum"], rtol=1e-12):
        sys.exit("bench_drr: the Python and C++ DRRs differ (pixel sums %.17g and %s)" % (total, out))

    size = "x".join(str(s) for s in view.size)
    ct_size = "x".join(str(s) for s in ct.size)
    best_cpp, best_py = min(cpp_ms), min(py_ms)
    med_cpp, med_py = statistics.median(cpp_ms), statistics.median(py_ms)
    print("DRR %s, %s detector, CT %s, %d rounds of %d renders" % (a.method, size, ct_size, a.repeat, a.batch))
    print("  C++    best %8.2f ms  median of round bests %8.2f ms" % (best_cpp, med_cpp))
    print("  Python best %8.2f ms  median of round bests %8.2f ms" % (best_py, med_py))
    print("  Python / C++: best %.3f, median %.3f (target <= 1.05)" % (best_py / best_cpp, med_py / med_cpp))


if __name__ == "__main__":
    main()
