"""Person box sources of the encoders: full frame, box topic, detector."""

from __future__ import annotations

import numpy as np
import pytest

from muc_ros.encoder.boxes import DetectorBoxes, FullFrameBoxes, TopicBoxes, make_box_source
from muc_ros.geometry.types import ImageFrame, InvalidInput


def frame(camera: str = "cam0", stamp: int = 0, h: int = 120, w: int = 160) -> ImageFrame:
    return ImageFrame(stamp_ns=stamp, camera_id=camera, frame_id="f", pixels=np.zeros((h, w, 3), np.uint8))


def test_full_frame():
    np.testing.assert_array_equal(FullFrameBoxes().box_for(frame(h=120, w=160)), [0, 0, 160, 120])


def test_topic_boxes_are_per_camera_and_expire():
    boxes = TopicBoxes(max_age_ns=100)
    boxes.update("cam0", 1_000, [10, 20, 50, 90])
    np.testing.assert_array_equal(boxes.box_for(frame("cam0", 1_050)), [10, 20, 50, 90])
    assert boxes.box_for(frame("cam0", 1_200)) is None  # too old for this image
    assert boxes.box_for(frame("cam1", 1_000)) is None
    with pytest.raises(InvalidInput, match="x_min < x_max"):
        boxes.update("cam0", 1_300, [50, 20, 10, 90])


def test_detector_takes_the_largest_confident_box():
    detections = [(np.array([0, 0, 100, 100]), 0.3), (np.array([0, 0, 40, 80]), 0.9), (np.array([5, 5, 30, 30]), 0.95)]
    source = DetectorBoxes(lambda pixels: detections, min_score=0.5)
    np.testing.assert_array_equal(source.box_for(frame()), [0, 0, 40, 80])
    assert DetectorBoxes(lambda pixels: detections, min_score=0.5, min_size=(50, 150)).box_for(frame()) is None
    assert DetectorBoxes(lambda pixels: []).box_for(frame()) is None


def test_make_box_source():
    assert isinstance(make_box_source("topic"), TopicBoxes)
    custom = FullFrameBoxes()
    assert make_box_source(custom) is custom
    with pytest.raises(ValueError, match="unknown person box source 'yolo'"):
        make_box_source("yolo")
