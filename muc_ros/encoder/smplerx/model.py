"""The whole SMPLer-X network, state_dict-compatible with the official checkpoints (test mode only)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Dict

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.geometry import restore_box
from muc_ros.encoder.smplerx.heads import BodyRegressor, BoxNet, FaceRegressor, HandRegressor, HandRoI, PositionNet
from muc_ros.encoder.smplerx.vit import ViT
from muc_ros.geometry.rotations import rot6d_to_axis_angle


@dataclass
class SmplerXOutput:
    """Test-mode outputs for B crops (names of the official output dict in brackets).

    Rotations are axis-angle, radians, in the virtual crop camera's frame; hand poses are offsets
    from the SMPL-X mean hand pose (SMPLer-X's layer uses flat_hand_mean=False).
    """

    root_pose: torch.Tensor  # (B, 3) [smplx_root_pose]
    body_pose: torch.Tensor  # (B, 63) 21 joints [smplx_body_pose]
    lhand_pose: torch.Tensor  # (B, 45) 15 joints, relative to the mean hand [smplx_lhand_pose]
    rhand_pose: torch.Tensor  # (B, 45) [smplx_rhand_pose]
    jaw_pose: torch.Tensor  # (B, 3) [smplx_jaw_pose]
    betas: torch.Tensor  # (B, 10) [smplx_shape]
    expression: torch.Tensor  # (B, 10) [smplx_expr]
    cam_trans: torch.Tensor  # (B, 3) metres, smplx transl in the virtual camera [cam_trans]
    joint_img: torch.Tensor  # (B, 65, 3) 25 body + 20 left + 20 right joints, output_hm cells [joint_img]
    lhand_box: torch.Tensor  # (B, 4) xyxy, pixels of the 384 x 512 crop [lhand_bbox]
    rhand_box: torch.Tensor  # (B, 4) [rhand_bbox]
    face_box: torch.Tensor  # (B, 4) [face_bbox]
    task_tokens: torch.Tensor  # (B, 31, D) backbone task tokens after the last norm
    hand_tokens: torch.Tensor  # (B, 40, 512) hand-regressor joint features: 20 left (mirrored crop), 20 right

    def to_numpy(self) -> Dict[str, np.ndarray]:
        """Every field as a float32 numpy array on the CPU."""
        return {f.name: getattr(self, f.name).detach().float().cpu().numpy() for f in fields(self)}


def _pose(rot6d: torch.Tensor) -> torch.Tensor:
    """(N, 6) 6D rotations -> (N, 3) float32 axis-angle, radians; degenerate (NaN) rows -> zero rotation."""
    return torch.nan_to_num(rot6d_to_axis_angle(rot6d.float()), nan=0.0)


def camera_translation(cam_param: torch.Tensor) -> torch.Tensor:
    """(B, 3) camera head output (tx, ty, g) -> (B, 3) translation (tx, ty, k * sigmoid(g)), metres.

    k = sqrt(fx * fy * 2.5^2 / (256 * 192)) ~ 56.4 for the virtual focal (5000, 5000).
    """
    return torch.cat((cam_param[:, :2], C.CAMERA_DEPTH_SCALE * torch.sigmoid(cam_param[:, 2:3])), dim=1)


class SmplerX(nn.Module):
    """SMPLer-X for one size. Input: (B, 3, 512, 384) person crops, RGB in [0, 1], no mean/std.

    Children (and so checkpoint keys) are encoder, body_position_net, body_regressor, box_net,
    hand_roi_net, hand_position_net, hand_regressor, face_regressor. The SMPL-X layer is not part of
    the network (its buffers are never in checkpoints); see smplx_layer.py.
    """

    def __init__(self, size: C.SmplerXSize):
        super().__init__()
        d = size.embed_dim
        self.size = size
        self.encoder = ViT(size)
        self.body_position_net = PositionNet(d, C.NUM_BODY_POS_JOINTS, C.OUTPUT_HM_SHAPE)
        self.body_regressor = BodyRegressor(d)
        self.box_net = BoxNet(d)
        self.hand_roi_net = HandRoI(d)
        self.hand_position_net = PositionNet(d, C.NUM_HAND_POS_JOINTS, C.OUTPUT_HAND_HM_SHAPE)
        self.hand_regressor = HandRegressor(d)
        self.face_regressor = FaceRegressor(d)

    def forward(self, img: torch.Tensor) -> SmplerXOutput:
        if img.ndim != 4 or tuple(img.shape[1:]) != (3, *C.INPUT_IMG_SHAPE):
            raise ValueError(f"SmplerX.forward: got input of shape {tuple(img.shape)}, expected (B, 3, 512, 384)")
        b = img.shape[0]
        body_img = F.interpolate(img, C.INPUT_BODY_SHAPE)  # nearest, as the official forward

        img_feat, tokens = self.encoder(body_img)
        body_hm, body_joints = self.body_position_net(img_feat)
        root6, body6, betas, cam_param = self.body_regressor(
            tokens[:, C.TOKEN_BODY], tokens[:, C.TOKEN_SHAPE], tokens[:, C.TOKEN_CAMERA], body_joints
        )
        root_pose = _pose(root6)
        body_pose = _pose(body6.reshape(-1, 6)).reshape(b, -1)

        grid_hw, body_hw = C.OUTPUT_HM_SHAPE[1:], C.INPUT_BODY_SHAPE
        (lc, ls), (rc, rs), (fc, fs) = self.box_net(img_feat, body_hm)
        hand_aspect = C.INPUT_HAND_SHAPE[1] / C.INPUT_HAND_SHAPE[0]
        face_aspect = C.INPUT_FACE_SHAPE[1] / C.INPUT_FACE_SHAPE[0]
        lbox = restore_box(lc.float(), ls.float(), hand_aspect, C.HAND_BOX_EXTENSION, grid_hw, body_hw)
        rbox = restore_box(rc.float(), rs.float(), hand_aspect, C.HAND_BOX_EXTENSION, grid_hw, body_hw)
        fbox = restore_box(fc.float(), fs.float(), face_aspect, C.FACE_BOX_EXTENSION, grid_hw, body_hw)

        hand_feat = self.hand_roi_net(img_feat, lbox, rbox)
        _, hand_joints = self.hand_position_net(hand_feat)  # (2B, 20, 3) in the 16^3 hand grid
        hand6, hand_joint_feat = self.hand_regressor(hand_feat, hand_joints)
        hand_pose = _pose(hand6.reshape(-1, 6)).reshape(2 * b, -1)
        lhand_pose = (hand_pose[:b].reshape(b, -1, 3) * hand_pose.new_tensor([1.0, -1.0, -1.0])).reshape(b, -1)
        rhand_pose = hand_pose[b:]

        expr, jaw6 = self.face_regressor(tokens[:, C.TOKEN_EXPRESSION], tokens[:, C.TOKEN_JAW])
        jaw_pose = _pose(jaw6)

        hand_w = C.OUTPUT_HAND_HM_SHAPE[2]
        lhand_joints = torch.cat((hand_w - 1 - hand_joints[:b, :, :1], hand_joints[:b, :, 1:]), dim=2)
        joint_img = torch.cat(
            (
                body_joints.float(),
                _hand_joints_to_body_grid(lhand_joints.float(), lbox),
                _hand_joints_to_body_grid(hand_joints[b:].float(), rbox),
            ),
            dim=1,
        )
        to_crop = lbox.new_tensor([C.INPUT_IMG_SHAPE[1] / body_hw[1], C.INPUT_IMG_SHAPE[0] / body_hw[0]] * 2)
        return SmplerXOutput(
            root_pose=root_pose.float(),
            body_pose=body_pose.float(),
            lhand_pose=lhand_pose.float(),
            rhand_pose=rhand_pose.float(),
            jaw_pose=jaw_pose.float(),
            betas=betas.float(),
            expression=expr.float(),
            cam_trans=camera_translation(cam_param.float()),
            joint_img=joint_img,
            lhand_box=lbox * to_crop,
            rhand_box=rbox * to_crop,
            face_box=fbox * to_crop,
            task_tokens=tokens.float(),
            hand_tokens=torch.cat((hand_joint_feat[:b], hand_joint_feat[b:]), dim=1).float(),
        )


def _hand_joints_to_body_grid(joints: torch.Tensor, box: torch.Tensor) -> torch.Tensor:
    """(B, 20, 3) joints in the 16^3 hand grid of `box` (B, 4 xyxy body-input pixels) -> output_hm cells."""
    hx = C.OUTPUT_HM_SHAPE[2] / C.INPUT_BODY_SHAPE[1]
    hy = C.OUTPUT_HM_SHAPE[1] / C.INPUT_BODY_SHAPE[0]
    x = joints[..., 0] * ((box[:, None, 2] - box[:, None, 0]) * hx / C.OUTPUT_HAND_HM_SHAPE[2]) + box[:, None, 0] * hx
    y = joints[..., 1] * ((box[:, None, 3] - box[:, None, 1]) * hy / C.OUTPUT_HAND_HM_SHAPE[1]) + box[:, None, 1] * hy
    return torch.stack((x, y, joints[..., 2]), dim=2)


def build_model(size: str, device: "torch.device | str" = "cpu") -> SmplerX:
    """An SmplerX of `size` in eval mode on `device` (use 'meta' to build without allocating weights)."""
    with torch.device(device):
        model = SmplerX(C.get_size(size))
    return model.eval()
