#!/usr/bin/env python3
"""SpineReg from Python: read a case, register the CT to its two X-rays, and
plot the result.

    build/bin/spinereg phantom --out case --size small      # or any case folder
    PYTHONPATH=build/python /usr/bin/python3 Examples/Python/register_case.py case [--out overlay.png]

Steps (each one library call, the same as the `spinereg` command line's):
 1. read the case: the CT (HU), the AP and lateral X-rays with their views
    (view_*.json) and the true pose (truth.json), as NumPy-convertible images;
 2. start from the truth seen through a seeded +-8 mm / +-8 degree offset (the
    evaluation protocol's random start), and register with VGC;
 3. report the TRE per vertebra before and after, and write the result as an
    ITK transform file;
 4. plot each X-ray with the DRR edges at the start and at the result
    (matplotlib, when it is installed).
"""
import argparse
import random
import sys

import numpy as np

import spinereg


def edges(image):
    """Gradient magnitude of a 2D array, normalised to [0, 1]."""
    gy, gx = np.gradient(image)
    g = np.hypot(gx, gy)
    return g / g.max() if g.max() > 0 else g


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", help="a case directory (spinereg phantom --out DIR)")
    p.add_argument("--out", default="overlay.png", help="the figure (PNG)")
    p.add_argument("--tfm", default="T_python.tfm", help="the registration result (ITK transform)")
    p.add_argument("--method", default="vgc", choices=["vrt", "vgr", "vgc", "nvgc"])
    p.add_argument("--seed", type=int, default=1, help="seed of the random start")
    a = p.parse_args()

    # 1. The case. Images come as spinereg.Image (ITK images with spacing,
    # origin, direction); .to_numpy() gives arrays indexed [z, y, x] (X-rays [row, column]).
    case = spinereg.read_case(a.case)
    truth = case.truth["global"]
    print("CT %s voxels of %s mm; X-rays %s" % (case.ct.size, case.ct.spacing, [v.size for v in case.views]))

    # 2. A random start about the spine's centre in the world, then the registration.
    centre = truth.inverse().transform_point(truth.center)
    start = spinereg.perturbed_start(truth, centre, 8.0, 8.0, random.Random(a.seed))
    before = spinereg.vertebra_tres(case, start)

    def progress(p):
        print("  %-8s %3.0f %%" % (p["stage"], 100 * p["fraction"]))

    result = spinereg.register_xray(case.ct, case.xrays, case.views, method=a.method, init=start,
                                    progress=progress)

    # 3. TRE per vertebra (the protocol's: RMS over its bounding-box corners).
    after = spinereg.vertebra_tres(case, result.transform)
    print("%s: %d evaluations, %.1f s, metric %.4f -> %.4f" % (a.method, result.evaluations, result.seconds,
                                                                result.metric_initial, result.metric_final))
    for label in sorted(after):
        print("  %-4s TRE %6.2f mm -> %5.2f mm" % (spinereg.vertebra_name(label), before[label], after[label]))
    result.write_tfm(a.tfm)
    print("wrote %s; world-to-CT matrix:\n%s" % (a.tfm, np.array2string(result.matrix, precision=3)))

    # 4. The overlay: each X-ray with the edges of the DRR at the start (red)
    # and at the result (green).
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed (apt-get install python3-matplotlib): no plot")
        return 0
    fig, axes = plt.subplots(1, len(case.views), figsize=(6 * len(case.views), 6))
    for ax, xray, view, name in zip(np.atleast_1d(axes), case.xrays, case.views, ("AP", "lateral")):
        ax.imshow(xray.to_numpy(), cmap="gray")
        for pose, colour in ((start, "red"), (result.transform, "lime")):
            drr = spinereg.render_drr(case.ct, view, transform=pose, threshold=150.0)
            ax.contour(edges(drr.to_numpy()), levels=[0.25], colors=colour, linewidths=0.7)
        ax.set_title("%s: start (red), %s result (green)" % (name, a.method))
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(a.out, dpi=100, bbox_inches="tight")
    print("wrote %s" % a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
