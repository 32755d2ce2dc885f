#!/usr/bin/env python3
"""Checks a --report JSON of a register command against docs/formats.md.

    spinereg_report_check.py REPORT.json [REPORT.json ...]

Each report must hold the contract's keys with the right types, and the
convergence history every register command writes: "history" is a non-empty
list of [evaluations, best value so far] pairs with non-decreasing evaluation
counts, at most "evaluations", values non-increasing within each stage
("history_stage_starts": increasing indices into history, starting at 0), and
the last value equal to "metric_final". Exit 1 with a message on the first
violation."""
import json
import math
import sys


def check(path):
    with open(path) as f:
        r = json.load(f)
    for key, kind in (("metric_initial", (int, float)), ("metric_final", (int, float)),
                      ("evaluations", int), ("seconds", (int, float)), ("converged", bool),
                      ("stop_reason", str), ("history", list), ("history_stage_starts", list)):
        if key not in r:
            return "missing key " + key
        if not isinstance(r[key], kind) or (kind == int and isinstance(r[key], bool)):
            return "key %s has the wrong type (%r)" % (key, r[key])
    for key in ("metric_initial", "metric_final", "seconds"):
        if not math.isfinite(r[key]):
            return key + " is not finite"
    if r["evaluations"] < 1 or r["seconds"] <= 0:
        return "evaluations or seconds not positive"
    h = r["history"]
    if not h:
        return "empty history"
    starts = r["history_stage_starts"] or [0]
    if starts[0] != 0 or any(b <= a for a, b in zip(starts, starts[1:])) or starts[-1] >= len(h):
        return "history_stage_starts %r do not index the history" % starts
    for k, (n, v) in enumerate(h):
        if not math.isfinite(v):
            return "history value %d is not finite" % k
        if k and n < h[k - 1][0]:
            return "history evaluation counts decrease at entry %d" % k
        if k and k not in starts and v > h[k - 1][1] + 1e-12 * max(1.0, abs(v)):
            return "history value increases within a stage at entry %d" % k
    if h[-1][0] > r["evaluations"]:
        return "history counts %d evaluations, more than evaluations = %d" % (h[-1][0], r["evaluations"])
    if abs(h[-1][1] - r["metric_final"]) > 1e-9 * max(1.0, abs(r["metric_final"])):
        return "history ends at %r, not at metric_final %r" % (h[-1][1], r["metric_final"])
    return None


status = 0
for p in sys.argv[1:]:
    try:
        problem = check(p)
    except (OSError, ValueError, TypeError) as e:
        problem = "unreadable: %s" % e
    print(("FAIL: %s: %s" % (p, problem)) if problem else ("ok: " + p))
    status |= problem is not None
sys.exit(status)
