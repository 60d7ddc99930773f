"""SMPL-X body layer, model-file loading, the embedded default body model, UV maps, a rasteriser.

    from muc_ros.body import load_body_model
    model = load_body_model()                 # embedded procedural model (no licensed file needed)
    model = load_body_model("models/smplx")   # folder with SMPLX_NEUTRAL.npz (user-supplied)
    out = model(body_pose=pose)               # out.vertices (B,V,3), out.joints (B,127,3), ...

Modules: model (BodyModel, load_body_model), model_file (reading and validating .npz files),
lbs (the skinning maths), skeleton (joint names, tree, regions), embedded (the procedural model),
uv (UVNormalMapper), render (render_mesh: shaded meshes into images), figure and cli
(`muc-ros body check | export | figure`).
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
