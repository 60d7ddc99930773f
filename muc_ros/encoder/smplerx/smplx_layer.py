"""SMPLer-X's own SMPL-X layer on top of muc_ros.body: mesh, projected joints, flat-hand poses.

SMPLer-X builds its layer with flat_hand_mean=False (predicted hand poses are offsets from the
file's mean hand) and the 17 face-contour landmarks (144 joints, of which it reports 137). The
layer is the user's SMPL-X file or, without one, the embedded default body model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.model import SmplerXOutput

# SMPLer-X's 137-joint set (25 body, 20 + 20 hand, 72 face) as indices into the 144 smplx joints
SMPLERX_JOINT_IDX = (
    0, 1, 2, 4, 5, 7, 8, 12, 16, 17, 18, 19, 20, 21, 60, 61, 62, 63, 64, 65, 59, 58, 57, 56, 55,
    37, 38, 39, 66, 25, 26, 27, 67, 28, 29, 30, 68, 34, 35, 36, 69, 31, 32, 33, 70,
    52, 53, 54, 71, 40, 41, 42, 72, 43, 44, 45, 73, 49, 50, 51, 74, 46, 47, 48, 75,
    22, 15, 57, 56, *range(76, 144),
)
HAND_JOINTS = slice(25, 55)  # full_pose rows of the left (25:40) and right (40:55) hand joints


def load_smplerx_layer(path: Optional[str] = None, device: "torch.device | str" = "cpu"):
    """The body model as SMPLer-X uses it: neutral, 10 betas, 10 expressions, mean hand added,
    face contour on. path: SMPL-X .npz file or folder; None = the embedded default model."""
    from muc_ros.body import load_body_model

    return load_body_model(path=path, gender="neutral", num_betas=C.NUM_BETAS, num_expression=C.NUM_EXPRESSION,
                           device=device, flat_hand_mean=False, use_face_contour=True)


@dataclass
class SmplxResult:
    """The layer's view of B predictions.

    mesh_cam (B, V, 3) metres, vertices + cam_trans in the virtual camera [smplx_mesh_cam];
    joint_proj (B, 137, 2) projected joints in output_hm cells (x / 12, y / 16) [smplx_joint_proj];
    full_pose (B, 55, 3) axis-angle radians, hands relative to the flat hand (mean hand added);
    pelvis (B, 3) metres, the root joint in model coordinates (before any translation).
    """

    mesh_cam: torch.Tensor
    joint_proj: torch.Tensor
    full_pose: torch.Tensor
    pelvis: torch.Tensor


def run_smplx_layer(out: SmplerXOutput, layer) -> SmplxResult:
    """Pose `layer` with the predictions of `out` (eyes at zero, as SMPLer-X) and project its joints."""
    dev = layer.device
    body = layer(
        global_orient=out.root_pose.to(dev), body_pose=out.body_pose.to(dev),
        left_hand_pose=out.lhand_pose.to(dev), right_hand_pose=out.rhand_pose.to(dev),
        jaw_pose=out.jaw_pose.to(dev), betas=out.betas.to(dev), expression=out.expression.to(dev),
    )
    if body.joints.shape[1] <= max(SMPLERX_JOINT_IDX):
        raise ValueError(f"SMPL-X layer gives {body.joints.shape[1]} joints, SMPLer-X needs 144 (face contour on)")
    t = out.cam_trans.to(dev)
    joints = body.joints[:, list(SMPLERX_JOINT_IDX)] + t[:, None]
    z = joints[..., 2] + 1e-4
    x = (joints[..., 0] / z * C.FOCAL[0] + C.PRINCPT[0]) * (C.OUTPUT_HM_SHAPE[2] / C.INPUT_BODY_SHAPE[1])
    y = (joints[..., 1] / z * C.FOCAL[1] + C.PRINCPT[1]) * (C.OUTPUT_HM_SHAPE[1] / C.INPUT_BODY_SHAPE[0])
    return SmplxResult(
        mesh_cam=body.vertices + t[:, None],
        joint_proj=torch.stack((x, y), dim=2),
        full_pose=body.full_pose,
        pelvis=body.skinned_joints[:, 0],
    )
