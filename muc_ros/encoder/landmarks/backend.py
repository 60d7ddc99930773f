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
from muc_ros.encoder.landmarks.flow import LandmarkFlow
from muc_ros.encoder.landmarks.tokens import token_shapes
from muc_ros.encoder.landmarks.topology import TORSO_LANDMARKS
from muc_ros.encoder.person import Appearance, SubjectTracker, box_iou, colour_histogram, region_around
from muc_ros.geometry.types import ImageFrame, InvalidInput, ViewEstimate

#: frames between two runs of the person detector while the subject is tracked
DETECT_EVERY = 10
#: images of a camera per run of the landmark model (optical flow on the others) and landmark-model
#: runs per run of the hand and face models, in video mode
LANDMARK_EVERY = 2
PARTS_EVERY = 3
SEEN = 0.5  # a landmark counts for the subject's box from this visibility
REGION_MARGIN = 1.3  # the landmark model sees the subject's box grown by this much
WHOLE_IMAGE = 0.7  # a region this share of the image or more: the whole image is used
MATCH_IOU = 0.3  # a landmarks' box is a detected person's from this IoU
TORSO_CORE = np.array([0.5, 0.7])  # the middle of the shoulders-hips box (clothes, not background)


class LandmarkEncoder(EncoderBackend):
    """See the module docstring.

    body_model / body_model_path: the SMPL-X body (None: the embedded default model).
    Intrinsics: a frame's own calibration (ImageFrame.camera, from its CameraInfo; the detected
    points are undistorted with it) when it has one, else intrinsics: {camera_id: (fx, fy, cx, cy)}
    pixels where given; other cameras are assumed to have a `hfov_deg` horizontal field of view
    and the principal point at the image centre.
    static_image_mode: run MediaPipe's detector on every image (deterministic per image) instead
    of tracking the person from frame to frame. In video mode, landmark_every: the landmark model
    runs on every n-th image of a camera, its landmarks are carried to the images between by
    optical flow (flow.py; the model runs whenever the flow loses the body, and the flow stands in
    for a run of the model that found nobody, or only someone else); parts_every: the hand and
    face models run on every n-th run of the landmark model, the estimator carries the last hands
    and face between (1 and 1: every model on every image). warm_start: start each camera's fits
    (body, hands, face) from its previous frame's solution. solution: "holistic" (pose, hands and face mesh,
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
                 boxes: "Optional[str | PersonBoxSource]" = None, landmark_every: int = LANDMARK_EVERY,
                 parts_every: int = PARTS_EVERY):
        for name, value in (("detect_every", detect_every), ("landmark_every", landmark_every),
                            ("parts_every", parts_every)):
            if int(value) < 1:
                raise ValueError(f"landmarks encoder: {name} is {value}, expected an integer >= 1")
        self.detector = detector or MediaPipeDetector(solution, static_image_mode=static_image_mode,
                                                      min_detection_confidence=min_detection_confidence)
        if track_subject and people is None:
            from muc_ros.encoder.landmarks.people import PersonDetector

            people = PersonDetector()
        self.people = people if track_subject else None
        self.static_image_mode = static_image_mode
        self.detect_every = int(detect_every)
        self.landmark_every = 1 if static_image_mode else int(landmark_every)
        self.parts_every = 1 if static_image_mode else int(parts_every)
        self.flow = LandmarkFlow()
        self._model_runs: Dict[str, int] = {}
        self.boxes = None if boxes in (None, "full_frame") else make_box_source(boxes)
        self._trackers: Dict[str, SubjectTracker] = {}
        self._frames: Dict[str, int] = {}
        self._stamps: Dict[str, int] = {}  # the last frame's stamp per camera
        self._others: Dict[str, List[np.ndarray]] = {}  # the last detection's other persons, per camera
        self._candidates: Dict[str, List[np.ndarray]] = {}  # the last detection's persons, per camera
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
            landmarks = self._landmarks(frame)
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

    # ------------------------------------------------------------------ which model, which person
    def _landmarks(self, frame: ImageFrame) -> Optional[PoseLandmarks]:
        """This frame's landmarks of the subject: carried by optical flow on the frames between two
        runs of the landmark model (when the flow holds and the subject's track accepts them), else
        from the model; remembered for the next frame's flow."""
        camera, stamp = frame.camera_id, frame.stamp_ns
        count = self._frames.get(camera, 0)
        self._frames[camera] = count + 1
        self._trackers.setdefault(camera, SubjectTracker())
        if stamp <= self._stamps.get(camera, -1):  # a new sequence (a bag loops, a recording restarts)
            self._new_sequence(camera)
            count = 0
        self._stamps[camera] = stamp
        landmarks = None
        subject = self.people is not None or self.boxes is not None
        given = self.boxes is not None and self.boxes.box_for(frame) is not None
        between = count % self.landmark_every and count % self.detect_every
        if between and not given:
            landmarks = self._followed(frame, subject)
        if landmarks is None:
            runs = self._model_runs.get(camera, 0)
            self._model_runs[camera] = runs + 1
            parts = runs % self.parts_every == 0
            landmarks = self._subject_landmarks(frame, count, parts) if subject else \
                self.detector.detect(camera, frame.pixels, parts=parts)
            if landmarks is None and not between and not given and not self.static_image_mode:
                landmarks = self._followed(frame, subject)  # the model lost the subject for this frame
        if landmarks is None or self.static_image_mode:
            self.flow.forget(camera)
        else:
            self.flow.remember(camera, frame.pixels, landmarks)
        return landmarks

    def _followed(self, frame: ImageFrame, subject: bool) -> Optional[PoseLandmarks]:
        """The previous frame's landmarks carried here by optical flow, when the flow holds and (where
        a subject is tracked) its track accepts them; else None."""
        tracker = self._trackers[frame.camera_id]
        if subject and not tracker.confirmed:
            return None
        landmarks = self.flow.track(frame.camera_id, frame.pixels)
        if landmarks is None or not subject:
            return landmarks
        seen = box_from_landmarks(landmarks)
        return landmarks if seen is not None and tracker.observe(frame.stamp_ns, seen) else None

    def _new_sequence(self, camera: str) -> None:
        self._trackers[camera].reset()
        self._appearance.pop(camera, None)
        self._frames[camera] = 1
        self._model_runs.pop(camera, None)
        self.flow.forget(camera)

    # ------------------------------------------------------------------ the subject
    def _subject_box(self, frame: ImageFrame, count: int) -> Optional[np.ndarray]:
        """The subject's box in this frame (the camera's `count`-th): a given box, else the tracked
        one (detecting every detect_every frames, and whenever the subject is not known)."""
        camera, stamp = frame.camera_id, frame.stamp_ns
        tracker = self._trackers[camera]
        height, width = frame.pixels.shape[:2]
        given = self.boxes.box_for(frame) if self.boxes is not None else None
        if given is not None:
            return tracker.force(stamp, given)
        if self.static_image_mode:  # each image alone
            tracker.reset()
            self._appearance.pop(camera, None)
        if self.people is not None and (not tracker.confirmed or count % self.detect_every == 0):
            candidates = self.people.detect(frame.pixels)
            subject = tracker.update(stamp, candidates, width, height)
            self._candidates[camera] = candidates
            self._others[camera] = [c for c in candidates if subject is None or not tracker.matches(c, stamp)]
            return subject
        return tracker.predicted(stamp)

    def _subject_landmarks(self, frame: ImageFrame, count: int, parts: bool) -> Optional[PoseLandmarks]:
        camera, stamp = frame.camera_id, frame.stamp_ns
        box = self._subject_box(frame, count)
        if self.static_image_mode:  # each image alone: the person chosen, nothing to keep it against
            return self._detect_in(frame, box, parts=parts)
        tracker = self._trackers[camera]
        appearance = self._appearance.setdefault(camera, Appearance())
        others: List[np.ndarray] = []
        hidden: List[np.ndarray] = []
        for attempt in range(2):
            landmarks = self._detect_in(frame, box, others, hidden, parts)
            if landmarks is None:
                return None
            seen = box_from_landmarks(landmarks)
            torso = torso_box(landmarks)
            colours = None if torso is None else colour_histogram(frame.pixels, torso)
            if seen is not None and not tracker.confirmed and self._another_candidate(camera, seen, box):
                tracker.force(stamp, seen)  # not confirmed yet: the person the model found in the region is chosen
            # colours tell persons apart where they overlap; elsewhere position decides (a turning or
            # lit-up torso changes its colours)
            looked = appearance.accepts(colours) or not self._crowded(camera, box, frame)
            if seen is None or (looked and tracker.observe(stamp, seen)):
                appearance.learn(colours)
                return landmarks
            self.detector.reset(camera)
            candidates = self._candidates.get(camera, [])
            rest = _all_but_nearest(candidates, box) if box is not None else []
            if not tracker.confirmed and rest:
                # a choice not confirmed whose region held someone else: the next best person instead
                height, width = frame.pixels.shape[:2]
                box = tracker.update(stamp, rest, width, height)
                tracker.persons_in_view = len(candidates)
                self._others[camera] = _all_but_nearest(candidates, box)
                others, hidden = [], []
                continue
            # the landmark model followed someone else: search the region again with the other persons
            # greyed out, and the torso of the one it followed
            others = self._others.get(camera, [])
            if torso is not None:
                centre, half = 0.5 * (torso[:2] + torso[2:]), 0.5 * (torso[2:] - torso[:2]) / TORSO_CORE
                hidden = [np.concatenate([centre - half, centre + half])]
        self.refused[camera] = self.refused.get(camera, 0) + 1
        return None

    def _another_candidate(self, camera: str, seen: np.ndarray, chosen: Optional[np.ndarray]) -> bool:
        """Whether the landmarks' box `seen` is one of the last detection's persons other than the
        `chosen` one (IoU >= 0.3 with it, and more than with the chosen box)."""
        if chosen is None:
            return False
        overlaps = [box_iou(seen, c) for c in self._candidates.get(camera, [])]
        best = max(overlaps, default=0.0)
        return best >= MATCH_IOU and best > box_iou(seen, chosen) and box_iou(seen, chosen) < MATCH_IOU

    def _crowded(self, camera: str, box: Optional[np.ndarray], frame: ImageFrame) -> bool:
        """Whether another person of the last detection reaches into the region around the subject's box."""
        if box is None:
            return bool(self._others.get(camera))
        height, width = frame.pixels.shape[:2]
        region = region_around(box, width, height, REGION_MARGIN).astype(np.float64)
        return any(box_iou(other, region) > 0.0 for other in self._others.get(camera, []))

    def _detect_in(self, frame: ImageFrame, box: Optional[np.ndarray], others: Sequence[np.ndarray] = (),
                   hidden: Sequence[np.ndarray] = (), parts: bool = True) -> Optional[PoseLandmarks]:
        """Landmarks in the region around `box` (the whole image when None), with the parts of the
        `others` boxes outside the subject's box, and the `hidden` boxes, greyed out."""
        pixels = frame.pixels
        if box is None:
            return self.detector.detect(frame.camera_id, pixels, parts=parts)
        height, width = pixels.shape[:2]
        x0, y0, x1, y1 = region_around(box, width, height, REGION_MARGIN)
        if x1 - x0 < 16 or y1 - y0 < 16:
            return None
        if (x1 - x0) * (y1 - y0) >= WHOLE_IMAGE * width * height and not others and not hidden:
            return self.detector.detect(frame.camera_id, pixels, parts=parts)  # the subject fills the view
        crop = np.array(pixels[y0:y1, x0:x1]) if others or hidden else np.ascontiguousarray(pixels[y0:y1, x0:x1])
        if others:
            inside = (slice(max(int(box[1]) - y0, 0), max(int(box[3]) - y0, 0)),
                      slice(max(int(box[0]) - x0, 0), max(int(box[2]) - x0, 0)))
            keep = crop[inside].copy()
            _grey(crop, others, x0, y0)
            crop[inside] = keep
        _grey(crop, hidden, x0, y0)
        found = self.detector.detect(frame.camera_id, crop, parts=parts)
        return None if found is None else in_full_image(found, np.array([x0, y0]), width, height)

    def close(self) -> None:
        self.detector.close()
        if self.people is not None:
            self.people.close()


def _all_but_nearest(boxes: Sequence[np.ndarray], box: np.ndarray) -> List[np.ndarray]:
    """`boxes` without the one that overlaps `box` most."""
    if not boxes:
        return []
    nearest = int(np.argmax([box_iou(b, box) for b in boxes]))
    return [b for i, b in enumerate(boxes) if i != nearest]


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
