"""What the encoder node does, without rclpy: image messages, CameraInfo (and, for the simulated
backend, ground truth) in, validated ViewEstimates out, carrying the image's stamp and frame.

The live node and offline replay both feed messages here (`on_image_msg`, `on_camera_info_msg`,
`on_ground_truth`), so the backend gets exactly the same frames from a bag as from the graph:
- every image a ROS camera publishes (muc_ros.bag.images: raw encodings and CompressedImage);
- each image's calibration from the CameraInfo nearest in stamp among the last `queue` received
  (K, the ROI applied, and the distortion), handed to the backend as ImageFrame.camera. A binned
  image (CameraInfo binning_x / binning_y > 1) is scaled back up to the camera's resolution first,
  so estimates are in the camera's full pixels whatever binning a driver chose. Until the first CameraInfo arrives images wait, at most
  `camera_info_wait_ns` of image time; when none has come by then the backend's assumed field of
  view is used, said once in the log and in diagnostics ('intrinsics'), until one arrives;
- image stamps screened as the fusion node screens view stamps (core.view_gate.StampGuard): one image
  stamped far ahead or behind waits for the next; a lone outlier is dropped (stamp_outlier), a
  confirmed jump back (a looped or restarted bag, sim time reset) starts the camera over (time_jumps)
  instead of locking it out as "backwards" until the old stamps are passed again.
"""

from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict, deque
from typing import Callable, Deque, List, Optional, Tuple

import numpy as np

from muc_ros.bag import convert as C
from muc_ros.bag.images import image_from_msg
from muc_ros.core.diagnostics import NodeStats
from muc_ros.core.view_gate import StampGuard
from muc_ros.encoder.base import EncoderBackend
from muc_ros.geometry.calibration import CameraCalibration
from muc_ros.geometry.types import BodyGroundTruth, ImageFrame, InvalidInput, ViewEstimate

INTRINSICS_NOTE = "intrinsics"


class EncoderCore:
    """One camera's encoder.

    needs_ground_truth: the backend reads ImageFrame.ground_truth (the simulated encoder); images and
    ground-truth messages are then paired by equal stamps, each side waiting at most `queue` messages.
    use_camera_info: pair images with CameraInfo (False: never wait, the backend's own intrinsics).
    warn(key, message): a throttled warning; say(message): a message logged once (info level).
    max_stamp_jump_ns: the largest step one image may move the camera's stamps (see the module docstring).
    """

    def __init__(self, camera_id: str, backend: EncoderBackend, stats: NodeStats, warn: Callable[[str, str], None],
                 needs_ground_truth: bool = False, queue: int = 30, use_camera_info: bool = False,
                 camera_info_wait_ns: int = 1_000_000_000, say: Optional[Callable[[str], None]] = None,
                 camera_info_source: str = "camera_info", max_stamp_jump_ns: int = 250_000_000):
        if queue < 1:
            raise ValueError(f"queue: got {queue}, expected >= 1")
        self.camera_id = camera_id
        self.backend = backend
        self.stats = stats
        self.warn = warn
        self.say = say or (lambda message: warn(f"say:{message}", message))
        self.needs_ground_truth = needs_ground_truth
        self.queue = queue
        self.use_camera_info = use_camera_info
        self.camera_info_wait_ns = int(camera_info_wait_ns)
        self.camera_info_source = camera_info_source
        self._images: "OrderedDict[int, ImageFrame]" = OrderedDict()
        self._truths: "OrderedDict[int, BodyGroundTruth]" = OrderedDict()
        self._infos: Deque[Tuple[int, Optional[CameraCalibration], Tuple[int, int]]] = deque(maxlen=queue)
        self._waiting: List[ImageFrame] = []  # images held for the first CameraInfo
        self._waiting_since_ns = 0
        self._assumed = False
        self._last_stamp: Optional[int] = None
        self._guard = StampGuard(max_stamp_jump_ns)
        stats.expect(["image"] + (["camera_info"] if use_camera_info else [])
                     + (["ground_truth"] if needs_ground_truth else []))
        stats.note(INTRINSICS_NOTE, "waiting for camera_info" if use_camera_info else "assumed field of view "
                   "(camera_info not used)")

    # ------------------------------------------------------------------ inputs
    def on_image_msg(self, msg, now_ns: int) -> List[ViewEstimate]:
        """A sensor_msgs/Image or CompressedImage (rclpy or rosbags). Returns the estimates to publish."""
        try:
            pixels = image_from_msg(msg)
        except InvalidInput as exc:
            self.stats.received("image", now_ns)
            return self.reject("image", exc)
        return self.on_image(C.stamp_to_ns(msg.header.stamp), msg.header.frame_id, pixels, now_ns)

    def on_image(self, stamp_ns: int, frame_id: str, pixels: np.ndarray, now_ns: int) -> List[ViewEstimate]:
        """pixels (H, W, 3) uint8 RGB. Returns the estimates to publish (0 or more)."""
        self.stats.received("image", now_ns)
        screened = self._guard.offer("image", stamp_ns, (stamp_ns, frame_id, pixels), now_ns)
        for (dropped_ns, _, _), reason in screened.dropped:
            self.reject("image", InvalidInput(f"image stamped {dropped_ns} ns: its stamp jumped and the next image "
                                              "did not follow it", reason))
        if screened.jump_back is not None:
            self._time_jump(*screened.jump_back)
        out: List[ViewEstimate] = []
        for _, item in screened.passed:
            out += self._accept(*item, now_ns)
        return out

    def _time_jump(self, from_ns: int, to_ns: int) -> None:
        """The image stamps went back from from_ns to to_ns (ns) and stayed there: start the camera over."""
        self._last_stamp = None
        for pending in (self._images, self._truths):
            for stamp in [s for s in pending if s > to_ns + self._guard.max_jump_ns]:
                del pending[stamp]
                self.stats.drop("time_jump")
        self.stats.count("time_jumps")
        self.warn("time_jump", f"camera '{self.camera_id}': image stamps went back from {from_ns / 1e9:.3f} s to "
                               f"{to_ns / 1e9:.3f} s (a looped or restarted recording?): starting over")

    def _accept(self, stamp_ns: int, frame_id: str, pixels: np.ndarray, now_ns: int) -> List[ViewEstimate]:
        """An image past the stamp screening: duplicates and small steps back are dropped here."""
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            reason = "duplicate_stamp" if stamp_ns == self._last_stamp else "stamp_backwards"
            return self.reject("image", InvalidInput(
                f"image stamped {stamp_ns} ns after one stamped {self._last_stamp} ns", reason))
        self._last_stamp = stamp_ns
        frame = ImageFrame(stamp_ns=stamp_ns, camera_id=self.camera_id, frame_id=frame_id, pixels=pixels)
        if not self.use_camera_info or self._assumed or self._infos:
            return self._with_truth(self._with_camera(frame))
        if not self._waiting:
            self._waiting_since_ns = now_ns
        self._waiting.append(frame)
        if stamp_ns - self._waiting[0].stamp_ns < self.camera_info_wait_ns and len(self._waiting) <= self.queue:
            return []
        return self._go_on_without_camera_info()

    def tick(self, now_ns: int) -> List[ViewEstimate]:
        """The clock moved on (the node's timer): images that waited `camera_info_wait_ns` of clock
        time for a first CameraInfo go on without one (a camera that sends a few images and stops)."""
        if self._waiting and now_ns - self._waiting_since_ns >= self.camera_info_wait_ns:
            return self._go_on_without_camera_info()
        return []

    def _go_on_without_camera_info(self) -> List[ViewEstimate]:
        self._assumed = True
        self.stats.note(INTRINSICS_NOTE, "assumed field of view (no camera_info received)")
        self.say(f"camera '{self.camera_id}': no CameraInfo on '{self.camera_info_source}' within "
                 f"{self.camera_info_wait_ns / 1e9:g} s of images: the encoder assumes its default field of view "
                 "(publish camera_info, or set camera_info_topic:='' to not wait for it)")
        return self._release_waiting()

    def on_camera_info_msg(self, msg, now_ns: int) -> List[ViewEstimate]:
        """A sensor_msgs/CameraInfo. Returns the estimates of images that were waiting for it."""
        self.stats.received("camera_info", now_ns)
        if not self.use_camera_info:
            return []
        try:
            calibration = C.camera_info_from_msg(msg, self.camera_id)
        except InvalidInput as exc:
            return self.reject("camera_info", exc)
        if not self._infos or self._assumed:
            state = "camera_info" if calibration is not None else "assumed field of view (camera_info has K = 0)"
            self.stats.note(INTRINSICS_NOTE, state)
            if self._assumed:
                self.say(f"camera '{self.camera_id}': CameraInfo arrived, using it from now on")
            self._assumed = False
        binning = (max(1, int(msg.binning_x)), max(1, int(msg.binning_y)))
        self._infos.append((C.stamp_to_ns(msg.header.stamp), calibration, binning))
        return self._release_waiting()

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

    def flush(self) -> List[ViewEstimate]:
        """At the end of a recording: an image held by the stamp screening goes on (no next image will
        judge it), and images still waiting for a first CameraInfo go on without one."""
        out: List[ViewEstimate] = []
        for stamp_ns, frame_id, pixels in self._guard.reset():
            out += self._accept(stamp_ns, frame_id, pixels, stamp_ns)
        return out + (self._go_on_without_camera_info() if self._waiting else [])

    def reject(self, source: str, error: InvalidInput) -> List[ViewEstimate]:
        """Count and (throttled) warn about a bad message; nothing to publish."""
        self.stats.drop(error.reason)
        self.warn(f"{error.reason}:{source}", f"camera '{self.camera_id}': dropped a message on '{source}': {error}")
        return []

    # ------------------------------------------------------------------ pairing
    def _with_camera(self, frame: ImageFrame) -> ImageFrame:
        if not self._infos:
            return frame
        _, calibration, (bx, by) = min(self._infos, key=lambda entry: abs(entry[0] - frame.stamp_ns))
        if bx > 1 or by > 1:
            frame = dataclasses.replace(frame, pixels=np.repeat(np.repeat(frame.pixels, by, 0), bx, 1))
        if calibration is None:
            return frame
        h, w = frame.pixels.shape[:2]
        if (calibration.width, calibration.height) != (w, h):
            # a CameraInfo of another resolution (e.g. a resized stream): same field of view, scaled
            calibration = calibration.scaled_to(w, h)
        return dataclasses.replace(frame, camera=calibration)

    def _release_waiting(self) -> List[ViewEstimate]:
        waiting, self._waiting = self._waiting, []
        out: List[ViewEstimate] = []
        for frame in waiting:
            out += self._with_truth(self._with_camera(frame))
        return out

    def _with_truth(self, frame: ImageFrame) -> List[ViewEstimate]:
        if not self.needs_ground_truth:
            return self._estimate(frame)
        truth = self._truths.pop(frame.stamp_ns, None)
        if truth is None:
            self._hold(self._images, frame.stamp_ns, frame, "image_without_ground_truth")
            return []
        return self._estimate(dataclasses.replace(frame, ground_truth=truth))

    def _hold(self, pending: "OrderedDict", stamp_ns: int, value, overflow_reason: str) -> None:
        pending[stamp_ns] = value
        while len(pending) > self.queue:
            pending.popitem(last=False)
            self.stats.drop(overflow_reason)

    # ------------------------------------------------------------------ backend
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
        for key, value in self.backend.notes(self.camera_id).items():
            self.stats.note(key, value)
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
