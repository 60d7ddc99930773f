"""SMPLer-X sizes and the fixed numbers of its architecture (no torch here).

Every number mirrors the official configs (caizhongang/SMPLer-X main/config/config_smpler_x_*.py and
transformer_utils/configs/smpler_x/encoder/body_encoder_*.py) as recorded in shared/specs/.
Shapes are (height, width) unless named otherwise; heat-map shapes are (depth, height, width).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Tuple


@dataclass(frozen=True)
class SmplerXSize:
    """One SMPLer-X size: the ViT backbone's width and depth (the heads follow from the width)."""

    name: str
    embed_dim: int
    depth: int
    num_heads: int
    mlp_hidden: int
    #: total number of checkpoint parameters (specs/smplerx_<name>.json, params_total)
    num_params: int
    #: published V100 batch-1 speed, frames per second, detector excluded (REFERENCE.md)
    v100_fps: float

    @property
    def head_dim(self) -> int:
        return self.embed_dim // self.num_heads


SIZES: Dict[str, SmplerXSize] = {
    s.name: s
    for s in (
        SmplerXSize("s32", 384, 12, 12, 1536, 32_008_024, 36.2),
        SmplerXSize("b32", 768, 12, 12, 3072, 102_939_928, 33.1),
        SmplerXSize("l32", 1024, 24, 16, 4096, 326_654_872, 24.4),
        SmplerXSize("h32", 1280, 32, 16, 5120, 661_827_096, 17.5),
    )
}


def get_size(name: str) -> SmplerXSize:
    """The size called `name` ('s32', 'b32', 'l32', 'h32'); ValueError naming the allowed ones."""
    try:
        return SIZES[name]
    except KeyError:
        raise ValueError(f"unknown SMPLer-X size '{name}' (allowed: {', '.join(SIZES)})") from None


# Image shapes, pixels (height, width)
INPUT_IMG_SHAPE: Tuple[int, int] = (512, 384)  # person crop handed to the network
INPUT_BODY_SHAPE: Tuple[int, int] = (256, 192)  # what the ViT sees (nearest resize inside forward)
INPUT_HAND_SHAPE: Tuple[int, int] = (256, 256)  # only its aspect ratio is used (hand boxes are square)
INPUT_FACE_SHAPE: Tuple[int, int] = (192, 192)  # only its aspect ratio is used (face box is square)

# Heat-map grids (depth, height, width)
OUTPUT_HM_SHAPE: Tuple[int, int, int] = (16, 16, 12)
OUTPUT_HAND_HM_SHAPE: Tuple[int, int, int] = (16, 16, 16)
HAND_ROI_UPSCALE = 4  # hand RoI features are cut from the image features upsampled x4

# ViT
PATCH_SIZE = 16
PATCH_PADDING = 2  # what turns 256 x 192 into the 16 x 12 patch grid
LAYERNORM_EPS = 1e-6
NUM_PATCHES = 16 * 12

# Task tokens: [0] shape, [1] camera, [2] expression, [3] jaw, [4:6] hands (unused by SMPLer-X), [6:31] body
NUM_TASK_TOKENS = 31
TOKEN_SHAPE, TOKEN_CAMERA, TOKEN_EXPRESSION, TOKEN_JAW = 0, 1, 2, 3
TOKEN_HANDS = slice(4, 6)
TOKEN_BODY = slice(6, 31)

# Joint counts
NUM_BODY_POS_JOINTS = 25  # joints located by the body position net (pelvis ... nose)
NUM_HAND_POS_JOINTS = 20  # per hand (thumb_1 ... pinky_4)
NUM_BODY_ROT_JOINTS = 21  # body_pose joints, root excluded
NUM_HAND_ROT_JOINTS = 15
NUM_BETAS = 10
NUM_EXPRESSION = 10
JOINT_FEAT_DIM = 512  # per-joint feature width in the body and hand regressors
BOX_FEAT_DIM = 256

# Box net: hand boxes are square and extended 2x, the face box square and extended 1.5x
HAND_BOX_EXTENSION = 2.0
FACE_BOX_EXTENSION = 1.5
BOX_NET_DOWNSAMPLE = 8  # box-net heat map (128 x 96) -> output_hm grid (16 x 12)

# Person crop: SMPLer-X's process_bbox makes the detector box 384:512 and extends it 1.25x
PERSON_BOX_EXTENSION = 1.25

# Virtual crop camera (pixels of the 192 x 256 body input) and the depth scale of the camera head
FOCAL: Tuple[float, float] = (5000.0, 5000.0)
PRINCPT: Tuple[float, float] = (96.0, 128.0)
CAMERA_3D_SIZE = 2.5  # metres
CAMERA_DEPTH_SCALE = math.sqrt(FOCAL[0] * FOCAL[1] * CAMERA_3D_SIZE**2 / (INPUT_BODY_SHAPE[0] * INPUT_BODY_SHAPE[1]))
