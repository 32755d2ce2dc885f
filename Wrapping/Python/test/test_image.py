"""Image <-> NumPy and file round trips keep pixels and geometry; axis order is [z, y, x]."""
import os

import numpy as np
import pytest

import spinereg


def rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_numpy_round_trip_keeps_pixels_and_geometry():
    rng = np.random.default_rng(7)
    a = rng.normal(size=(4, 5, 6)).astype(np.float32)
    img = spinereg.Image.from_numpy(a, spacing=(0.7, 0.8, 1.5), origin=(-10.0, 2.5, 30.0), direction=rotation(0.3))
    assert img.dimension == 3 and img.pixel_type == "float32"
    assert img.size == [6, 5, 4]  # ITK order: x first
    np.testing.assert_array_equal(img.to_numpy(), a)
    assert img.spacing == pytest.approx([0.7, 0.8, 1.5])
    assert img.origin == pytest.approx([-10.0, 2.5, 30.0])
    np.testing.assert_allclose(img.direction, rotation(0.3))


def test_array_is_a_view_and_to_numpy_a_copy():
    img = spinereg.Image.from_numpy(np.zeros((3, 4), np.float32))
    copy = img.to_numpy()
    view = img.array
    view[1, 2] = 5.0
    assert img.to_numpy()[1, 2] == 5.0
    assert copy[1, 2] == 0.0
    del img
    assert view[1, 2] == 5.0  # the view keeps the image alive


def test_axis_order_is_z_y_x():
    # One labelled voxel at array[1, 2, 3] is ITK index (3, 2, 1): its centroid
    # in physical space is index * spacing with an identity direction.
    a = np.zeros((4, 5, 6), np.uint8)
    a[1, 2, 3] = 7
    labels = spinereg.Image.from_numpy(a, spacing=(1.0, 2.0, 3.0))
    assert labels.pixel_type == "uint8"
    (info,) = spinereg.label_info(labels)
    assert info.label == 7
    np.testing.assert_allclose(info.centroid, [3.0, 4.0, 3.0])


@pytest.mark.parametrize("ext", [".nii.gz", ".mha", ".nrrd"])
def test_file_round_trip(work, ext):
    rng = np.random.default_rng(3)
    a = rng.uniform(-1000, 2000, size=(6, 7, 8)).astype(np.float32)
    img = spinereg.Image.from_numpy(a, spacing=(0.5, 0.6, 2.0), origin=(1.0, -2.0, 3.0), direction=rotation(0.2))
    path = os.path.join(work, "round" + ext)
    spinereg.write_image(img, path)
    back = spinereg.read_image(path)
    assert back.pixel_type == "float32" and back.dimension == 3
    np.testing.assert_array_equal(back.to_numpy(), a)
    np.testing.assert_allclose(back.spacing, img.spacing, rtol=1e-6)
    np.testing.assert_allclose(back.origin, img.origin, atol=1e-5)
    np.testing.assert_allclose(back.direction, img.direction, atol=1e-5)


def test_label_and_2d_round_trip(work):
    labels = np.arange(60, dtype=np.uint8).reshape(3, 4, 5)
    path = os.path.join(work, "labels.nii.gz")
    spinereg.write_image(spinereg.Image.from_numpy(labels), path)
    back = spinereg.read_image(path)
    assert back.pixel_type == "uint8"
    np.testing.assert_array_equal(back.to_numpy(), labels)
    xray = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    path2 = os.path.join(work, "xray.mha")
    spinereg.write_image(spinereg.Image.from_numpy(xray, spacing=(0.5, 0.25)), path2)
    back2 = spinereg.read_image(path2)
    assert back2.dimension == 2 and back2.spacing == pytest.approx([0.5, 0.25])
    np.testing.assert_array_equal(back2.to_numpy(), xray)


def test_integer_labels_convert_to_uint8():
    img = spinereg.Image.from_numpy(np.array([[[1, 20], [24, 0]]], dtype=np.int64), pixel_type="uint8")
    assert img.pixel_type == "uint8"
    np.testing.assert_array_equal(img.to_numpy(), [[[1, 20], [24, 0]]])


def test_view_geometry_json_and_matrix(work):
    view = spinereg.XRayViewGeometry.from_carm(angle=90, size=(64, 48), spacing=(1.0, 1.0))
    assert list(view.size) == [64, 48]
    P = view.projection_matrix
    assert P.shape == (3, 4)
    # The matrix projects a detector pixel's world point back to that pixel.
    x = np.append(view.detector_point(10.0, 20.0), 1.0)
    h = P @ x
    assert h[2] > 0
    np.testing.assert_allclose(h[:2] / h[2], [10.0, 20.0])
    np.testing.assert_allclose(view.project(view.detector_point(10.0, 20.0)), [10.0, 20.0])
    again = spinereg.XRayViewGeometry.from_projection_matrix(P, view.spacing, view.size)
    np.testing.assert_allclose(again.source, view.source, atol=1e-6)
    path = os.path.join(work, "view.json")
    view.write_json(path)
    back = spinereg.XRayViewGeometry.read_json(path)
    np.testing.assert_allclose(back.projection_matrix, P, rtol=1e-9, atol=1e-9)
    assert list(spinereg.XRayViewGeometry.from_json(view.to_json()).size) == [64, 48]


def test_rigid_transform_matrix_and_file(work):
    t = spinereg.RigidTransform.from_parameters((1.0, 2.0, 3.0), (0.1, -0.2, 0.05), (4.0, -5.0, 6.0))
    m = t.matrix
    p = np.array([10.0, -3.0, 7.0])
    np.testing.assert_allclose(m[:3, :3] @ p + m[:3, 3], t.transform_point(p))
    path = os.path.join(work, "t.tfm")
    t.write(path)
    np.testing.assert_allclose(spinereg.RigidTransform.read(path).matrix, m, atol=1e-12)
    np.testing.assert_allclose(spinereg.RigidTransform.from_matrix(m).matrix, m, atol=1e-12)
    np.testing.assert_allclose(t.compose(t.inverse()).matrix, np.eye(4), atol=1e-12)
