"""SMPL-X body layer, model-file loading, the embedded default body model, UV normal maps.

    from muc_ros.body import load_body_model
    model = load_body_model()                 # embedded procedural model
    model = load_body_model("models/smplx")   # folder with SMPLX_NEUTRAL.npz (licensed, user-supplied)
    out = model(body_pose=pose)               # out.vertices (B,V,3), out.joints (B,127,3), ...
"""

from muc_ros.body.model import BodyModel, BodyOutput, load_body_model
from muc_ros.body.model_file import ModelFileError
from muc_ros.body.skeleton import (
    JOINT_NAMES, PARENTS, REGION_BODY, REGION_FACE, REGION_LEFT_HAND, REGION_NAMES, REGION_RIGHT_HAND,
)

__all__ = [
    "BodyModel", "BodyOutput", "load_body_model", "ModelFileError", "JOINT_NAMES", "PARENTS",
    "REGION_BODY", "REGION_FACE", "REGION_LEFT_HAND", "REGION_RIGHT_HAND", "REGION_NAMES",
]
