"""Every checkpoint key and shape of SMPLer-X s32/b32/l32/h32 against shared/specs/ (built on 'meta')."""

from __future__ import annotations

import pytest
import torch

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.model import build_model
from smplerx_spec import manifest


@pytest.mark.parametrize("size", sorted(C.SIZES))
def test_state_dict_matches_manifest_key_by_key(size):
    spec = manifest(size)
    model = build_model(size, "meta")
    got = [(k, list(v.shape), str(v.dtype).replace("torch.", "")) for k, v in model.state_dict().items()]
    expected = [tuple(row) for row in spec["state_dict"]]
    missing = sorted({r[0] for r in expected} - {r[0] for r in got})
    extra = sorted({r[0] for r in got} - {r[0] for r in expected})
    assert not missing and not extra, f"{size}: missing {missing[:5]}, unexpected {extra[:5]}"
    assert [tuple(r) for r in got] == expected  # same order, shapes and dtypes
    assert len(got) == spec["state_dict_count"]
    assert sum(p.numel() for p in model.parameters()) == spec["params_total"] == C.SIZES[size].num_params
    assert all(p.device.type == "meta" for p in model.parameters())  # nothing allocated


@pytest.mark.parametrize("size", sorted(C.SIZES))
def test_size_table_and_constants_match_manifest(size):
    spec = manifest(size)
    vit = spec["vit"]
    s = C.SIZES[size]
    assert (s.embed_dim, s.depth, s.num_heads, s.head_dim, s.mlp_hidden) == (
        vit["embed_dim"], vit["depth"], vit["num_heads"], vit["head_dim"], vit["mlp_hidden"])
    assert s.embed_dim == spec["feat_dim"]
    assert vit["patch_embed_conv"]["padding"] == [C.PATCH_PADDING] * 2
    assert vit["patch_embed_conv"]["kernel"] == [C.PATCH_SIZE] * 2
    assert vit["layernorm_eps"] == C.LAYERNORM_EPS and vit["num_patches"] == C.NUM_PATCHES
    assert spec["task_tokens"]["count"] == C.NUM_TASK_TOKENS
    assert list(C.INPUT_IMG_SHAPE) == spec["input_img_shape"]
    assert list(C.INPUT_BODY_SHAPE) == spec["input_body_shape"]
    assert list(C.OUTPUT_HM_SHAPE) == spec["output_hm_shape"]
    assert list(C.OUTPUT_HAND_HM_SHAPE) == spec["output_hand_hm_shape"]
    assert list(C.FOCAL) == spec["focal"] and list(C.PRINCPT) == spec["princpt"]
    assert C.CAMERA_3D_SIZE == spec["camera_3d_size"] and C.HAND_ROI_UPSCALE == spec["upscale"]


def test_no_smplx_layer_keys_and_legacy_aliases_documented():
    spec = manifest("s32")
    keys = build_model("s32", "meta").state_dict().keys()
    assert not [k for k in keys if "smplx_layer" in k]
    assert all(name.startswith("smplx_layer.") for name, _, _ in spec["excluded_buffers"])
    from muc_ros.encoder.smplerx.checkpoint import LEGACY_PREFIXES

    assert {v: k for k, v in LEGACY_PREFIXES.items()} == spec["checkpoint_convention"]["legacy_aliases"]


def test_meta_build_is_light():
    # h32 has 662 M parameters (2.6 GB in float32): on 'meta' it must not allocate them
    model = build_model("h32", torch.device("meta"))
    assert next(model.parameters()).is_meta
