"""A random-weight SMPLer-X s32 forward on 1 x 3 x 512 x 384: the documented outputs and module I/O."""

from __future__ import annotations

import pytest
import torch

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.model import SmplerX, build_model
from smplerx_spec import manifest

# official output name -> SmplerXOutput field
OUTPUT_NAMES = {
    "joint_img": "joint_img",
    "smplx_root_pose": "root_pose",
    "smplx_body_pose": "body_pose",
    "smplx_lhand_pose": "lhand_pose",
    "smplx_rhand_pose": "rhand_pose",
    "smplx_jaw_pose": "jaw_pose",
    "smplx_shape": "betas",
    "smplx_expr": "expression",
    "cam_trans": "cam_trans",
    "lhand_bbox": "lhand_box",
    "rhand_bbox": "rhand_box",
    "face_bbox": "face_box",
}


@pytest.fixture(scope="module")
def spec() -> dict:
    return manifest("s32")


@pytest.fixture(scope="module")
def model() -> SmplerX:
    torch.manual_seed(0)
    return build_model("s32")


def shapes(obj) -> list:
    """Flatten tensors / (Hp, Wp) grids / nested tuples to the manifest's list-of-shapes form."""
    if isinstance(obj, torch.Tensor):
        return [list(obj.shape)]
    if isinstance(obj, tuple) and len(obj) == 2 and all(isinstance(v, int) for v in obj):
        return [list(obj)]
    if isinstance(obj, (tuple, list)):
        return [s for item in obj for s in shapes(item)]
    return []


def test_forward_outputs_have_documented_shapes(model, spec):
    img = torch.rand(1, 3, 512, 384, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        out = model(img)
    documented = spec["forward_test"]["outputs"]
    for official, ours in OUTPUT_NAMES.items():
        assert list(getattr(out, ours).shape) == documented[official], official
    assert tuple(out.task_tokens.shape) == tuple(spec["task_tokens"]["shape"])
    assert tuple(out.hand_tokens.shape) == (1, 2 * C.NUM_HAND_POS_JOINTS, C.JOINT_FEAT_DIM)
    for name, value in out.to_numpy().items():
        assert value.dtype.name == "float32" and (value == value).all(), name
    z = out.cam_trans[0, 2].item()
    assert 0 < z < C.CAMERA_DEPTH_SCALE and C.CAMERA_DEPTH_SCALE == pytest.approx(56.38, abs=0.01)
    for box in (out.lhand_box, out.rhand_box, out.face_box):
        w, h = (box[0, 2] - box[0, 0]).item(), (box[0, 3] - box[0, 1]).item()
        assert w == pytest.approx(h, rel=1e-4)  # hand and face boxes are square in crop pixels


def test_submodule_io_shapes_match_manifest(model, spec):
    io = spec["forward_test"]["submodule_io"]
    seen = {}
    modules = dict(model.named_modules())
    hooks = [
        modules[name].register_forward_hook(lambda m, args, out, name=name: seen.__setitem__(name, (shapes(args), shapes(out))))
        for name in io
    ]
    try:
        with torch.no_grad():
            model(torch.rand(1, 3, 512, 384))
    finally:
        for h in hooks:
            h.remove()
    for name, expected in io.items():
        got_in, got_out = seen[name]
        exp_out = expected["outputs"] if isinstance(expected["outputs"][0], list) else [expected["outputs"]]
        assert got_in == expected["inputs"], f"{name} inputs"
        # hand_regressor also returns the joint features it read (our hand tokens): compare the prefix
        assert got_out[: len(exp_out)] == exp_out, f"{name} outputs"


def test_batch_rows_are_independent(model):
    g = torch.Generator().manual_seed(2)
    imgs = torch.rand(2, 3, 512, 384, generator=g)
    with torch.no_grad():
        batched = model(imgs)
        single = model(imgs[1:2])
    for name in ("body_pose", "rhand_pose", "lhand_pose", "cam_trans", "face_box", "hand_tokens"):
        assert torch.allclose(getattr(batched, name)[1:2], getattr(single, name), atol=1e-4), name


def test_left_hand_crop_is_mirrored_to_look_like_a_right_hand(model):
    # with the same box for both hands the left crop must be the right crop mirrored left-right
    img = torch.rand(1, 3, 512, 384, generator=torch.Generator().manual_seed(3))
    box = torch.tensor([[40.0, 60.0, 100.0, 120.0]])
    with torch.no_grad():
        feat, _ = model.encoder(torch.nn.functional.interpolate(img, C.INPUT_BODY_SHAPE))
        hand = model.hand_roi_net(feat, box, box)
    assert hand.shape == (2, 384, 16, 16)
    assert torch.allclose(hand[0], torch.flip(hand[1], dims=[2]), atol=1e-5)
    assert not torch.allclose(hand[0], hand[1], atol=1e-3)


def test_forward_rejects_wrong_input_shape(model):
    with pytest.raises(ValueError, match=r"expected \(B, 3, 512, 384\)"):
        model(torch.rand(1, 3, 256, 192))
