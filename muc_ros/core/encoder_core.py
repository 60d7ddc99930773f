"""What the encoder node does, without rclpy: images (and, for the simulated backend, ground truth) in,
validated ViewEstimates out, carrying the image's stamp and frame.
"""

from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict
from typing import Callable, List, Optional

import numpy as np

from muc_ros.core.diagnostics import NodeStats
from muc_ros.encoder.base import EncoderBackend
from muc_ros.geometry.types import BodyGroundTruth, ImageFrame, InvalidInput, ViewEstimate


class EncoderCore:
    """One camera's encoder.

    needs_ground_truth: the backend reads ImageFrame.ground_truth (the simulated encoder); images and
    ground-truth messages are then paired by equal stamps, each side waiting at most `queue` messages.
    warn(key, message): a throttled warning.
    """

    def __init__(self, camera_id: str, backend: EncoderBackend, stats: NodeStats, warn: Callable[[str, str], None],
                 needs_ground_truth: bool = False, queue: int = 30):
        if queue < 1:
            raise ValueError(f"queue: got {queue}, expected >= 1")
        self.camera_id = camera_id
        self.backend = backend
        self.stats = stats
        self.warn = warn
        self.needs_ground_truth = needs_ground_truth
        self.queue = queue
        self._images: "OrderedDict[int, ImageFrame]" = OrderedDict()
        self._truths: "OrderedDict[int, BodyGroundTruth]" = OrderedDict()
        self._last_stamp: Optional[int] = None
        stats.expect(["image"] + (["ground_truth"] if needs_ground_truth else []))

    def on_image(self, stamp_ns: int, frame_id: str, pixels: np.ndarray, now_ns: int) -> List[ViewEstimate]:
        """pixels (H, W, 3) uint8 RGB. Returns the estimates to publish (0 or 1)."""
        self.stats.received("image", now_ns)
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            reason = "duplicate_stamp" if stamp_ns == self._last_stamp else "stamp_backwards"
            return self.reject("image", InvalidInput(
                f"image stamped {stamp_ns} ns after one stamped {self._last_stamp} ns", reason))
        self._last_stamp = stamp_ns
        frame = ImageFrame(stamp_ns=stamp_ns, camera_id=self.camera_id, frame_id=frame_id, pixels=pixels)
        if not self.needs_ground_truth:
            return self._estimate(frame)
        truth = self._truths.pop(stamp_ns, None)
        if truth is None:
            self._hold(self._images, stamp_ns, frame, "image_without_ground_truth")
            return []
        return self._estimate(dataclasses.replace(frame, ground_truth=truth))

    def on_ground_truth(self, truth: BodyGroundTruth, now_ns: int) -> List[ViewEstimate]:
        """A validated ground-truth message (simulated backend). Returns the estimates to publish."""
        self.stats.received("ground_truth", now_ns)
        if self.camera_id not in truth.camera_ids:
            return self.reject("ground_truth", InvalidInput(
                f"ground truth at {truth.stamp_ns} ns has no camera '{self.camera_id}' "
                f"(has {', '.join(truth.camera_ids)})", "unknown_camera"))
        frame = self._images.pop(truth.stamp_ns, None)
        if frame is None:
            self._hold(self._truths, truth.stamp_ns, truth, "ground_truth_without_image")
            return []
        return self._estimate(dataclasses.replace(frame, ground_truth=truth))

    def reject(self, source: str, error: InvalidInput) -> List[ViewEstimate]:
        """Count and (throttled) warn about a bad message; nothing to publish."""
        self.stats.drop(error.reason)
        self.warn(f"{error.reason}:{source}", f"camera '{self.camera_id}': dropped a message on '{source}': {error}")
        return []

    def _hold(self, pending: "OrderedDict", stamp_ns: int, value, overflow_reason: str) -> None:
        pending[stamp_ns] = value
        while len(pending) > self.queue:
            pending.popitem(last=False)
            self.stats.drop(overflow_reason)

    def _estimate(self, frame: ImageFrame) -> List[ViewEstimate]:
        t0 = time.perf_counter()
        try:
            view = self.backend.estimate([frame])[0]
        except InvalidInput as exc:
            return self.reject("image", exc)
        except Exception as exc:  # noqa: BLE001  (a backend failure must not kill the node)
            self.stats.drop("encoder_error")
            self.warn(f"encoder_error:{type(exc).__name__}", f"camera '{self.camera_id}': encoder failed: {exc!r}")
            return []
        self.stats.latency((time.perf_counter() - t0) * 1e3)
        if view is None:
            self.stats.count("frames_without_person")
            return []
        view = dataclasses.replace(view, stamp_ns=frame.stamp_ns, frame_id=frame.frame_id, camera_id=self.camera_id)
        try:
            view = view.validated()
        except InvalidInput as exc:
            return self.reject("encoder_output", exc)
        self.stats.count("views_published")
        return [view]
