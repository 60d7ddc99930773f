"""The fusion model (JRN + SRN) and its checkpoint files: save_checkpoint writes them, read_checkpoint
and load_model read them, nothing else touches the format.

A checkpoint is a torch file that torch.load(weights_only=True) reads: tensors and plain Python
values only (dict, list, str, int, float, bool, None), so loading one can never run code (a
pickle of anything else is refused before it is unpickled). Format "muc_ros.fusion/2", a dict:
    format           "muc_ros.fusion/2"
    muc_ros_version  str, the version that wrote it
    model_config     ModelConfig as plain values: {field: int or list of int}
    state_dict       {parameter name: tensor} of MucFusion
    train_config     the training configuration as plain values (train.config.TrainConfig.to_dict())
    stage            "jrn" | "srn" | "done"
    epoch            int
    metrics          {name: float}
    and whatever else save_checkpoint is given (plain values or tensors: training history, and in
    resumable checkpoints the optimizer state and the rng state tensor).
Format "muc_ros.fusion/1" files (tuples in model_config) are read as well.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import asdict, dataclass, fields
from typing import Any, Dict, Optional, Tuple

import torch
from torch import nn

from muc_ros import __version__
from muc_ros.fusion.jrn import JointReweighting
from muc_ros.fusion.precision import resolve_precision
from muc_ros.fusion.srn import SurfaceReweighting

CHECKPOINT_FORMAT = "muc_ros.fusion/2"
READABLE_FORMATS = ("muc_ros.fusion/1", CHECKPOINT_FORMAT)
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

    _MAY_BE_ZERO = ("robust_iterations",)

    @classmethod
    def from_dict(cls, values: Any) -> "ModelConfig":
        """From a checkpoint's model_config; CheckpointError saying which field is wrong."""
        if not isinstance(values, dict):
            raise CheckpointError(f"model_config is a {type(values).__name__}, expected a mapping of ModelConfig fields")
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(map(str, values)) - set(known))
        if unknown:
            raise CheckpointError(f"model_config: unknown keys {unknown} (allowed: {sorted(known)})")
        out = {}
        for name, value in values.items():
            default = known[name].default
            if isinstance(default, bool):
                if type(value) is not bool:
                    raise CheckpointError(f"model_config['{name}']: got {value!r}, expected true or false")
                out[name] = value
                continue
            size = len(default) if isinstance(default, tuple) else 0
            least = 0 if name in cls._MAY_BE_ZERO else 1
            items = list(value) if size and isinstance(value, (list, tuple)) else [value]
            if (size and len(items) != size) or not all(type(v) is int and v >= least for v in items):
                kind = "non-negative" if least == 0 else "positive"
                wanted = f"{size} {kind} integers" if size else f"a {kind} integer"
                raise CheckpointError(f"model_config['{name}']: got {value!r}, expected {wanted}")
            out[name] = tuple(items) if size else items[0]
        return cls(**out)

    def to_dict(self) -> Dict[str, Any]:
        """Plain values (lists, not tuples), as stored in a checkpoint."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


class MucFusion(nn.Module):
    """JRN (pose) and SRN (betas, expression) in one module."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.jrn = JointReweighting(config.task_tokens, config.hand_tokens, config.jrn_hidden, config.jrn_embed,
                                    config.consensus, config.robust_iterations)
        self.srn = SurfaceReweighting(config.task_tokens, config.srn_map_size, config.num_betas, config.num_expression,
                                      config.srn_channels, config.srn_hidden)

    def set_precision(self, precision: str) -> str:
        """Run the networks' products in 'float32' or 'bfloat16' ('auto': bfloat16 where the CPU has native
        bf16; see fusion.precision). Returns the precision chosen."""
        chosen = resolve_precision(precision)
        self.jrn.precision = self.srn.precision = chosen
        return chosen

    @property
    def token_shapes(self) -> Dict[str, Tuple[int, int]]:
        return {"task_tokens": tuple(self.config.task_tokens), "hand_tokens": tuple(self.config.hand_tokens)}


def save_checkpoint(path: str, model: MucFusion, train_config: Dict[str, Any], stage: str, epoch: int,
                    metrics: Optional[Dict[str, float]] = None, resume_state: Optional[Dict[str, Any]] = None) -> None:
    """Write a checkpoint (format in the module docstring) atomically: temporary name, then rename.
    Raises TypeError, before writing anything, for a value that is neither plain nor a tensor."""
    blob = {
        "format": CHECKPOINT_FORMAT,
        "muc_ros_version": __version__,
        "model_config": model.config.to_dict(),
        "state_dict": dict(model.state_dict()),
        "train_config": train_config,
        "stage": stage,
        "epoch": int(epoch),
        "metrics": {k: float(v) for k, v in (metrics or {}).items()},
        **(resume_state or {}),
    }
    write_checkpoint(path, blob)


def write_checkpoint(path: str, blob: Dict[str, Any]) -> None:
    """The low level of save_checkpoint: `blob` (plain values and tensors only) to `path`, atomically."""
    _check_plain(blob, "checkpoint")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp"
    torch.save(blob, tmp)
    os.replace(tmp, path)


def _check_plain(value: Any, where: str) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: key {k!r} is a {type(k).__name__}, expected str or int")
            _check_plain(v, f"{where}[{k!r}]")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
    elif not (value is None or isinstance(value, (str, bool, int, float, torch.Tensor))):
        raise TypeError(f"{where}: a {type(value).__name__}; a checkpoint holds plain values and tensors only")


def read_checkpoint(path: Optional[str] = None) -> Dict[str, Any]:
    """The checkpoint dict at `path` (None: the shipped default), read without running any code
    (weights_only) and checked for format; CheckpointError naming the file and the reason."""
    path = path or DEFAULT_CHECKPOINT
    if not os.path.isfile(path):
        raise CheckpointError(f"fusion checkpoint {path}: not found" + (" (a directory)" if os.path.isdir(path) else ""))
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        detail = _unpickler_reason(str(exc))
        if "Unsupported global" in detail:
            raise CheckpointError(f"fusion checkpoint {path}: refused, it holds Python objects beyond tensors and "
                                  f"plain values, which could run code ({detail})") from None
        raise CheckpointError(f"fusion checkpoint {path}: cannot be read as a torch file ({detail})") from None
    except Exception as exc:  # noqa: BLE001 -- torch raises many types for truncated or foreign files
        raise CheckpointError(f"fusion checkpoint {path}: cannot be read as a torch file "
                              f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(blob, dict) or blob.get("format") not in READABLE_FORMATS:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"fusion checkpoint {path}: not a muc_ros fusion checkpoint (format {got!r}, expected "
                              f"{CHECKPOINT_FORMAT!r})")
    missing = [k for k in ("model_config", "state_dict") if k not in blob]
    if missing:
        raise CheckpointError(f"fusion checkpoint {path}: no {' and no '.join(missing)} (a {blob['format']} file "
                              f"holds model_config and state_dict)")
    return blob


def _unpickler_reason(message: str) -> str:
    """The line that says what torch's weights-only unpickler refused (its message wraps it in advice)."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    for i, line in enumerate(lines):
        if line.startswith("WeightsUnpickler error:"):
            rest = line[len("WeightsUnpickler error:"):].strip()
            return rest or (lines[i + 1] if i + 1 < len(lines) else line)
    return lines[0] if lines else "unreadable"


def load_model(path: Optional[str] = None, expected_token_shapes: Optional[Dict[str, tuple]] = None,
               encoder_name: str = "the encoder") -> Tuple[MucFusion, Dict[str, Any]]:
    """(model in eval mode, checkpoint dict). CheckpointError naming the file for anything that does not
    fit: the format, the config, the weights (missing, unexpected or misshapen tensors), or token
    shapes other than the encoder's (expected_token_shapes, when given)."""
    path = path or DEFAULT_CHECKPOINT
    blob = read_checkpoint(path)
    # checkpoints written before the consensus cues and the reweighting existed have no such keys
    values = blob["model_config"]
    if isinstance(values, dict):
        values = {"consensus": False, "robust_iterations": 0, **values}
    try:
        config = ModelConfig.from_dict(values)
        model = MucFusion(config)
    except (CheckpointError, ValueError) as exc:  # MucFusion refuses sizes its networks cannot take
        raise CheckpointError(f"fusion checkpoint {path}: {exc}") from None
    if expected_token_shapes is not None:
        check_token_shapes(model.token_shapes, expected_token_shapes, path, encoder_name)
    state = blob["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"fusion checkpoint {path}: state_dict is not a mapping of names to tensors")
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:  # missing / unexpected keys, size mismatches: torch lists them
        detail = " ".join(str(exc).split())
        raise CheckpointError(f"fusion checkpoint {path}: its weights do not fit its model_config: "
                              f"{detail[:600]}") from None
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
