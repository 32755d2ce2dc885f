"""A DRR from Python equals the `spinereg drr` output on the same inputs."""
import os
import subprocess

import numpy as np
import pytest

import spinereg


def cli_drr(cli, work, case, name, *extra):
    out = os.path.join(work, name)
    subprocess.run([cli, "drr", "--ct", case.path("ct.nii.gz"), "--view", case.path("view_ap.json"), "--out", out,
                    *extra], check=True, capture_output=True)
    return spinereg.read_image(out).to_numpy()


@pytest.mark.parametrize("method", ["siddon", "trilinear"])
def test_drr_equals_cli(cli, work, case, method):
    expected = cli_drr(cli, work, case, "cli_drr_%s.mha" % method, "--method", method)
    drr = spinereg.render_drr(case.ct, case.views[0], method=method)
    assert drr.dimension == 2 and list(drr.size) == list(case.views[0].size)
    a = drr.to_numpy()
    assert a.shape == expected.shape and a.max() > 1.0  # the spine is in view
    np.testing.assert_array_equal(a, expected)


def test_drr_with_transform_equals_cli(cli, work, case):
    t = spinereg.RigidTransform.from_parameters((0.0, 0.0, 0.0), (0.05, 0.0, -0.1), (5.0, -3.0, 2.0))
    tfm = os.path.join(work, "drr_pose.tfm")
    t.write(tfm)
    expected = cli_drr(cli, work, case, "cli_drr_pose.mha", "--transform", tfm, "--threshold", "-500")
    a = spinereg.render_drr(case.ct, case.path("view_ap.json"), transform=t.matrix, threshold=-500).to_numpy()
    np.testing.assert_array_equal(a, expected)
    # ... and the pose matters: the identity gives another image.
    assert not np.array_equal(a, spinereg.render_drr(case.ct, case.views[0], threshold=-500).to_numpy())
