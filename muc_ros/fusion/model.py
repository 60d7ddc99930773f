"""The fusion model (JRN + SRN) and its checkpoint files.

A checkpoint is a torch file holding a dict:
    format "muc_ros.fusion/1", muc_ros_version, model_config (ModelConfig as a dict), state_dict,
    train_config (the training YAML as a dict), stage ("jrn" | "srn" | "done"), epoch, metrics,
    and, in resumable checkpoints, optimizer and rng state.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from typing import Any, Dict, Optional, Tuple

import torch
from torch import nn

from muc_ros import __version__
from muc_ros.fusion.jrn import JointReweighting
from muc_ros.fusion.srn import SurfaceReweighting

CHECKPOINT_FORMAT = "muc_ros.fusion/1"
DEFAULT_CHECKPOINT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "fusion_default.pt")
# Encoders whose token space needs a checkpoint of its own (ViewEstimate.encoder_name -> shipped file).
ENCODER_CHECKPOINTS = {
    "landmarks": os.path.join(os.path.dirname(DEFAULT_CHECKPOINT), "fusion_landmarks.pt"),
}


def default_checkpoint(encoder_name: str = "") -> str:
    """The shipped checkpoint for an encoder backend (by name); fusion_default.pt for the others."""
    return ENCODER_CHECKPOINTS.get(encoder_name, DEFAULT_CHECKPOINT)


class CheckpointError(ValueError):
    """A checkpoint that cannot be used here (wrong file, wrong format, token sizes of another encoder)."""


@dataclass
class ModelConfig:
    """Sizes of the fusion networks. Token shapes must match the encoder that feeds them."""

    task_tokens: Tuple[int, int] = (31, 32)
    hand_tokens: Tuple[int, int] = (2, 32)
    jrn_hidden: int = 128
    jrn_embed: int = 16
    srn_map_size: int = 32
    srn_channels: Tuple[int, int, int] = (16, 32, 64)
    srn_hidden: int = 512
    num_betas: int = 10
    num_expression: int = 10
    consensus: bool = True  # JRN reads the views' agreement (fusion/consensus.py); False in older checkpoints
    robust_iterations: int = 3  # JRN's reweighting steps around the fused rotation; 0 in older checkpoints

    @classmethod
    def from_dict(cls, values: Dict[str, Any]) -> "ModelConfig":
        known = set(cls.__dataclass_fields__)
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"model config: unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
        out = cls(**values)
        out.task_tokens = tuple(int(x) for x in out.task_tokens)
        out.hand_tokens = tuple(int(x) for x in out.hand_tokens)
        out.srn_channels = tuple(int(x) for x in out.srn_channels)
        return out


class MucFusion(nn.Module):
    """JRN (pose) and SRN (betas, expression) in one module."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.jrn = JointReweighting(config.task_tokens, config.hand_tokens, config.jrn_hidden, config.jrn_embed,
                                    config.consensus, config.robust_iterations)
        self.srn = SurfaceReweighting(config.task_tokens, config.srn_map_size, config.num_betas, config.num_expression,
                                      config.srn_channels, config.srn_hidden)

    @property
    def token_shapes(self) -> Dict[str, Tuple[int, int]]:
        return {"task_tokens": tuple(self.config.task_tokens), "hand_tokens": tuple(self.config.hand_tokens)}


def save_checkpoint(path: str, model: MucFusion, train_config: Dict[str, Any], stage: str, epoch: int,
                    metrics: Optional[Dict[str, float]] = None, resume_state: Optional[Dict[str, Any]] = None) -> None:
    """Write a checkpoint atomically (temporary name, then rename)."""
    blob = {
        "format": CHECKPOINT_FORMAT,
        "muc_ros_version": __version__,
        "model_config": asdict(model.config),
        "state_dict": model.state_dict(),
        "train_config": train_config,
        "stage": stage,
        "epoch": int(epoch),
        "metrics": dict(metrics or {}),
    }
    if resume_state:
        blob.update(resume_state)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp"
    torch.save(blob, tmp)
    os.replace(tmp, path)


def read_checkpoint(path: Optional[str] = None) -> Dict[str, Any]:
    """The checkpoint dict at `path` (None: the shipped default), checked for format."""
    path = path or DEFAULT_CHECKPOINT
    if not os.path.isfile(path):
        raise CheckpointError(f"fusion checkpoint not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many types for corrupt files
        raise CheckpointError(f"{path}: cannot read as a torch checkpoint ({exc})") from exc
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{path}: not a muc_ros fusion checkpoint (format {got!r}, expected {CHECKPOINT_FORMAT!r})")
    return blob


def load_model(path: Optional[str] = None, expected_token_shapes: Optional[Dict[str, tuple]] = None,
               encoder_name: str = "the encoder") -> Tuple[MucFusion, Dict[str, Any]]:
    """(model in eval mode, checkpoint dict). Refuses token shapes that differ from the encoder's."""
    blob = read_checkpoint(path)
    # checkpoints written before the consensus cues and the reweighting existed have no such keys
    config = ModelConfig.from_dict({"consensus": False, "robust_iterations": 0, **blob["model_config"]})
    model = MucFusion(config)
    if expected_token_shapes is not None:
        check_token_shapes(model.token_shapes, expected_token_shapes, path or DEFAULT_CHECKPOINT, encoder_name)
    model.load_state_dict(blob["state_dict"])
    model.eval()
    return model, blob


def check_token_shapes(model_shapes: Dict[str, tuple], encoder_shapes: Dict[str, tuple], checkpoint: str,
                       encoder_name: str) -> None:
    """Raise CheckpointError naming both token sizes when they differ."""
    want = {k: tuple(int(x) for x in encoder_shapes[k]) for k in ("task_tokens", "hand_tokens")}
    have = {k: tuple(int(x) for x in model_shapes[k]) for k in ("task_tokens", "hand_tokens")}
    if want != have:
        raise CheckpointError(
            f"fusion checkpoint {checkpoint} was trained on task_tokens {have['task_tokens']} and hand_tokens "
            f"{have['hand_tokens']}, but {encoder_name} produces task_tokens {want['task_tokens']} and hand_tokens "
            f"{want['hand_tokens']}: train a checkpoint for this encoder (muc-ros train) or use the matching encoder"
        )
