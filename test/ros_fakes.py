"""Small stand-ins for the fusion pipeline, the body model and an encoder backend (ROS node tests)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence

import numpy as np
import torch

from muc_ros.encoder.base import EncoderBackend
from muc_ros.geometry.types import FusedBody, ImageFrame, InvalidInput, SmplxParams, ViewEstimate, stack_params

NUM_VERTICES = 8
FACES = np.array([[0, 1, 2], [2, 3, 0], [4, 5, 6], [6, 7, 4], [0, 4, 7], [7, 3, 0]], np.int64)
PARENTS = np.array([-1, 0, 0, 1, 2])


@dataclass
class FakeOutput:
    body: FusedBody
    vertices: np.ndarray
    joints: np.ndarray
    faces: np.ndarray
    masked: dict


def fake_view(camera_id: str, stamp_ns: int, transl=(0.0, 0.0, 3.0), frame_id: Optional[str] = None) -> ViewEstimate:
    return ViewEstimate(stamp_ns=stamp_ns, camera_id=camera_id, frame_id=frame_id or f"{camera_id}_optical",
                        params=SmplxParams(transl=np.asarray(transl, np.float32)),
                        task_tokens=np.zeros((0, 0), np.float32), hand_tokens=np.zeros((0, 0), np.float32))


class FakeBodyModel:
    """A cube whose vertices follow transl; 5 joints at transl."""

    dtype = torch.float32
    vertex_region = torch.tensor([0, 0, 1, 1, 2, 2, 3, 3])
    parents = torch.from_numpy(PARENTS)

    def __call__(self, transl=None, **_):
        cube = torch.tensor([[x, y, z] for z in (0.0, 0.2) for x, y in ((0, 0), (0.2, 0), (0.2, 0.2), (0, 0.2))])
        t = transl if transl is not None else torch.zeros(1, 3)
        out = type("Out", (), {})()
        out.vertices = cube[None] + t[:, None]
        out.joints = t[:, None].repeat(1, 5, 1)
        return out


class FakePipeline:
    """Plain average of the views' parameters, expressed in the reference view's frame."""

    def __init__(self, fail_on_stamp: Optional[int] = None, invalid_on_stamp: Optional[int] = None):
        self.calls: List[List[str]] = []
        self.fail_on_stamp = fail_on_stamp
        self.invalid_on_stamp = invalid_on_stamp
        self.body_model = FakeBodyModel()

    def fuse(self, views: Sequence[ViewEstimate], reference_camera_id: str, stamp_ns: int) -> FakeOutput:
        self.calls.append([v.camera_id for v in views])
        if stamp_ns == self.fail_on_stamp:
            raise RuntimeError("fake pipeline failure")
        if stamp_ns == self.invalid_on_stamp:
            raise InvalidInput("no valid view", "no_valid_view")
        stacked = stack_params([v.params for v in views])
        params = SmplxParams(**{k: v.mean(0) for k, v in stacked.items()})
        frame = next((v.frame_id for v in views if v.camera_id == reference_camera_id), views[0].frame_id)
        n = len(views)
        body = FusedBody(stamp_ns=stamp_ns, frame_id=frame, params=params, reference_camera_id=reference_camera_id,
                         camera_ids=[v.camera_id for v in views], view_stamps_ns=[v.stamp_ns for v in views],
                         joint_weights=np.full((n, 52), 1.0 / n, np.float32),
                         betas_weights=np.full((n, 10), 1.0 / n, np.float32),
                         expression_weights=np.full((n, 10), 1.0 / n, np.float32), fusion_mode="average")
        out = self.body_model(transl=torch.from_numpy(params.transl[None]))
        return FakeOutput(body, out.vertices[0].numpy(), out.joints[0].numpy(), FACES, {})


class FakeBackend(EncoderBackend):
    """Returns a view at transl = (mean pixel value, 0, 3); None for an all-black image."""

    name = "fake"
    version = "0"

    def __init__(self, fail: bool = False):
        self.frames: List[ImageFrame] = []
        self.fail = fail

    @property
    def token_shapes(self):
        return {"task_tokens": (0, 0), "hand_tokens": (0, 0)}

    def estimate(self, frames: Sequence[ImageFrame]) -> List[Optional[ViewEstimate]]:
        if self.fail:
            raise RuntimeError("fake encoder failure")
        self.frames.extend(frames)
        out = []
        for f in frames:
            level = float(np.asarray(f.pixels).mean())
            out.append(None if level == 0 else fake_view("ignored", 0, (level, 0.0, 3.0), frame_id="ignored"))
        return out
