"""EncoderBackend "landmarks": MediaPipe Holistic landmarks fitted to the SMPL-X body, offline on CPU.

Per image: MediaPipe Holistic finds the person, its 33 pose landmarks (image and world
coordinates, visibility), its hands (21 landmarks each) and its face mesh (468 points) -> the
body's global orientation, body pose and translation are fitted to the pose landmarks
(fitting.py), each found hand's finger pose to its hand landmarks (hands.py), jaw pose and
expression to the face mesh (face.py), whose orientation also turns the head -> ViewEstimate
with tokens that carry the landmarks' visibility, presence and coordinates and, per hand and for
the face, whether it was found and how well it was fitted (tokens.py). A hand or face MediaPipe
did not find stays neutral with zero confidence; eyes and betas are never estimated. An image
without a person gives None.
"""

from __future__ import annotations

from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from muc_ros.encoder.base import EncoderBackend
from muc_ros.encoder.landmarks.detector import LandmarkDetector, MediaPipeDetector
from muc_ros.encoder.landmarks.estimator import ENCODER_NAME, ENCODER_VERSION, LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.tokens import token_shapes
from muc_ros.geometry.types import ImageFrame, InvalidInput, ViewEstimate


class LandmarkEncoder(EncoderBackend):
    """See the module docstring.

    body_model / body_model_path: the SMPL-X body (None: the embedded default model).
    intrinsics: {camera_id: (fx, fy, cx, cy)} pixels where known; other cameras are assumed to
    have a `hfov_deg` horizontal field of view and the principal point at the image centre.
    static_image_mode: run MediaPipe's detector on every image (deterministic per image) instead
    of tracking the person from frame to frame. warm_start: start each camera's fits (body, hands,
    face) from its previous frame's solution. solution: "holistic" (pose, hands and face mesh,
    default) or "pose" (the body alone, ~10 ms faster; hands and face neutral). detector: any
    LandmarkDetector (default MediaPipeDetector(solution)).
    """

    name = ENCODER_NAME
    version = ENCODER_VERSION

    def __init__(self, body_model=None, body_model_path: Optional[str] = None,
                 intrinsics: Optional[Mapping[str, Tuple[float, float, float, float]]] = None,
                 hfov_deg: float = 60.0, static_image_mode: bool = False, min_detection_confidence: float = 0.5,
                 warm_start: bool = True, solution: str = "holistic", detector: Optional[LandmarkDetector] = None):
        self.detector = detector or MediaPipeDetector(solution, static_image_mode=static_image_mode,
                                                      min_detection_confidence=min_detection_confidence)
        if body_model is None:
            from muc_ros.body import load_body_model

            body_model = load_body_model(path=body_model_path)
        self.estimator = LandmarkEstimator(body_model, intrinsics=intrinsics, hfov_deg=hfov_deg, warm_start=warm_start)

    @property
    def token_shapes(self) -> Dict[str, tuple]:
        return token_shapes()

    def estimate(self, frames: Sequence[ImageFrame]) -> List[Optional[ViewEstimate]]:
        """One ViewEstimate per frame, None where no person was found; bad images raise InvalidInput."""
        views: List[ViewInput] = []
        slots: List[int] = []
        for k, frame in enumerate(frames):
            pixels = frame.pixels
            if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.dtype.name != "uint8" or min(pixels.shape[:2]) < 16:
                raise InvalidInput(f"landmarks encoder: image from camera '{frame.camera_id}' at stamp "
                                   f"{frame.stamp_ns} is {pixels.shape} {pixels.dtype}, expected (H>=16, W>=16, 3) "
                                   "uint8 RGB", "bad_image")
            landmarks = self.detector.detect(frame.camera_id, pixels)
            if landmarks is not None:
                views.append(ViewInput(frame.stamp_ns, frame.camera_id, frame.frame_id, landmarks))
                slots.append(k)
        out: List[Optional[ViewEstimate]] = [None] * len(frames)
        for k, estimate in zip(slots, self.estimator.estimate(views)):
            out[k] = estimate
        return out

    def close(self) -> None:
        self.detector.close()
