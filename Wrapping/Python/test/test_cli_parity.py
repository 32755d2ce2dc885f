"""Python registrations give the `spinereg` CLI's results on the same inputs
(the same library calls with the same defaults), and the results' objects
(per-vertebra poses, transform files) hold what the library returned."""
import json
import os
import random
import subprocess

import numpy as np
import pytest

import spinereg


@pytest.fixture(scope="module")
def start(case, work):
    """A seeded start 5 mm / 5 degrees off the truth, as a transform file for the CLI."""
    truth = case.truth["global"]
    centre = truth.inverse().transform_point(truth.center)
    t = spinereg.perturbed_start(truth, centre, 5.0, 5.0, random.Random(2))
    path = os.path.join(work, "parity_start.tfm")
    t.write(path)
    return spinereg.RigidTransform.read(path), path  # what the CLI reads back, and its file


def run_cli(cli, *args):
    subprocess.run([cli, *args], check=True, capture_output=True)


def views_args(case):
    return ["--xray", case.path("xray_ap.mha"), "--view", case.path("view_ap.json"),
            "--xray", case.path("xray_lat.mha"), "--view", case.path("view_lat.json")]


def test_register_xray_equals_cli(cli, work, case, start):
    start, start_file = start
    out = os.path.join(work, "parity_xray.tfm")
    run_cli(cli, "register-xray", "--ct", case.path("ct.nii.gz"), *views_args(case), "--method", "nvgc",
            "--labels", case.path("labels.nii.gz"), "--level", "L3", "--init", start_file,
            "--out", out)
    r = spinereg.register_xray(case.ct, case.xrays, case.views, method="nvgc", labels=case.labels, level="L3",
                               init=start)
    np.testing.assert_allclose(r.matrix, spinereg.RigidTransform.read(out).matrix, atol=1e-9)
    assert spinereg.vertebra_tres(case, r.transform, [22])[22] < spinereg.vertebra_tres(case, start, [22])[22] / 3


def test_register_us_rigid_equals_cli(cli, work, case, start):
    start, start_file = start
    out = os.path.join(work, "parity_us.tfm")
    beam = ",".join(repr(x) for x in case.beam_direction)
    run_cli(cli, "register-us", "--ct", case.path("ct.nii.gz"), "--us", case.path("us.nii.gz"),
            "--labels", case.path("labels.nii.gz"), "--beam-direction=" + beam, "--mode", "rigid",
            "--init", start_file, "--out", out)
    r = spinereg.register_us(case.ct, case.us, case.beam_direction, labels=case.labels, init=start)
    np.testing.assert_allclose(r.matrix, spinereg.RigidTransform.read(out).matrix, atol=1e-9)
    assert r.evaluations > 100 and r.history[-1][1] == pytest.approx(r.metric_final)
    assert r.metric_final < r.metric_initial


def test_register_gaussian_equals_cli(cli, work, case, start):
    start, start_file = start
    out = os.path.join(work, "parity_gs.tfm")
    run_cli(cli, "register-gaussian", "--ct", case.path("ct.nii.gz"), "--labels", case.path("labels.nii.gz"),
            "--level", "L3", *views_args(case), "--init", start_file, "--out", out)
    r = spinereg.register_gaussian(case.ct, case.labels, "L3", case.xrays, case.views, init=start)
    np.testing.assert_allclose(r.matrix, spinereg.RigidTransform.read(out).matrix, atol=1e-9)
    assert r.number_of_gaussians > 0 and r.reconstruction.dimension == 3
    assert spinereg.vertebra_tres(case, r.transform, [22])[22] < spinereg.vertebra_tres(case, start, [22])[22] / 2


def test_register_us_groupwise_results(work, case, start):
    start = start[0]
    # A short budget (the full one takes seconds per vertebra): one pose per
    # vertebra, written as the CLI writes them.
    stages = []
    r = spinereg.register_us(case.ct, case.us, case.beam_direction, labels=case.labels, mode="groupwise",
                             init=start, sigma=1.0, evaluations_per_level=[150, 60], rigid={"first_level_runs": 1},
                             progress=lambda p: stages.append(p["stage"]))
    # The boundaries, and in between the rigid step's then the groupwise levels' iterations, in that order.
    assert stages[0] == "register" and stages[-1] == "done"
    inner = stages[1:-1]
    first_groupwise = next(i for i, s in enumerate(inner) if s.startswith("groupwise level"))
    assert first_groupwise > 0 and all(s.startswith("rigid level") for s in inner[:first_groupwise])
    assert all(s.startswith("groupwise level") for s in inner[first_groupwise:])
    assert sorted(r.vertebrae) == [20, 21, 22, 23, 24]
    d = os.path.join(work, "parity_gw")
    r.write_transforms(d)
    np.testing.assert_allclose(spinereg.RigidTransform.read(os.path.join(d, "rigid.tfm")).matrix, r.rigid.matrix,
                               atol=1e-9)
    for label, t in r.vertebrae.items():
        np.testing.assert_allclose(r.matrices[label], t.matrix)
        back = spinereg.RigidTransform.read(os.path.join(d, "vertebra_%d.tfm" % label))
        np.testing.assert_allclose(back.matrix, t.matrix, atol=1e-9)
    assert r.evaluations > 0 and len(r.history) > 2


def test_read_image_of_a_dicom_folder_equals_the_cli_conversion(work, cli):
    # The shared real DICOM CT (20 slices beside the checkout, when present): read_image of the folder
    # gives the voxels and geometry that `spinereg convert` writes.
    folder = os.path.join(os.path.dirname(__file__), "..", "..", "..", "..", "shared", "data", "totalseg-dicom-ct",
                          "dicom")
    if not os.path.isdir(folder):
        pytest.skip("no shared DICOM folder beside the checkout")
    converted = os.path.join(work, "dicom_ct.nii.gz")
    subprocess.run([cli, "convert", "--in", folder, "--out", converted], check=True, stdout=subprocess.DEVNULL)
    a, b = spinereg.read_image(folder), spinereg.read_image(converted)
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())
    np.testing.assert_allclose(a.origin, b.origin, atol=1e-4)
    np.testing.assert_allclose(a.spacing, b.spacing, atol=1e-6)
    assert a.to_numpy().min() <= -1000  # HU: the rescale was applied (air)


def test_evaluate_is_the_cli_protocol(case, cli, work):
    # spinereg.evaluate runs `spinereg evaluate`: the same numbers as the program's own --json.
    r = spinereg.evaluate("xray", case.directory, trials=2, seed=4, views="ap")
    out = os.path.join(work, "evaluate_cli.json")
    subprocess.run([cli, "evaluate", "xray", "--data", case.directory, "--trials", "2", "--seed", "4", "--views", "ap",
                    "--json", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(out) as f:
        expected = json.load(f)
    assert r["trials"] == 2 and len(r["trial_final_tre"]) == 2
    assert r["trial_initial_tre"] == expected["trial_initial_tre"]
    assert r["success_rate"] == expected["success_rate"]
    with pytest.raises(RuntimeError, match="--views"):
        spinereg.evaluate("xray", case.directory, trials=1, views="oblique")
    with pytest.raises(ValueError):
        spinereg.evaluate("ct", case.directory)
