"""The part of the SMPL-X body the landmark fit moves: root + 21 body joints and 33 anchored points.

Built once from a body model's rest pose (betas and expression zero): each MediaPipe landmark is
attached rigidly to its anchor joint (topology.ANCHOR_JOINT_OF_LANDMARK) at the rest-pose offset of
its SMPL-X point. Forward kinematics over 22 joints is a few tiny matrix products, so the fit can
evaluate it and its Jacobian in closed form instead of skinning the whole mesh. Skinned-joint
landmarks match the body model exactly; vertex landmarks (face, heels, toes) drift by the few
millimetres that blend skinning and pose correctives add (measured in test_landmarks_fit.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import torch

from muc_ros.body.lbs import KinematicTree
from muc_ros.encoder.landmarks.topology import ANCHOR_JOINT_OF_LANDMARK, NUM_FIT_JOINTS, SMPLX_JOINT_OF_LANDMARK


@dataclass
class LandmarkSkeleton:
    """Rest-pose skeleton of the fit.

    rest_joints: (22, 3) metres, root + 21 body joints at zero pose (body model frame, y up).
    parents: (22,) long, parent of each joint (-1 for the root).
    anchors: (33,) long, joint (0..21) each landmark moves with.
    offsets: (33, 3) metres, each landmark's rest position minus its anchor's.
    """

    rest_joints: torch.Tensor
    parents: torch.Tensor
    anchors: torch.Tensor
    offsets: torch.Tensor

    def __post_init__(self) -> None:
        self._tree = KinematicTree.of(self.parents.tolist())
        chain = torch.zeros(len(self.anchors), NUM_FIT_JOINTS)
        for i, joint in enumerate(self.anchors.tolist()):
            while joint >= 0:
                chain[i, joint] = 1.0
                joint = int(self.parents[joint])
        #: (33, 22) 1 where the joint's rotation moves the landmark (the anchor and its ancestors)
        self.chain = chain

    @classmethod
    def from_body_model(cls, model) -> "LandmarkSkeleton":
        """Read the rest pose of a muc_ros.body BodyModel (betas = 0)."""
        with torch.no_grad():
            rest = model(betas=torch.zeros(1, model.num_betas, dtype=model.dtype))
        joints = rest.joints[0].to(torch.float32)
        skinned = rest.skinned_joints[0, :NUM_FIT_JOINTS].to(torch.float32)
        parents = torch.as_tensor(model.parents[:NUM_FIT_JOINTS], dtype=torch.long).clone()
        parents[0] = -1
        anchors = torch.as_tensor(ANCHOR_JOINT_OF_LANDMARK, dtype=torch.long)
        points = joints[torch.as_tensor(SMPLX_JOINT_OF_LANDMARK)]
        return cls(rest_joints=skinned, parents=parents, anchors=anchors, offsets=points - skinned[anchors])

    def forward_kinematics(self, local: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Pose the skeleton.

        local: (B, 22, 3, 3) local joint rotations (root first = global orientation).
        Returns landmarks (B, 33, 3) metres (body model frame, transl = 0, the root joint stays at
        its rest position as in SMPL-X), joint positions (B, 22, 3) and global rotations (B, 22, 3, 3).
        """
        batch = local.shape[0]
        joints = self.rest_joints.expand(batch, NUM_FIT_JOINTS, 3)
        positions, rotations, _ = self._tree.transforms(local, joints)
        points = positions[:, self.anchors] + (rotations[:, self.anchors] @ self.offsets[:, :, None])[..., 0]
        return points, positions, rotations
