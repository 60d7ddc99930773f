"""Every person in an image: MediaPipe's BlazePose person detector (the one inside its pose solution),
run alone on a downscaled copy of the frame, all its detections kept (no rclpy).

The pose solution itself keeps one person; this graph (PoseDetectionCpu, shipped in the wheel) gives
all of them after its non-maximum suppression. Each detection has the hip centre and a point on the
circle that holds the whole body (with room to spare); a person's box is upright about the hips,
BOX_HALF = (0.4, 0.8) of that radius wide and high (measured on ../shared/real: about the box of
the body's landmarks).
"""

from __future__ import annotations

from typing import List

import cv2
import numpy as np

from muc_ros.encoder.base import EncoderUnavailable
from muc_ros.encoder.landmarks.detector import INSTALL_HINT

GRAPH = """
input_stream: "image"
output_stream: "detections"
node { calculator: "PoseDetectionCpu" input_stream: "IMAGE:image" output_stream: "DETECTIONS:detections" }
"""
BOX_HALF = (0.4, 0.8)  # half width and half height of a person's box, in body-circle radii


class PersonDetector:
    """All persons in an RGB image as boxes; the image is first shrunk to `max_side` pixels (the
    detector sees 224 x 224 anyway). min_score: MediaPipe's detection score threshold."""

    def __init__(self, max_side: int = 480, min_score: float = 0.5):
        try:
            from google.protobuf import text_format
            from mediapipe.framework import calculator_pb2
            from mediapipe.python import solution_base
        except ImportError as exc:
            raise EncoderUnavailable(f"the person detector needs mediapipe ({exc}); {INSTALL_HINT}") from exc
        config = text_format.Parse(GRAPH, calculator_pb2.CalculatorGraphConfig())
        self._graph = solution_base.SolutionBase(graph_config=config, outputs=["detections"])
        self.max_side = int(max_side)
        self.min_score = float(min_score)

    def detect(self, rgb: np.ndarray) -> List[np.ndarray]:
        """(H, W, 3) uint8 RGB -> list of (4,) float64 xyxy person boxes in its pixels, best first."""
        height, width = rgb.shape[:2]
        scale = min(1.0, self.max_side / max(height, width))
        small = rgb if scale == 1.0 else cv2.resize(rgb, (round(width * scale), round(height * scale)),
                                                    interpolation=cv2.INTER_AREA)
        result = self._graph.process({"image": np.ascontiguousarray(small)})
        found = []
        for detection in result.detections or []:
            score = float(detection.score[0]) if detection.score else 0.0
            points = detection.location_data.relative_keypoints
            if score < self.min_score or len(points) < 2:
                continue
            hip = np.array([points[0].x * width, points[0].y * height])
            radius = float(np.hypot((points[1].x - points[0].x) * width, (points[1].y - points[0].y) * height))
            half = np.array(BOX_HALF) * radius
            found.append((score, np.concatenate([hip - half, hip + half])))
        return [box for _, box in sorted(found, key=lambda item: -item[0])]

    def close(self) -> None:
        self._graph.close()
