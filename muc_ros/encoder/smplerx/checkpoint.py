"""Load official SMPLer-X checkpoints (smpler_x_{s32,b32,l32,h32}.pth.tar) into SmplerX.

The files hold {'network': state_dict, ...}; keys carry the 'module.' prefix of the DataParallel
wrapper they were saved from. Two namings exist: the current encoder / body_regressor /
hand_regressor and the legacy backbone / body_rotation_net / hand_rotation_net. The SMPL-X layer's
buffers (smplx_layer.*) are rebuilt from the SMPL-X model file and are ignored when present.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional

import torch

from muc_ros.encoder.smplerx import config as C
from muc_ros.encoder.smplerx.model import SmplerX, build_model

LEGACY_PREFIXES = {"backbone.": "encoder.", "body_rotation_net.": "body_regressor.", "hand_rotation_net.": "hand_regressor."}
IGNORED_PREFIX = "smplx_layer."


class CheckpointError(ValueError):
    """A file that is not a loadable SMPLer-X checkpoint of the expected size (message says why)."""


@dataclass
class LoadReport:
    """What loading a checkpoint did: its size, naming, and keys that did not match."""

    path: str
    size: str
    naming: str  # "current" or "legacy"
    fingerprint: str
    missing: List[str] = field(default_factory=list)
    unexpected: List[str] = field(default_factory=list)
    ignored: List[str] = field(default_factory=list)  # smplx_layer.* buffers, expected absent

    def summary(self) -> str:
        parts = [f"SMPLer-X {self.size} from {self.path} ({self.naming} key naming, fingerprint {self.fingerprint})"]
        if self.missing:
            parts.append(f"{len(self.missing)} missing keys (e.g. {', '.join(self.missing[:3])})")
        if self.unexpected:
            parts.append(f"{len(self.unexpected)} unexpected keys (e.g. {', '.join(self.unexpected[:3])})")
        if self.ignored:
            parts.append(f"{len(self.ignored)} smplx_layer buffers ignored")
        return "; ".join(parts)


def file_fingerprint(path: str, chunk: int = 1 << 20) -> str:
    """Short sha256 over the file size and its first, middle and last MiB (fast for 2.6 GB files)."""
    size = os.path.getsize(path)
    h = hashlib.sha256(str(size).encode())
    with open(path, "rb") as f:
        for offset in sorted({0, max(0, size // 2 - chunk // 2), max(0, size - chunk)}):
            f.seek(offset)
            h.update(f.read(chunk))
    return h.hexdigest()[:12]


def normalise_keys(state: Mapping[str, torch.Tensor]) -> tuple:
    """Strip 'module.', map legacy names to current ones, set smplx_layer.* aside.

    Returns (state_dict with current names, naming 'current' | 'legacy', ignored keys).
    """
    out: Dict[str, torch.Tensor] = {}
    ignored: List[str] = []
    naming = "current"
    for key, value in state.items():
        name = key[len("module."):] if key.startswith("module.") else key
        if name.startswith(IGNORED_PREFIX):
            ignored.append(name)
            continue
        for old, new in LEGACY_PREFIXES.items():
            if name.startswith(old):
                name = new + name[len(old):]
                naming = "legacy"
                break
        out[name] = value
    return out, naming, ignored


def detect_size(state: Mapping[str, torch.Tensor], path: str) -> str:
    """The SMPLer-X size of a normalised state dict; CheckpointError if it is another model."""
    tokens = state.get("encoder.task_tokens")
    pos = state.get("encoder.pos_embed")
    if tokens is None or pos is None:
        sample = ", ".join(list(state)[:4]) or "no keys"
        raise CheckpointError(
            f"{path} is not a SMPLer-X checkpoint: no 'encoder.task_tokens' / 'encoder.pos_embed' "
            f"(first keys: {sample}); expected an official smpler_x_{{s32,b32,l32,h32}}.pth.tar"
        )
    if tokens.ndim != 3 or tokens.shape[1] != C.NUM_TASK_TOKENS:
        raise CheckpointError(
            f"{path} has {tokens.shape[1] if tokens.ndim == 3 else tokens.shape} task tokens, SMPLer-X has "
            f"{C.NUM_TASK_TOKENS}: this is another model (SMPLest-X uses 80 task tokens), not SMPLer-X"
        )
    if pos.ndim != 3 or pos.shape[1] != C.NUM_PATCHES + 1:
        raise CheckpointError(
            f"{path} has a positional embedding of shape {tuple(pos.shape)}, SMPLer-X expects "
            f"(1, {C.NUM_PATCHES + 1}, D): another input size or another model"
        )
    width = int(tokens.shape[2])
    depth = len({k.split(".")[2] for k in state if k.startswith("encoder.blocks.")})
    for size in C.SIZES.values():
        if size.embed_dim == width and size.depth == depth:
            return size.name
    known = ", ".join(f"{s.name} ({s.embed_dim} wide, {s.depth} blocks)" for s in C.SIZES.values())
    raise CheckpointError(f"{path} has a ViT {width} wide with {depth} blocks, which is no SMPLer-X size (known: {known})")


def read_state_dict(path: str) -> Mapping[str, torch.Tensor]:
    """The raw network state dict of a .pth.tar file (its 'network' entry, or the file itself), read
    with weights_only: a file that would need to run code to load is refused."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"SMPLer-X checkpoint not found: {path}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{path} holds Python objects beyond tensors and cannot be read safely ({str(exc).splitlines()[0]}); "
            "if you trust its source, re-save its tensors in a Python of your own: torch.save("
            "torch.load(f, weights_only=False)['network'], 'network.pth')"
        ) from None
    except (RuntimeError, EOFError, OSError) as exc:
        raise CheckpointError(f"{path} is not a readable torch checkpoint (truncated or corrupt?): {exc}") from None
    if isinstance(obj, Mapping) and "network" in obj:
        obj = obj["network"]
    if not isinstance(obj, Mapping) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise CheckpointError(f"{path} holds no state dict under 'network' (got {type(obj).__name__})")
    return obj


def load_checkpoint(
    path: str,
    size: Optional[str] = None,
    strict: bool = True,
    device: "torch.device | str" = "cpu",
) -> tuple:
    """Build the SmplerX that `path` holds and load its weights. Returns (model in eval mode, LoadReport).

    size: the expected size; None takes the checkpoint's own. A different size raises CheckpointError
    naming both. strict: missing or unexpected keys raise CheckpointError listing them; with
    strict=False they are only reported.
    """
    raw = read_state_dict(path)
    state, naming, ignored = normalise_keys(raw)
    found = detect_size(state, path)
    if size is not None and C.get_size(size).name != found:
        raise CheckpointError(f"{path} is SMPLer-X {found}, but size {size} was asked for")
    model = build_model(found, "meta")
    expected = model.state_dict()
    shape_errors = [
        f"{k}: file {tuple(state[k].shape)}, model {tuple(v.shape)}"
        for k, v in expected.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    if shape_errors:
        raise CheckpointError(f"{path}: {len(shape_errors)} tensors have the wrong shape for {found}: " + "; ".join(shape_errors[:5]))
    report = LoadReport(
        path=path,
        size=found,
        naming=naming,
        fingerprint=file_fingerprint(path),
        missing=sorted(set(expected) - set(state)),
        unexpected=sorted(set(state) - set(expected)),
        ignored=ignored,
    )
    if strict and (report.missing or report.unexpected):
        raise CheckpointError(f"{path} does not match SMPLer-X {found} (strict): {report.summary()}; "
                              "load with strict=False (smplerx-check --non-strict) to go on without them")
    weights = {k: v.to(expected[k].dtype) for k, v in state.items() if k in expected}
    if report.missing:  # non-strict: absent tensors keep their fresh initialisation
        model = build_model(found, "cpu")
        model.load_state_dict(weights, strict=False)
    else:
        model.load_state_dict(weights, strict=True, assign=True)
    return model.to(device).eval(), report


def save_checkpoint(model: SmplerX, path: str, legacy_names: bool = False) -> None:
    """Write `model` in the official layout: {'network': {'module.<key>': tensor}, 'epoch': 0}."""
    state = {}
    for key, value in model.state_dict().items():
        if legacy_names:
            for old, new in LEGACY_PREFIXES.items():
                if key.startswith(new):
                    key = old + key[len(new):]
                    break
        state["module." + key] = value.detach().cpu()
    torch.save({"network": state, "epoch": 0}, path)
