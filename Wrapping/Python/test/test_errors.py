"""Bad input raises a Python exception with the library's message."""
import os

import numpy as np
import pytest

import spinereg


def test_wrong_shapes_and_geometry():
    with pytest.raises(ValueError, match="2D or 3D"):
        spinereg.Image.from_numpy(np.zeros(5, np.float32))
    with pytest.raises(ValueError, match="2D or 3D"):
        spinereg.Image.from_numpy(np.zeros((2, 2, 2, 2), np.float32))
    with pytest.raises(ValueError, match="empty"):
        spinereg.Image.from_numpy(np.zeros((0, 3, 3), np.float32))
    with pytest.raises(ValueError, match="spacing must hold 3"):
        spinereg.Image.from_numpy(np.zeros((2, 2, 2), np.float32), spacing=(1.0, 1.0))
    with pytest.raises(ValueError, match="positive"):
        spinereg.Image.from_numpy(np.zeros((2, 2), np.float32), spacing=(1.0, -1.0))
    with pytest.raises(ValueError, match="invertible"):
        spinereg.Image.from_numpy(np.zeros((2, 2), np.float32), direction=np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"\[0, 255\]"):
        spinereg.Image.from_numpy(np.array([[300, 1]]), pixel_type="uint8")
    with pytest.raises(ValueError, match="4x4"):
        spinereg.RigidTransform.from_matrix(np.eye(3))
    with pytest.raises(ValueError, match="rigid|orthonormal|not"):
        spinereg.RigidTransform.from_matrix(np.diag([2.0, 1.0, 1.0, 1.0]))


def test_missing_files(work):
    with pytest.raises(FileNotFoundError):
        spinereg.read_image(os.path.join(work, "none.nii.gz"))
    with pytest.raises(RuntimeError, match="none.json"):
        spinereg.XRayViewGeometry.read_json(os.path.join(work, "none.json"))
    with pytest.raises(RuntimeError, match="none.tfm"):
        spinereg.RigidTransform.read(os.path.join(work, "none.tfm"))
    bad = os.path.join(work, "not_an_image.nii.gz")
    with open(bad, "w") as f:
        f.write("this is not an image")
    with pytest.raises(RuntimeError, match="not_an_image"):
        spinereg.read_image(bad)


def test_nan_and_wrong_inputs(case):
    ct = case.ct.to_numpy()
    ct[3, 4, 5] = np.nan
    nan_ct = spinereg.Image.from_numpy(ct, spacing=case.ct.spacing, origin=case.ct.origin,
                                       direction=case.ct.direction)
    with pytest.raises(RuntimeError, match="non-finite"):
        spinereg.render_drr(nan_ct, case.views[0])
    with pytest.raises(ValueError, match="non-finite"):
        spinereg.register_xray(nan_ct, case.xrays, case.views)
    with pytest.raises(ValueError, match="2D float32"):
        spinereg.register_xray(case.ct, [case.ct], case.views[:1])
    with pytest.raises(ValueError, match="one view per X-ray"):
        spinereg.register_xray(case.ct, case.xrays, case.views[:1])
    with pytest.raises(ValueError, match="uint8"):
        spinereg.register_xray(case.ct, case.xrays, case.views, labels=case.ct, level=3)
    small = spinereg.Image.from_numpy(np.ones((8, 8), np.float32))
    with pytest.raises(ValueError, match="X-ray 0"):
        spinereg.register_xray(case.ct, [small], case.views[:1])
    with pytest.raises(ValueError, match="vrt, vgr"):
        spinereg.register_xray(case.ct, case.xrays, case.views, method="magic")
    with pytest.raises(TypeError, match="unknown option 'flux'"):
        spinereg.register_xray(case.ct, case.xrays, case.views, flux=3)
    with pytest.raises(ValueError, match="level"):
        spinereg.register_xray(case.ct, case.xrays, case.views, labels=case.labels, level="T20")
    with pytest.raises(ValueError, match="siddon"):
        spinereg.render_drr(case.ct, case.views[0], method="cubic")
    with pytest.raises(ValueError, match="step"):
        spinereg.render_drr(case.ct, case.views[0], method="trilinear", step=0)
    with pytest.raises(ValueError, match='groupwise" needs labels'):
        spinereg.register_us(case.ct, case.us, case.beam_direction, mode="groupwise")
    with pytest.raises(ValueError, match="beam_direction"):
        spinereg.register_us(case.ct, case.us, (0, 0, 0))
    miss = spinereg.XRayViewGeometry((5000, -700, 0), (5000, 400, 0), (1, 0, 0), (0, 0, -1), (1, 1), (8, 8))
    with pytest.raises(RuntimeError, match="does not see the CT"):
        spinereg.render_drr(case.ct, miss)
    with pytest.raises(ValueError, match="finite|NaN"):
        spinereg.XRayViewGeometry((0, -700, float("nan")), (0, 400, 0), (1, 0, 0), (0, 0, -1), (1, 1), (8, 8))


def test_progress_callback_errors_propagate(work):
    def fail(p):
        raise KeyError("stop here")
    with pytest.raises(KeyError, match="stop here"):
        spinereg.phantom(os.path.join(work, "case_stopped"), size="small", ultrasound=False, progress=fail)
