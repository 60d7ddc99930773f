"""SMPLer-X person crops and the virtual-camera -> source-camera translation."""

from __future__ import annotations

import numpy as np
import pytest

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.postprocess import SourceCamera, source_translation, virtual_camera
from muc_ros.encoder.smplerx.preprocess import Crop, check_image, crop_for_box, crop_image, sanitize_box
from muc_ros.geometry.types import InvalidInput


def test_crop_is_384_by_512_extended_and_centred():
    # a tall box; SMPLer-X's sanitize_bbox keeps w - 1 and h - 1 pixels: 99 x 399
    crop = crop_for_box(np.array([100, 50, 200, 450]), 640, 480)
    assert crop.w / crop.h == pytest.approx(384 / 512)
    assert crop.h == pytest.approx(399 * 1.25)  # the width grows to the aspect ratio, the height is kept
    assert crop.x + crop.w / 2 == pytest.approx(149.5) and crop.y + crop.h / 2 == pytest.approx(50 + 399 / 2)
    wide = crop_for_box(np.array([0, 0, 300, 100]), 640, 480)
    assert wide.w == pytest.approx(299 * 1.25) and wide.w / wide.h == pytest.approx(0.75)


def test_boxes_outside_the_image_give_no_crop_and_bad_boxes_are_rejected():
    assert sanitize_box(np.array([700, 10, 800, 100]), 640, 480) is None
    assert crop_for_box(np.array([10, 10, 10, 100]), 640, 480) is None
    with pytest.raises(InvalidInput, match="4 finite values"):
        crop_for_box(np.array([0, 0, np.nan, 1]), 640, 480)


def test_crop_image_maps_source_pixels_to_crop_pixels_and_back():
    img = np.zeros((480, 640, 3), np.uint8)
    img[200:210, 300:310] = (255, 128, 0)  # a 10 x 10 marker
    crop = Crop(x=250.0, y=100.0, w=192.0, h=256.0)  # scale 2: the marker becomes 20 x 20
    out = crop_image(img, crop)
    assert out.shape == (3, 512, 384) and out.dtype == np.float32
    assert out.max() <= 1.0 and out[0].max() == pytest.approx(1.0)
    ys, xs = np.nonzero(out[0] > 0.99)
    assert (ys.min(), ys.max(), xs.min(), xs.max()) == (200, 218, 100, 118)  # (src - offset) * 2; 219 is half-covered
    assert out[1, 210, 110] == pytest.approx(128 / 255, abs=1e-6)
    back = crop.boxes_to_image(np.array([100.0, 200.0, 120.0, 220.0]))
    np.testing.assert_allclose(back, [300, 200, 310, 210])


def test_check_image():
    with pytest.raises(InvalidInput, match=r"expected \(H, W, 3\) RGB"):
        check_image(np.zeros((4, 4)), "camera 'c'")
    with pytest.raises(InvalidInput, match="expected uint8"):
        check_image(np.zeros((4, 4, 3), np.float32), "camera 'c'")


def project(p, fx, fy, cx, cy):
    return np.array([fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy])


def test_virtual_camera_in_source_pixels():
    crop = Crop(x=100.0, y=40.0, w=384.0, h=512.0)  # twice the body input
    fx, fy, cx, cy = virtual_camera(crop)
    assert (fx, fy) == (10000.0, 10000.0) and (cx, cy) == (100 + 192.0, 40 + 256.0)


@pytest.mark.parametrize("focal", [None, 600.0])
def test_source_translation_keeps_pelvis_pixel_and_apparent_size(focal):
    crop = Crop(x=220.0, y=30.0, w=300.0, h=400.0)
    camera = SourceCamera.assumed(640, 480, focal)
    pelvis = np.array([0.01, -0.35, 0.02], np.float32)
    cam_trans = np.array([0.05, 0.3, 40.0], np.float32)
    transl = source_translation(cam_trans, pelvis, crop, camera)
    vfx, vfy, vcx, vcy = virtual_camera(crop)
    p_virtual, p_source = pelvis + cam_trans, pelvis + transl
    np.testing.assert_allclose(project(p_source, camera.fx, camera.fy, camera.cx, camera.cy),
                               project(p_virtual, vfx, vfy, vcx, vcy), atol=1e-3)
    assert camera.fx / p_source[2] == pytest.approx(vfx / p_virtual[2], rel=1e-5)  # pixels per metre kept
    assert 1.0 < p_source[2] < 10.0  # a person a few metres away, not 40 m


def test_source_translation_is_identity_for_the_virtual_camera_itself():
    crop = Crop(x=0.0, y=0.0, w=192.0, h=256.0)
    camera = SourceCamera(C.FOCAL[0], C.FOCAL[1], C.PRINCPT[0], C.PRINCPT[1])
    cam_trans = np.array([0.1, -0.2, 30.0], np.float32)
    np.testing.assert_allclose(source_translation(cam_trans, np.zeros(3, np.float32), crop, camera), cam_trans, rtol=1e-6)
