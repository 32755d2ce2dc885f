"""Registrations on the small phantom recover the true pose from a perturbed start."""
import os
import random
import threading
import time

import numpy as np
import pytest

import spinereg


def mean_tre(case, transform):
    return float(np.mean(list(spinereg.vertebra_tres(case, transform).values())))


def test_register_xray_recovers_the_pose(case, work):
    truth = case.truth["global"]
    centre = truth.inverse().transform_point(truth.center)
    start = spinereg.perturbed_start(truth, centre, 8.0, 8.0, random.Random(5))
    assert mean_tre(case, start) > 4.0
    stages = []
    r = spinereg.register_xray(case.ct, case.xrays, case.views, method="vgc", init=start,
                               progress=lambda p: stages.append((p["stage"], p["fraction"])))
    assert mean_tre(case, r.transform) < 1.5, r.transform
    assert stages[0] == ("prepare", 0.0) and stages[-1] == ("done", 1.0)
    # In between, one report per iteration from the library, its fraction of the budget non-decreasing.
    iterations = [f for s, f in stages if s.startswith("stage ")]
    assert len(iterations) > 3 and iterations == sorted(iterations) and 0.0 < iterations[-1] <= 1.0
    assert r.evaluations > 10 and len(r.history) > 2 and r.history[-1][1] == pytest.approx(r.metric_final)
    assert r.metric_final < r.metric_initial and r.seconds > 0
    np.testing.assert_allclose(r.matrix, r.transform.matrix)
    tfm = os.path.join(work, "xray.tfm")
    r.write_tfm(tfm)
    np.testing.assert_allclose(spinereg.RigidTransform.read(tfm).matrix, r.matrix, atol=1e-9)
    assert '"metric_final"' in r.to_json()


def test_an_error_in_a_registration_progress_callback_is_raised(case):
    # Raised inside the library's iterations, kept, and raised once the call returns.
    calls = []

    def fail(p):
        calls.append(p)
        if "evaluations" in p:
            raise KeyError("stop here")

    with pytest.raises(KeyError, match="stop here"):
        spinereg.register_xray(case.ct, case.xrays, case.views, method="vgc", progress=fail)
    assert any("evaluations" in p and "best" in p and "seconds" in p for p in calls)


def test_register_xray_options_are_applied(case):
    # A budget of 20 evaluations stops the search early: the option reaches the library.
    r = spinereg.register_xray(case.ct, case.xrays, case.views, method="vgc", max_evaluations=20)
    assert r.evaluations <= 20 + 13  # the budget, plus at most one population of the best-neighbour search


def test_registration_releases_the_gil(case):
    # While a registration runs in another thread, this thread keeps running
    # Python: the call released the GIL (held, it would block this loop).
    done = threading.Event()
    result = {}

    def work():
        result["r"] = spinereg.register_xray(case.ct, case.xrays, case.views, method="vgc")
        done.set()

    t = threading.Thread(target=work)
    t.start()
    ticks = 0
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    assert result["r"].evaluations > 100
    assert ticks >= 50, ticks
