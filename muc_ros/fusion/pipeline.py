"""FusionPipeline: a synchronised set of ViewEstimates in, one FusedBody (+ mesh) out.

    pipe = FusionPipeline.create(checkpoint=None, body_model_path=None, mode="jrn+srn", mixing="axis_angle")
    out = pipe.fuse(views, reference_camera_id="cam0", stamp_ns=t)

Modes: "average" (plain mean of the views' pose, betas and expression), "jrn" (JRN pose, mean
betas / expression), "jrn+srn" (JRN pose, SRN betas / expression). Mixing of rotations:
"axis_angle" (the paper's) or "so3" (chordal L2 mean).

Root orientation, translation and eye poses are not fused (the cameras are uncalibrated): they
are the reference view's. If the reference camera is not among the valid views, the first valid
view in camera-id order serves as reference and FusedBody.reference_camera_id / frame_id say so.
Views with NaN / Inf or wrong sizes are dropped and listed in FusionOutput.masked; no valid view
raises InvalidInput (reason "no_valid_view").
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np
import torch

from muc_ros.fusion.body_io import run_body
from muc_ros.fusion.data import fused_pose_of
from muc_ros.fusion.mixing import MIXING_MODES, mix_rotations, mix_vectors
from muc_ros.fusion.model import MucFusion, default_checkpoint, load_model
from muc_ros.fusion.surface import SurfaceMaps
from muc_ros.types import FusedBody, InvalidInput, SmplxParams, ViewEstimate

FUSION_MODES = ("average", "jrn", "jrn+srn")


@dataclass
class FusionOutput:
    """body: FusedBody; vertices (V, 3) float32 m; joints (J, 3) float32 m; faces (F, 3) int64;
    masked: camera_id -> reason for each dropped view."""

    body: FusedBody
    vertices: np.ndarray
    joints: np.ndarray
    faces: np.ndarray
    masked: Dict[str, str] = field(default_factory=dict)


@dataclass
class BatchFusion:
    """Fused parameters of a batch (tensors): pose (B,52,3) rad, betas (B,NB), expression (B,NE) and
    the weights joint (B,V,52), betas (B,V,NB), expression (B,V,NE)."""

    pose: torch.Tensor
    betas: torch.Tensor
    expression: torch.Tensor
    joint_weights: torch.Tensor
    betas_weights: torch.Tensor
    expression_weights: torch.Tensor


def uniform_weights(mask: torch.Tensor, k: int) -> torch.Tensor:
    """(B, V, k) equal weights over the valid views of mask (B, V)."""
    return (mask.float() / mask.sum(1, keepdim=True).clamp_min(1))[..., None].expand(-1, -1, k)


def fuse_batch(model: Optional[MucFusion], maps: Optional[SurfaceMaps], data: Dict[str, torch.Tensor], mode: str,
               mixing: str) -> BatchFusion:
    """Fuse stacked views (data keys as in fusion.data: task_tokens, hand_tokens, camera, mask, pose,
    betas, expression). The one code path the live pipeline, training checks and evaluation share."""
    if mode not in FUSION_MODES:
        raise ValueError(f"unknown fusion mode '{mode}' (allowed: {', '.join(FUSION_MODES)})")
    mask = data["mask"]
    if mode == "average":
        jw = uniform_weights(mask, 52)
        pose = mix_rotations(data["pose"], jw, mixing)
    else:
        jrn = model.jrn(data["task_tokens"], data["hand_tokens"], data["camera"], data["pose"], mask, mixing)
        jw, pose = jrn.weights, jrn.pose
    if mode == "jrn+srn":
        srn = model.srn(maps.views(pose, data["betas"], data["expression"]), data["task_tokens"], data["camera"],
                        data["betas"], data["expression"], mask)
        bw, ew, betas, expression = srn.betas_weights, srn.expression_weights, srn.betas, srn.expression
    else:
        bw, ew = uniform_weights(mask, data["betas"].shape[-1]), uniform_weights(mask, data["expression"].shape[-1])
        betas, expression = mix_vectors(data["betas"], bw), mix_vectors(data["expression"], ew)
    return BatchFusion(pose, betas, expression, jw, bw, ew)


class FusionPipeline:
    """The fusion used by the fusion node and by offline replay (see the module docstring)."""

    def __init__(self, model: Optional[MucFusion], body_model, mode: str = "jrn+srn", mixing: str = "axis_angle",
                 checkpoint_path: str = ""):
        if mode not in FUSION_MODES:
            raise ValueError(f"unknown fusion mode '{mode}' (allowed: {', '.join(FUSION_MODES)})")
        if mixing not in MIXING_MODES:
            raise ValueError(f"unknown mixing '{mixing}' (allowed: {', '.join(MIXING_MODES)})")
        self.model = model
        self.body_model = body_model
        self.mode = mode
        self.mixing = mixing
        self.checkpoint_path = checkpoint_path
        self.num_betas = model.config.num_betas if model is not None else body_model.num_betas
        self.num_expression = model.config.num_expression if model is not None else body_model.num_expression
        self.maps = SurfaceMaps(body_model, model.config.srn_map_size) if model is not None else None
        self._faces = body_model.faces.cpu().numpy().astype(np.int64)

    @classmethod
    def create(cls, checkpoint: Optional[str] = None, body_model_path: Optional[str] = None, mode: str = "jrn+srn",
               mixing: str = "axis_angle", device: str = "cpu", body_model=None,
               encoder_token_shapes: Optional[Dict[str, tuple]] = None, encoder_name: str = "the encoder") -> "FusionPipeline":
        """Load the checkpoint (None: the one shipped for `encoder_name`, see fusion.model.default_checkpoint)
        and the body model (None: embedded default).

        encoder_token_shapes: the encoder's {'task_tokens': (T, D), 'hand_tokens': (H, Dh)}; a
        checkpoint trained on other sizes is refused (CheckpointError naming both).
        """
        if device != "cpu":
            raise ValueError(f"device: only 'cpu' is supported by the fusion pipeline, got {device!r}")
        if body_model is None:
            from muc_ros.body import load_body_model

            body_model = load_body_model(path=body_model_path)
        checkpoint = checkpoint or default_checkpoint(encoder_name)
        model = None
        if mode != "average":
            model, _ = load_model(checkpoint, encoder_token_shapes, encoder_name)
        return cls(model, body_model, mode, mixing, checkpoint)

    @property
    def expected_token_shapes(self) -> Dict[str, tuple]:
        """{'task_tokens': (T, D), 'hand_tokens': (H, Dh)} the networks need ({} in "average" mode)."""
        return self.model.token_shapes if self.model is not None else {}

    def _check_view(self, view: ViewEstimate) -> ViewEstimate:
        v = view.validated()
        where = f"ViewEstimate from camera '{v.camera_id}': "
        if v.params.betas.size != self.num_betas or v.params.expression.size != self.num_expression:
            raise InvalidInput(f"{where}{v.params.betas.size} betas and {v.params.expression.size} expression "
                               f"coefficients, expected {self.num_betas} and {self.num_expression}", "wrong_length")
        for name, shape in self.expected_token_shapes.items():
            if tuple(getattr(v, name).shape) != tuple(shape):
                raise InvalidInput(f"{where}{name} shape {tuple(getattr(v, name).shape)}, expected {tuple(shape)} "
                                   f"(the fusion checkpoint's)", "token_shape")
        return v

    def fuse(self, views: Sequence[ViewEstimate], reference_camera_id: str, stamp_ns: int) -> FusionOutput:
        """Fuse one synchronised set (any number of views >= 1)."""
        t0 = time.perf_counter()
        masked: Dict[str, str] = {}
        valid: List[ViewEstimate] = []
        for view in views:
            try:
                checked = self._check_view(view)
            except InvalidInput as exc:
                masked[view.camera_id or "?"] = exc.reason
                continue
            if any(v.camera_id == checked.camera_id for v in valid):
                masked[checked.camera_id] = "duplicate_camera"
                continue
            valid.append(checked)
        if not valid:
            detail = ", ".join(f"{k}: {r}" for k, r in masked.items()) or "empty set"
            raise InvalidInput(f"fusion at stamp {stamp_ns}: no valid view ({detail})", "no_valid_view")
        ref = next((v for v in valid if v.camera_id == reference_camera_id), None) or min(valid, key=lambda v: v.camera_id)
        data = self._stack(valid)
        with torch.no_grad():
            fused = fuse_batch(self.model, self.maps, data, self.mode, self.mixing)
            pose = fused.pose[0].numpy()
            params = SmplxParams(
                global_orient=ref.params.global_orient, body_pose=pose[:21].reshape(-1),
                left_hand_pose=pose[21:36].reshape(-1), right_hand_pose=pose[36:51].reshape(-1), jaw_pose=pose[51],
                leye_pose=ref.params.leye_pose, reye_pose=ref.params.reye_pose, betas=fused.betas[0].numpy(),
                expression=fused.expression[0].numpy(), transl=ref.params.transl,
            ).validated("fused body: ")
            out = run_body(self.body_model, [params])
        body = FusedBody(
            stamp_ns=int(stamp_ns), frame_id=ref.frame_id, params=params, reference_camera_id=ref.camera_id,
            camera_ids=[v.camera_id for v in valid], view_stamps_ns=[v.stamp_ns for v in valid],
            joint_weights=fused.joint_weights[0].numpy().astype(np.float32),
            betas_weights=fused.betas_weights[0].numpy().astype(np.float32),
            expression_weights=fused.expression_weights[0].numpy().astype(np.float32),
            fusion_mode=self.mode, latency_ms=(time.perf_counter() - t0) * 1e3,
        )
        return FusionOutput(body=body, vertices=out.vertices[0].float().numpy(), joints=out.joints[0].float().numpy(),
                            faces=self._faces, masked=masked)

    def _stack(self, views: List[ViewEstimate]) -> Dict[str, torch.Tensor]:
        def t(values) -> torch.Tensor:
            return torch.as_tensor(np.stack(values)[None], dtype=torch.float32)

        data = {
            "mask": torch.ones(1, len(views), dtype=torch.bool),
            "pose": t([fused_pose_of(v.params) for v in views]),
            "betas": t([v.params.betas for v in views]),
            "expression": t([v.params.expression for v in views]),
            "camera": t([v.camera_estimate for v in views]),
        }
        if self.model is not None:
            data["task_tokens"] = t([v.task_tokens for v in views])
            data["hand_tokens"] = t([v.hand_tokens for v in views])
        return data
