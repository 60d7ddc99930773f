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

import numpy as np

from muc_ros.encoder.base import EncoderBackend
from muc_ros.encoder.boxes import PersonBoxSource, make_box_source
from muc_ros.encoder.landmarks.detector import LandmarkDetector, MediaPipeDetector, PoseLandmarks, in_full_image
from muc_ros.encoder.landmarks.estimator import ENCODER_NAME, ENCODER_VERSION, LandmarkEstimator, ViewInput
from muc_ros.encoder.landmarks.tokens import token_shapes
from muc_ros.encoder.landmarks.topology import TORSO_LANDMARKS
from muc_ros.encoder.person import Appearance, SubjectTracker, colour_histogram, region_around
from muc_ros.geometry.types import ImageFrame, InvalidInput, ViewEstimate

#: frames between two runs of the person detector while the subject is tracked
DETECT_EVERY = 10
SEEN = 0.5  # a landmark counts for the subject's box from this visibility
REGION_MARGIN = 1.3  # the landmark model sees the subject's box grown by this much
WHOLE_IMAGE = 0.7  # a region this share of the image or more: the whole image is used
TORSO_CORE = np.array([0.5, 0.7])  # the middle of the shoulders-hips box (clothes, not background)


class LandmarkEncoder(EncoderBackend):
    """See the module docstring.

    body_model / body_model_path: the SMPL-X body (None: the embedded default model).
    Intrinsics: a frame's own calibration (ImageFrame.camera, from its CameraInfo; the detected
    points are undistorted with it) when it has one, else intrinsics: {camera_id: (fx, fy, cx, cy)}
    pixels where given; other cameras are assumed to have a `hfov_deg` horizontal field of view
    and the principal point at the image centre.
    static_image_mode: run MediaPipe's detector on every image (deterministic per image) instead
    of tracking the person from frame to frame. warm_start: start each camera's fits (body, hands,
    face) from its previous frame's solution. solution: "holistic" (pose, hands and face mesh,
    default) or "pose" (the body alone, ~10 ms faster; hands and face neutral). detector: any
    LandmarkDetector (default MediaPipeDetector(solution)).

    The subject (muc_ros.encoder.person): `people` (a PersonDetector, default MediaPipe's person
    detector; None = track_subject off) finds every person every `detect_every` frames, a
    SubjectTracker per camera chooses the largest, most central one and keeps it; the landmark
    model runs on the image region around the subject only, and its landmarks must fit the track
    (else the camera's landmark tracking is reset and the region searched again; still someone
    else: no estimate, counted as bystander_refused). boxes: a PersonBoxSource ('topic' or a
    DetectorBoxes) whose box, where it has one for a frame, is the subject. notes(camera_id) says
    how many persons the last detection saw.
    """

    name = ENCODER_NAME
    version = ENCODER_VERSION

    def __init__(self, body_model=None, body_model_path: Optional[str] = None,
                 intrinsics: Optional[Mapping[str, Tuple[float, float, float, float]]] = None,
                 hfov_deg: float = 60.0, static_image_mode: bool = False, min_detection_confidence: float = 0.5,
                 warm_start: bool = True, solution: str = "holistic", detector: Optional[LandmarkDetector] = None,
                 track_subject: bool = True, people=None, detect_every: int = DETECT_EVERY,
                 boxes: "Optional[str | PersonBoxSource]" = None):
        self.detector = detector or MediaPipeDetector(solution, static_image_mode=static_image_mode,
                                                      min_detection_confidence=min_detection_confidence)
        if track_subject and people is None:
            from muc_ros.encoder.landmarks.people import PersonDetector

            people = PersonDetector()
        self.people = people if track_subject else None
        self.static_image_mode = static_image_mode
        self.detect_every = max(1, int(detect_every))
        self.boxes = None if boxes in (None, "full_frame") else make_box_source(boxes)
        self._trackers: Dict[str, SubjectTracker] = {}
        self._frames: Dict[str, int] = {}
        self._others: Dict[str, List[np.ndarray]] = {}  # the last detection's other persons, per camera
        self._appearance: Dict[str, Appearance] = {}
        self.refused: Dict[str, int] = {}
        #: per camera, the landmarks (full-image pixels) the last estimate() call used; no entry where it found no one
        self.last_landmarks: Dict[str, PoseLandmarks] = {}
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
        self.last_landmarks = {}
        for k, frame in enumerate(frames):
            pixels = frame.pixels
            if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.dtype.name != "uint8" or min(pixels.shape[:2]) < 16:
                raise InvalidInput(f"landmarks encoder: image from camera '{frame.camera_id}' at stamp "
                                   f"{frame.stamp_ns} is {pixels.shape} {pixels.dtype}, expected (H>=16, W>=16, 3) "
                                   "uint8 RGB", "bad_image")
            landmarks = self._subject_landmarks(frame) if self.people is not None or self.boxes is not None \
                else self.detector.detect(frame.camera_id, pixels)
            if landmarks is not None:
                self.last_landmarks[frame.camera_id] = landmarks
                views.append(ViewInput(frame.stamp_ns, frame.camera_id, frame.frame_id, landmarks, frame.camera))
                slots.append(k)
        out: List[Optional[ViewEstimate]] = [None] * len(frames)
        for k, estimate in zip(slots, self.estimator.estimate(views)):
            out[k] = estimate
        return out

    def notes(self, camera_id: str) -> Dict[str, str]:
        tracker = self._trackers.get(camera_id)
        if tracker is None:
            return {}
        return {"persons_in_view": str(tracker.persons_in_view),
                "bystander_refused": str(self.refused.get(camera_id, 0))}

    # ------------------------------------------------------------------ the subject
    def _subject_box(self, frame: ImageFrame) -> Optional[np.ndarray]:
        """The subject's box in this frame: a given box, else the tracked one (detecting every
        detect_every frames, and whenever the subject is not known)."""
        camera, stamp = frame.camera_id, frame.stamp_ns
        tracker = self._trackers.setdefault(camera, SubjectTracker())
        height, width = frame.pixels.shape[:2]
        given = self.boxes.box_for(frame) if self.boxes is not None else None
        if given is not None:
            return tracker.force(stamp, given)
        if self.static_image_mode or stamp <= tracker.last_stamp_ns:  # each image alone, or a new sequence
            tracker.reset()
            self._appearance.pop(camera, None)
        count = self._frames.get(camera, 0)
        self._frames[camera] = count + 1
        if self.people is not None and (not tracker.confirmed or count % self.detect_every == 0):
            candidates = self.people.detect(frame.pixels)
            subject = tracker.update(stamp, candidates, width, height)
            self._others[camera] = [c for c in candidates if subject is None or not tracker.matches(c, stamp)]
            return subject
        return tracker.predicted(stamp)

    def _subject_landmarks(self, frame: ImageFrame) -> Optional[PoseLandmarks]:
        camera, stamp = frame.camera_id, frame.stamp_ns
        box = self._subject_box(frame)
        if self.static_image_mode:  # each image alone: the person chosen, nothing to keep it against
            return self._detect_in(frame, box)
        tracker = self._trackers[camera]
        appearance = self._appearance.setdefault(camera, Appearance())
        others: List[np.ndarray] = []
        hidden: List[np.ndarray] = []
        for attempt in range(2):
            landmarks = self._detect_in(frame, box, others, hidden)
            if landmarks is None:
                return None
            seen = box_from_landmarks(landmarks)
            torso = torso_box(landmarks)
            colours = None if torso is None else colour_histogram(frame.pixels, torso)
            if seen is None or (appearance.accepts(colours) and tracker.observe(stamp, seen)):
                appearance.learn(colours)
                return landmarks
            # the landmark model followed someone else: search the region again with the other persons
            # greyed out, and the torso of the one it followed
            self.detector.reset(camera)
            others = self._others.get(camera, [])
            if torso is not None:
                centre, half = 0.5 * (torso[:2] + torso[2:]), 0.5 * (torso[2:] - torso[:2]) / TORSO_CORE
                hidden = [np.concatenate([centre - half, centre + half])]
        self.refused[camera] = self.refused.get(camera, 0) + 1
        return None

    def _detect_in(self, frame: ImageFrame, box: Optional[np.ndarray], others: Sequence[np.ndarray] = (),
                   hidden: Sequence[np.ndarray] = ()) -> Optional[PoseLandmarks]:
        """Landmarks in the region around `box` (the whole image when None), with the parts of the
        `others` boxes outside the subject's box, and the `hidden` boxes, greyed out."""
        pixels = frame.pixels
        if box is None:
            return self.detector.detect(frame.camera_id, pixels)
        height, width = pixels.shape[:2]
        x0, y0, x1, y1 = region_around(box, width, height, REGION_MARGIN)
        if x1 - x0 < 16 or y1 - y0 < 16:
            return None
        if (x1 - x0) * (y1 - y0) >= WHOLE_IMAGE * width * height and not others and not hidden:
            return self.detector.detect(frame.camera_id, pixels)  # the subject fills the view
        crop = np.array(pixels[y0:y1, x0:x1]) if others or hidden else np.ascontiguousarray(pixels[y0:y1, x0:x1])
        if others:
            inside = (slice(max(int(box[1]) - y0, 0), max(int(box[3]) - y0, 0)),
                      slice(max(int(box[0]) - x0, 0), max(int(box[2]) - x0, 0)))
            keep = crop[inside].copy()
            _grey(crop, others, x0, y0)
            crop[inside] = keep
        _grey(crop, hidden, x0, y0)
        found = self.detector.detect(frame.camera_id, crop)
        return None if found is None else in_full_image(found, np.array([x0, y0]), width, height)

    def close(self) -> None:
        self.detector.close()
        if self.people is not None:
            self.people.close()


def box_from_landmarks(landmarks: PoseLandmarks) -> Optional[np.ndarray]:
    """The box of the visible landmarks grown by 10 % (about a detected person's box), or None when
    fewer than 4 are visible."""
    visible = (landmarks.visibility >= SEEN) & (landmarks.presence > 0)
    if int(visible.sum()) < 4:
        return None
    points = landmarks.image_xy[visible].astype(np.float64)
    lo, hi = points.min(0), points.max(0)
    centre, half = 0.5 * (lo + hi), 0.55 * (hi - lo)
    return np.concatenate([centre - half, centre + half])


def torso_box(landmarks: PoseLandmarks) -> Optional[np.ndarray]:
    """The middle of the box between the shoulders and hips (the clothes' colours), when all four are
    visible."""
    if not np.all(landmarks.visibility[TORSO_LANDMARKS] >= SEEN):
        return None
    points = landmarks.image_xy[TORSO_LANDMARKS].astype(np.float64)
    lo, hi = points.min(0), points.max(0)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * TORSO_CORE
    return np.concatenate([centre - half, centre + half])


def _grey(crop: np.ndarray, boxes: Sequence[np.ndarray], x0: int, y0: int) -> None:
    """Paint the image boxes (xyxy pixels of the whole image) grey in a crop whose corner is (x0, y0)."""
    for b in boxes:
        bx0, by0, bx1, by1 = (int(v) for v in np.round(b))
        crop[max(by0 - y0, 0):max(by1 - y0, 0), max(bx0 - x0, 0):max(bx1 - x0, 0)] = 128
