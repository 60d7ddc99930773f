"""Person box -> SMPLer-X input crop (512 x 384, RGB in [0, 1]) and the crop's geometry.

The crop follows SMPLer-X's inference: the person box is clipped to the image, grown on its short
side to the 384:512 aspect ratio, extended 1.25x about its centre, and warped (bilinear, black
outside the image) to 384 x 512 pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np

from muc_ros.encoder.smplerx import config as C
from muc_ros.geometry.types import InvalidInput


@dataclass(frozen=True)
class Crop:
    """An axis-aligned crop of the source image: top-left (x, y) and size (w, h), source pixels.

    w / h = 384 / 512, so one scale maps crop pixels to source pixels.
    """

    x: float
    y: float
    w: float
    h: float

    @property
    def xyxy(self) -> np.ndarray:
        """(4,) float32 [x_min, y_min, x_max, y_max], source pixels."""
        return np.array([self.x, self.y, self.x + self.w, self.y + self.h], np.float32)

    def boxes_to_image(self, boxes: np.ndarray) -> np.ndarray:
        """(..., 4) xyxy boxes in 384 x 512 crop pixels -> source pixels."""
        sx = self.w / C.INPUT_IMG_SHAPE[1]
        sy = self.h / C.INPUT_IMG_SHAPE[0]
        scale = np.array([sx, sy, sx, sy], np.float32)
        offset = np.array([self.x, self.y, self.x, self.y], np.float32)
        return (np.asarray(boxes, np.float32) * scale + offset).astype(np.float32)


def sanitize_box(box_xyxy: np.ndarray, width: int, height: int) -> Optional[np.ndarray]:
    """Clip a (4,) xyxy box to the image; (4,) xywh, or None when nothing of it is left."""
    box = np.asarray(box_xyxy, np.float64).reshape(-1)
    if box.size != 4 or not np.all(np.isfinite(box)):
        raise InvalidInput(f"person box: got {box.tolist()}, expected 4 finite values [x_min, y_min, x_max, y_max]", "bad_box")
    w, h = box[2] - box[0], box[3] - box[1]
    x1, y1 = max(0.0, box[0]), max(0.0, box[1])
    x2 = min(width - 1.0, x1 + max(0.0, w - 1))
    y2 = min(height - 1.0, y1 + max(0.0, h - 1))
    if w * h <= 0 or x2 <= x1 or y2 <= y1:
        return None
    return np.array([x1, y1, x2 - x1, y2 - y1])


def crop_for_box(box_xyxy: np.ndarray, width: int, height: int, extension: float = C.PERSON_BOX_EXTENSION) -> Optional[Crop]:
    """The SMPLer-X crop of a person box in a width x height image (None when the box is empty)."""
    box = sanitize_box(box_xyxy, width, height)
    if box is None:
        return None
    x, y, w, h = box
    cx, cy = x + w / 2, y + h / 2
    aspect = C.INPUT_IMG_SHAPE[1] / C.INPUT_IMG_SHAPE[0]
    if w > aspect * h:
        h = w / aspect
    elif w < aspect * h:
        w = h * aspect
    w, h = w * extension, h * extension
    return Crop(float(cx - w / 2), float(cy - h / 2), float(w), float(h))


def crop_image(pixels: np.ndarray, crop: Crop) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (3, 512, 384) float32 RGB in [0, 1], the network input for one crop."""
    out_h, out_w = C.INPUT_IMG_SHAPE
    s = out_w / crop.w
    affine = np.array([[s, 0.0, -crop.x * s], [0.0, out_h / crop.h, -crop.y * out_h / crop.h]], np.float64)
    patch = cv2.warpAffine(pixels, affine, (out_w, out_h), flags=cv2.INTER_LINEAR)
    return np.ascontiguousarray(patch.transpose(2, 0, 1), dtype=np.float32) / 255.0


def check_image(pixels: np.ndarray, where: str) -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB image; InvalidInput naming what is wrong."""
    arr = np.asarray(pixels)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InvalidInput(f"{where}: image of shape {arr.shape}, expected (H, W, 3) RGB", "bad_image")
    if arr.dtype != np.uint8:
        raise InvalidInput(f"{where}: image of dtype {arr.dtype}, expected uint8", "bad_image")
    return arr
