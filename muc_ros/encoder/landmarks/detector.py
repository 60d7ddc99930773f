"""Person detection + 33 BlazePose landmarks per image (+ hands and face mesh), behind one small interface.

Two MediaPipe solutions from the optional extra (requirements/landmarks.txt, `scripts/setup.sh
--with-landmarks`), both with every model inside the wheel, so nothing downloads at run time:
- "holistic" (default): the subgraphs of mediapipe.solutions.holistic (PoseLandmarkCpu, then
  HandLandmarksLeftAndRightCpu and FaceLandmarksFromPoseCpu on the pose), in a graph of our own
  (HOLISTIC_GRAPH) whose hand and face models run only on the images asked for (`parts=True`):
  the pose (model_complexity=1, the "full" landmark model), both hands (21 landmarks each,
  cropped around the pose's wrists, so "left" is the person's left hand) and the 468-point face mesh;
- "pose": mediapipe.solutions.pose, the pose alone (hands and face None).
Complexities 0 and 2 would try to download and are refused. One graph per camera keeps MediaPipe's
tracking state per camera (it crops the next frame around the previous landmarks).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Dict, Optional, Protocol

import numpy as np

from muc_ros.encoder.base import EncoderUnavailable
from muc_ros.encoder.landmarks.face import NUM_FACE_MESH
from muc_ros.encoder.landmarks.hands import NUM_HAND_LANDMARKS
from muc_ros.encoder.landmarks.topology import NUM_LANDMARKS

log = logging.getLogger(__name__)

INSTALL_HINT = ("install the optional extra: scripts/setup.sh --with-landmarks "
                "(or pip install --no-deps -r requirements/landmarks.txt)")

#: PoseLandmarks fields that are None when MediaPipe did not find that part
OPTIONAL_FIELDS = ("left_hand", "right_hand", "face")


@dataclass
class PoseLandmarks:
    """One person's landmarks in one image.

    image_xy: (33, 2) pixels (may lie outside the image for guessed landmarks);
    image_z: (33,) pixels, depth relative to the hips on the same scale as x (smaller = nearer);
    world: (33, 3) metres, origin between the hips, axes of the camera (x right, y down, z forward);
    visibility: (33,) in [0, 1], likelihood of being visible (not occluded);
    presence: (33,) in [0, 1], likelihood of lying inside the image;
    width, height: the image size in pixels;
    left_hand, right_hand: (21, 3) the person's left / right hand landmarks (MediaPipe hand order),
    x, y pixels, z pixels relative to the wrist on the scale of x (smaller = nearer), or None when
    the hand was not found;
    face: (468, 3) face-mesh points, x, y pixels, z pixels on the scale of x, or None;
    parts_fresh: the hand and face models looked at this image (False: they did not, so None
    hands and face say nothing; the estimator carries the camera's last ones);
    tracked: carried from the previous image by optical flow (world landmarks unchanged).
    """

    image_xy: np.ndarray
    image_z: np.ndarray
    world: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    width: int
    height: int
    left_hand: Optional[np.ndarray] = None
    right_hand: Optional[np.ndarray] = None
    face: Optional[np.ndarray] = None
    parts_fresh: bool = True
    tracked: bool = False

    def validated(self) -> "PoseLandmarks":
        """Checked float32 copy; raises ValueError naming the field."""
        shapes = {"image_xy": (NUM_LANDMARKS, 2), "image_z": (NUM_LANDMARKS,), "world": (NUM_LANDMARKS, 3),
                  "visibility": (NUM_LANDMARKS,), "presence": (NUM_LANDMARKS,), "left_hand": (NUM_HAND_LANDMARKS, 3),
                  "right_hand": (NUM_HAND_LANDMARKS, 3), "face": (NUM_FACE_MESH, 3)}
        out = {}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value is None and name in OPTIONAL_FIELDS:
                out[name] = None
                continue
            arr = np.asarray(value, dtype=np.float32)
            if arr.shape != shape:
                raise ValueError(f"PoseLandmarks.{name}: got shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"PoseLandmarks.{name}: contains NaN or Inf")
            out[name] = arr
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"PoseLandmarks: image size {self.width} x {self.height}, expected positive")
        return PoseLandmarks(**out, width=int(self.width), height=int(self.height),
                             parts_fresh=bool(self.parts_fresh), tracked=bool(self.tracked))


def in_image(image_xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N, 2) pixels -> (N,) float32, 1 inside the image, 0 outside."""
    inside = (image_xy[:, 0] >= 0) & (image_xy[:, 0] < width) & (image_xy[:, 1] >= 0) & (image_xy[:, 1] < height)
    return inside.astype(np.float32)


def in_full_image(landmarks: PoseLandmarks, offset: np.ndarray, width: int, height: int) -> PoseLandmarks:
    """Landmarks found in a crop whose top-left corner is at `offset` (x, y) pixels, in the pixels of
    the whole `width` x `height` image (depths and world coordinates do not change)."""
    shift = np.asarray(offset, np.float32).reshape(2)
    shift3 = np.array([shift[0], shift[1], 0.0], np.float32)
    image_xy = landmarks.image_xy + shift
    parts = {name: None if getattr(landmarks, name) is None else getattr(landmarks, name) + shift3
             for name in OPTIONAL_FIELDS}
    return PoseLandmarks(image_xy=image_xy, image_z=landmarks.image_z, world=landmarks.world,
                         visibility=landmarks.visibility, presence=in_image(image_xy, width, height),
                         width=int(width), height=int(height), parts_fresh=landmarks.parts_fresh,
                         tracked=landmarks.tracked, **parts)


class LandmarkDetector(Protocol):
    """Finds one person's landmarks in an RGB image, or None."""

    def detect(self, camera_id: str, rgb: np.ndarray, parts: bool = True) -> Optional[PoseLandmarks]:
        """rgb: (H, W, 3) uint8; parts: look for the hands and face too (else they may be None)."""

    def close(self) -> None:
        """Release the models."""

    def reset(self, camera_id: str) -> None:
        """Forget what was tracked in this camera (the next image is searched afresh)."""


def _points(landmarks, width: int, height: int) -> np.ndarray:
    """MediaPipe NormalizedLandmarkList -> (N, 3) float32: x, y pixels, z pixels on the scale of x."""
    norm = np.array([[p.x, p.y, p.z] for p in landmarks.landmark], dtype=np.float32)
    return norm * np.array([width, height, width], dtype=np.float32)


SOLUTIONS = ("holistic", "pose")

#: Holistic's own graph (mediapipe/modules/holistic_landmark) with a gate before the hand and face
#: subgraphs: input stream "parts" (bool) says whether they run on this image.
HOLISTIC_GRAPH = """
input_stream: "image"
input_stream: "parts"
output_stream: "pose_landmarks"
output_stream: "pose_world_landmarks"
output_stream: "left_hand_landmarks"
output_stream: "right_hand_landmarks"
output_stream: "face_landmarks"
input_side_packet: "model_complexity"
input_side_packet: "smooth_landmarks"
input_side_packet: "use_prev_landmarks"
input_side_packet: "refine_face_landmarks"
input_side_packet: "enable_segmentation"
node { calculator: "PoseLandmarkCpu" input_stream: "IMAGE:image"
  output_stream: "LANDMARKS:pose_landmarks" output_stream: "WORLD_LANDMARKS:pose_world_landmarks"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity" input_side_packet: "SMOOTH_LANDMARKS:smooth_landmarks"
  input_side_packet: "ENABLE_SEGMENTATION:enable_segmentation"
  input_side_packet: "USE_PREV_LANDMARKS:use_prev_landmarks" }
node { calculator: "GateCalculator" input_stream: "pose_landmarks" input_stream: "ALLOW:parts"
  output_stream: "parts_pose_landmarks" }
node { calculator: "HandLandmarksLeftAndRightCpu" input_stream: "IMAGE:image"
  input_stream: "POSE_LANDMARKS:parts_pose_landmarks"
  output_stream: "LEFT_HAND_LANDMARKS:left_hand_landmarks" output_stream: "RIGHT_HAND_LANDMARKS:right_hand_landmarks" }
node { calculator: "SplitNormalizedLandmarkListCalculator" input_stream: "parts_pose_landmarks"
  output_stream: "face_landmarks_from_pose"
  options { [mediapipe.SplitVectorCalculatorOptions.ext] { ranges { begin: 0 end: 11 } } } }
node { calculator: "FaceLandmarksFromPoseCpu" input_stream: "IMAGE:image"
  input_stream: "FACE_LANDMARKS_FROM_POSE:face_landmarks_from_pose"
  output_stream: "FACE_LANDMARKS:face_landmarks" input_side_packet: "REFINE_LANDMARKS:refine_face_landmarks" }
"""
HOLISTIC_OUTPUTS = ["pose_landmarks", "pose_world_landmarks", "left_hand_landmarks", "right_hand_landmarks",
                    "face_landmarks"]


class MediaPipeDetector:
    """A MediaPipe solution, one instance per camera.

    solution: "holistic" (default) = mediapipe.solutions.holistic's models (HOLISTIC_GRAPH): the
    pose, and on the images detect() is asked for them (parts=True) both hands and the face mesh;
    the hands come from the hand landmark model run on crops around the pose's wrists (no palm
    detector, so a hand is found where the pose puts it), the face mesh is the 468-point one
    (refine_face_landmarks off: the iris refinement costs ~15 ms and the fit does not use the
    irises). "pose" = mediapipe.solutions.pose: the pose alone, hands and face None.
    static_image_mode: detect the person in every image (deterministic per image) instead of
    tracking from the previous frame (faster on video). Holistic keeps the face region of the
    previous call even in static mode (the same image twice gave face meshes up to 3.6 px apart
    on a rendered body, 8 px on a portrait), so in static mode its graph is reset before each image
    (~170 ms more per image; video mode is unaffected). min_detection_confidence and
    min_tracking_confidence as in MediaPipe. presence: the 0.10.21 solution graphs leave
    MediaPipe's own presence at 0, so it is taken as "the landmark projects inside the image".
    """

    MODEL_COMPLEXITY = 1  # the only pose landmark model the wheel ships

    def __init__(self, solution: str = "holistic", static_image_mode: bool = False,
                 min_detection_confidence: float = 0.5, min_tracking_confidence: float = 0.5):
        if solution not in SOLUTIONS:
            raise ValueError(f"landmarks encoder: solution {solution!r}, expected one of {SOLUTIONS}")
        try:
            import mediapipe as mp
        except ImportError as exc:
            raise EncoderUnavailable(f"the landmarks encoder needs mediapipe ({exc}); {INSTALL_HINT}") from exc
        self.solution = solution
        self._static = static_image_mode
        self._thresholds = (min_detection_confidence, min_tracking_confidence)
        self._pose_options = dict(static_image_mode=static_image_mode, model_complexity=self.MODEL_COMPLEXITY,
                                  smooth_landmarks=not static_image_mode, enable_segmentation=False,
                                  min_detection_confidence=min_detection_confidence,
                                  min_tracking_confidence=min_tracking_confidence)
        self._pose_factory = mp.solutions.pose.Pose
        self._reset_each_image = static_image_mode and solution == "holistic"
        self._solutions: Dict[str, object] = {}

    def _holistic(self):
        from google.protobuf import text_format
        from mediapipe.framework import calculator_pb2
        from mediapipe.python import solution_base

        config = text_format.Parse(HOLISTIC_GRAPH, calculator_pb2.CalculatorGraphConfig())
        detection, tracking = self._thresholds
        return solution_base.SolutionBase(
            graph_config=config, outputs=HOLISTIC_OUTPUTS,
            side_inputs={"model_complexity": self.MODEL_COMPLEXITY, "smooth_landmarks": not self._static,
                         "use_prev_landmarks": not self._static, "refine_face_landmarks": False,
                         "enable_segmentation": False},
            calculator_params={  # as mediapipe.solutions.holistic sets them
                "poselandmarkcpu__posedetectioncpu__TensorsToDetectionsCalculator.min_score_thresh": detection,
                "poselandmarkcpu__poselandmarkbyroicpu__tensorstoposelandmarksandsegmentation__"
                "ThresholdingCalculator.threshold": tracking})

    def _solution(self, camera_id: str):
        if camera_id not in self._solutions:
            self._solutions[camera_id] = self._holistic() if self.solution == "holistic" else \
                self._pose_factory(**self._pose_options)
        return self._solutions[camera_id]

    def detect(self, camera_id: str, rgb: np.ndarray, parts: bool = True) -> Optional[PoseLandmarks]:
        """rgb (H, W, 3) uint8; parts: run the hand and face models on this image (holistic only)."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"camera '{camera_id}': image must be (H, W, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
        solution = self._solution(camera_id)
        if self._reset_each_image:
            solution.reset()
        image = np.ascontiguousarray(rgb)
        result = solution.process({"image": image, "parts": bool(parts)}) if self.solution == "holistic" \
            else solution.process(image)
        if result.pose_landmarks is None or result.pose_world_landmarks is None:
            return None
        height, width = rgb.shape[:2]
        norm = np.array([[p.x, p.y, p.z, p.visibility] for p in result.pose_landmarks.landmark], dtype=np.float32)
        world = np.array([[p.x, p.y, p.z] for p in result.pose_world_landmarks.landmark], dtype=np.float32)
        image_xy = norm[:, :2] * np.array([width, height], dtype=np.float32)
        extra = {name: None if getattr(result, field, None) is None else _points(getattr(result, field), width, height)
                 for name, field in (("left_hand", "left_hand_landmarks"), ("right_hand", "right_hand_landmarks"),
                                     ("face", "face_landmarks"))}
        return PoseLandmarks(
            image_xy=image_xy,
            image_z=norm[:, 2] * width,
            world=world,
            visibility=np.clip(norm[:, 3], 0.0, 1.0),
            presence=in_image(image_xy, width, height),
            width=width,
            height=height,
            parts_fresh=bool(parts) or self.solution == "pose",
            **extra,
        )

    def reset(self, camera_id: str) -> None:
        if camera_id in self._solutions:
            self._solutions[camera_id].reset()

    def close(self) -> None:
        for solution in self._solutions.values():
            solution.close()
        self._solutions.clear()
