"""The SMPLer-X heads after the backbone: joint heat maps, box net, hand RoI, regressors.

Module and child names (and their nn.Sequential indices) match the official checkpoints.
Shapes below are for one batch of B crops with backbone width D.
"""

from __future__ import annotations

from typing import Sequence, Tuple

import torch
import torch.nn as nn

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.geometry import roi_align, sample_joint_features, soft_argmax_2d, soft_argmax_3d


def linear_stack(dims: Sequence[int]) -> nn.Sequential:
    """Linear layers with ReLU between them, none after the last."""
    layers = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def conv1x1_stack(dims: Sequence[int], bn_relu_last: bool) -> nn.Sequential:
    """1x1 convolutions, BatchNorm + ReLU after each but (unless bn_relu_last) the last."""
    layers = []
    for i in range(len(dims) - 1):
        layers.append(nn.Conv2d(dims[i], dims[i + 1], kernel_size=1))
        if i < len(dims) - 2 or bn_relu_last:
            layers += [nn.BatchNorm2d(dims[i + 1]), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


def deconv_stack(dims: Sequence[int]) -> nn.Sequential:
    """x2 transposed convolutions (kernel 4, stride 2, padding 1, no bias), each with BatchNorm + ReLU."""
    layers = []
    for i in range(len(dims) - 1):
        layers += [
            nn.ConvTranspose2d(dims[i], dims[i + 1], kernel_size=4, stride=2, padding=1, bias=False),
            nn.BatchNorm2d(dims[i + 1]),
            nn.ReLU(inplace=True),
        ]
    return nn.Sequential(*layers)


class PositionNet(nn.Module):
    """Features (N, D, H, W) -> softmaxed 3D heat maps (N, J, hd, H, W) and soft-argmax joints (N, J, 3).

    Joints are (x, y, z) in cells of the (hd, H, W) grid.
    """

    def __init__(self, feat_dim: int, num_joints: int, hm_shape: Tuple[int, int, int]):
        super().__init__()
        self.num_joints = num_joints
        self.hm_shape = hm_shape
        self.conv = conv1x1_stack([feat_dim, num_joints * hm_shape[0]], bn_relu_last=False)

    def forward(self, feat: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        logits = self.conv(feat).reshape(-1, self.num_joints, *self.hm_shape)
        joints = soft_argmax_3d(logits)
        n = logits.shape[0]
        heatmap = torch.softmax(logits.reshape(n, self.num_joints, -1), dim=2).reshape(logits.shape)
        return heatmap, joints


class BodyRegressor(nn.Module):
    """Body tokens (B, 25, D), shape token (B, D), camera token (B, D), body joints (B, 25, 3) ->
    root pose (B, 6), body pose (B, 126) as 6D rotations, betas (B, 10), camera (B, 3) = (tx, ty, g)."""

    def __init__(self, feat_dim: int):
        super().__init__()
        joint_in = C.NUM_BODY_POS_JOINTS * (C.JOINT_FEAT_DIM + 3)
        self.body_conv = linear_stack([feat_dim, C.JOINT_FEAT_DIM])
        self.root_pose_out = linear_stack([joint_in, 6])
        self.body_pose_out = linear_stack([joint_in, C.NUM_BODY_ROT_JOINTS * 6])
        self.shape_out = linear_stack([feat_dim, C.NUM_BETAS])
        self.cam_out = linear_stack([feat_dim, 3])

    def forward(self, body_tokens, shape_token, cam_token, body_joints):
        b = body_tokens.shape[0]
        feat = torch.cat((self.body_conv(body_tokens), body_joints), dim=2).reshape(b, -1)
        return self.root_pose_out(feat), self.body_pose_out(feat), self.shape_out(shape_token), self.cam_out(cam_token)


class BoxNet(nn.Module):
    """Image features (B, D, 16, 12) + body heat maps (B, 25, 16, 16, 12) -> left hand, right hand and
    face box centres (B, 2) in output_hm cells (x / 12, y / 16) and sizes (B, 2) in the same cells."""

    def __init__(self, feat_dim: int):
        super().__init__()
        in_dim = feat_dim + C.NUM_BODY_POS_JOINTS * C.OUTPUT_HM_SHAPE[0]
        self.deconv = deconv_stack([in_dim, C.BOX_FEAT_DIM, C.BOX_FEAT_DIM, C.BOX_FEAT_DIM])
        self.bbox_center = conv1x1_stack([C.BOX_FEAT_DIM, 3], bn_relu_last=False)
        self.lhand_size = linear_stack([C.BOX_FEAT_DIM, C.BOX_FEAT_DIM, 2])
        self.rhand_size = linear_stack([C.BOX_FEAT_DIM, C.BOX_FEAT_DIM, 2])
        self.face_size = linear_stack([C.BOX_FEAT_DIM, C.BOX_FEAT_DIM, 2])

    def forward(self, img_feat: torch.Tensor, body_heatmap: torch.Tensor):
        b = img_feat.shape[0]
        hm = body_heatmap.reshape(b, -1, C.OUTPUT_HM_SHAPE[1], C.OUTPUT_HM_SHAPE[2])
        feat = self.deconv(torch.cat((img_feat, hm), dim=1))  # (B, 256, 128, 96)
        centers = soft_argmax_2d(self.bbox_center(feat))  # (B, 3, 2) in 128 x 96 cells
        sampled = sample_joint_features(feat, centers)  # (B, 3, 256)
        sizes = (self.lhand_size(sampled[:, 0]), self.rhand_size(sampled[:, 1]), self.face_size(sampled[:, 2]))
        centers = centers / C.BOX_NET_DOWNSAMPLE
        return (centers[:, 0], sizes[0]), (centers[:, 1], sizes[1]), (centers[:, 2], sizes[2])


class HandRoI(nn.Module):
    """Image features (B, D, 16, 12) and hand boxes (B, 4) xyxy in body-input pixels (192 x 256) ->
    hand features (2B, D, 16, 16): rows [0:B] left hands mirrored to look right, rows [B:2B] right hands."""

    def __init__(self, feat_dim: int):
        super().__init__()
        self.deconv = deconv_stack([feat_dim, feat_dim // 2, feat_dim // 4])
        self.conv = conv1x1_stack([feat_dim // 4, feat_dim], bn_relu_last=False)

    def forward(self, img_feat: torch.Tensor, lhand_box: torch.Tensor, rhand_box: torch.Tensor) -> torch.Tensor:
        feat = self.deconv(img_feat)  # (B, D/4, 64, 48)
        scale = torch.tensor(
            [
                C.OUTPUT_HM_SHAPE[2] * C.HAND_ROI_UPSCALE / C.INPUT_BODY_SHAPE[1],
                C.OUTPUT_HM_SHAPE[1] * C.HAND_ROI_UPSCALE / C.INPUT_BODY_SHAPE[0],
            ] * 2,
            dtype=lhand_box.dtype,
            device=lhand_box.device,
        )
        out_hw = (C.OUTPUT_HAND_HM_SHAPE[1], C.OUTPUT_HAND_HM_SHAPE[2])
        left = torch.flip(roi_align(feat, lhand_box * scale, out_hw), dims=[3])
        right = roi_align(feat, rhand_box * scale, out_hw)
        return self.conv(torch.cat((left, right), dim=0).to(feat.dtype))


class HandRegressor(nn.Module):
    """Hand features (2B, D, 16, 16) and hand joints (2B, 20, 3) in the 16^3 hand grid ->
    hand poses (2B, 90) as 15 x 6D and the per-joint hand features (2B, 20, 512) it read."""

    def __init__(self, feat_dim: int):
        super().__init__()
        self.hand_conv = conv1x1_stack([feat_dim, C.JOINT_FEAT_DIM], bn_relu_last=True)
        self.hand_pose_out = linear_stack([C.NUM_HAND_POS_JOINTS * (C.JOINT_FEAT_DIM + 3), C.NUM_HAND_ROT_JOINTS * 6])

    def forward(self, hand_feat: torch.Tensor, hand_joints: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        n = hand_feat.shape[0]
        joint_feat = sample_joint_features(self.hand_conv(hand_feat), hand_joints[:, :, :2])
        pose = self.hand_pose_out(torch.cat((joint_feat, hand_joints.to(joint_feat.dtype)), dim=2).reshape(n, -1))
        return pose, joint_feat


class FaceRegressor(nn.Module):
    """Expression token (B, D), jaw token (B, D) -> expression (B, 10), jaw pose (B, 6) as 6D."""

    def __init__(self, feat_dim: int):
        super().__init__()
        self.expr_out = linear_stack([feat_dim, C.NUM_EXPRESSION])
        self.jaw_pose_out = linear_stack([feat_dim, 6])

    def forward(self, expr_token: torch.Tensor, jaw_token: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        return self.expr_out(expr_token), self.jaw_pose_out(jaw_token)
