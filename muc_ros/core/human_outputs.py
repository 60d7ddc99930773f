"""The fusion node's TF and ROS4HRI outputs as plain data (no rclpy): body_<id> on /tf, the tracked
body ids, and the body's human_description joint states (REP-155; maths in muc_ros.geometry.hri).

One declared frame. The fused body is expressed in the reference camera's optical frame. A set
without the reference camera is still fused, in the frame of the camera that stood in for it
(FusedBody.reference_camera_id and header.frame_id say which), but it moves neither body_<id> nor
the joint states: TF keeps the last transform in the declared frame, and the set is counted as
`sets_without_reference` in diagnostics with a throttled warning. Cameras are uncalibrated, so
nothing relates the other camera's frame to the declared one.

Body ids (REP-155: not persistent). One person is fused, so one body is tracked; it keeps its id
while it is fused at least every `lost_after` seconds of the node's clock. After a longer gap, or
when the stamps jump back by more than that (a bag played again), the next body gets a new id.
"""

from __future__ import annotations

import random
import string
from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from muc_ros.core.diagnostics import NodeStats
from muc_ros.geometry.hri import body_frame, hips_mid_point, human_joint_names, human_joint_positions, quaternion_wxyz
from muc_ros.geometry.rotations import axis_angle_to_matrix_np
from muc_ros.geometry.types import FusedBody

#: betas (NB,) -> rest positions (3, 3) of the pelvis, left hip and right hip, metres (the body model's)
HipRest = Callable[[np.ndarray], np.ndarray]


def new_body_id() -> str:
    """A short random id (REP-155) of 5 lowercase letters: it names topics (/humans/bodies/<id>/...), and a
    ROS name token may not start with a digit, as REP-155's uuid4 example sometimes would."""
    return "".join(random.choices(string.ascii_lowercase, k=5))


@dataclass
class HumanOutputs:
    """One fused body as TF + HRI data: body_<id> in `parent`, and its joint states."""

    stamp_ns: int
    body_id: str
    parent: str
    translation: np.ndarray     # (3,) metres, the hips' mid point in `parent`
    rotation_wxyz: np.ndarray   # (4,) body axes (x forward, z up) in `parent`
    joint_names: List[str]       # empty without joints=True
    joint_positions: np.ndarray  # (20,) radians, or (0,)

    @property
    def child(self) -> str:
        return f"body_{self.body_id}"


class HumanBodies:
    """Turns fused bodies into HumanOutputs and keeps the body id (see the module docstring).

    reference_camera() -> the configured reference camera id (the core's, once known); joints: compute
    the joint states too (hri.enabled; about 1 ms a body, so only when someone publishes them)."""

    def __init__(self, hip_rest: HipRest, reference_camera: Callable[[], str], stats: NodeStats,
                 warn: Callable[[str, str], None], lost_after_ns: int, joints: bool = True,
                 new_id: Callable[[], str] = new_body_id):
        self.hip_rest, self.reference_camera, self.stats, self.warn = hip_rest, reference_camera, stats, warn
        self.lost_after_ns = lost_after_ns
        self.joints = joints
        self.new_id = new_id
        self.body_id: Optional[str] = None
        self._last_seen_ns = 0   # node clock
        self._last_stamp_ns = 0  # body stamp

    def on_body(self, body: FusedBody, now_ns: int) -> Optional[HumanOutputs]:
        """The outputs for a fused body, or None for a set fused without the reference camera."""
        reference = self.reference_camera()
        if body.reference_camera_id != reference:
            self.stats.count("sets_without_reference")
            self.warn("sets_without_reference", f"set at {body.stamp_ns} ns has no view of the reference camera "
                      f"'{reference}': fused_body is in {body.frame_id} ({body.reference_camera_id}'s frame) for it; "
                      "body TF and joint states keep their last value")
            return None
        body_id = self._track(body.stamp_ns, now_ns)
        p = body.params
        root = axis_angle_to_matrix_np(p.global_orient)
        rotation, origin = body_frame(root, hips_mid_point(root, p.transl, self.hip_rest(p.betas)))
        return HumanOutputs(stamp_ns=body.stamp_ns, body_id=body_id, parent=body.frame_id, translation=origin,
                            rotation_wxyz=quaternion_wxyz(rotation),
                            joint_names=human_joint_names(body_id) if self.joints else [],
                            joint_positions=human_joint_positions(p.body_pose) if self.joints else np.zeros(0))

    def _track(self, stamp_ns: int, now_ns: int) -> str:
        lost = (self.body_id is None or now_ns - self._last_seen_ns > self.lost_after_ns
                or stamp_ns < self._last_stamp_ns - self.lost_after_ns)
        if lost:
            self.body_id = self.new_id()
            self.stats.count("body_ids")
        self._last_seen_ns, self._last_stamp_ns = now_ns, stamp_ns
        return self.body_id

    def tracked(self, now_ns: int) -> List[str]:
        """The body ids tracked at node clock now_ns (REP-155 /humans/bodies/tracked)."""
        if self.body_id is None or now_ns - self._last_seen_ns > self.lost_after_ns:
            return []
        return [self.body_id]


def hip_rest_of(model) -> HipRest:
    """The HipRest of a muc_ros.body BodyModel: rest joints 0-2 for the given betas (linear in them)."""
    template = model.j_template[:3].detach().cpu().numpy().astype(np.float64)                  # (3, 3)
    dirs = model.j_shape_dirs[:model.num_betas].detach().cpu().numpy().astype(np.float64)       # (NB, J*3)
    dirs = dirs.reshape(model.num_betas, -1, 3)[:, :3]                                         # (NB, 3, 3)

    def rest(betas: np.ndarray) -> np.ndarray:
        b = np.zeros(model.num_betas)
        given = np.asarray(betas, np.float64)[:model.num_betas]
        b[:len(given)] = given
        return template + np.einsum("n,njk->jk", b, dirs)

    return rest
