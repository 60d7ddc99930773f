"""Training configuration (`muc-ros train --config muc_ros/config/<file>.yaml`), validated on load.

Unknown keys are errors (a typo must not silently train the wrong thing). Defaults follow the
paper where it says something (Adam, lr 3e-5); see muc_ros/config/train_default.yaml for the shipped CPU
configuration and why it uses a larger learning rate.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, Optional

import yaml

from muc_ros.fusion.model import ModelConfig
from muc_ros.sim.noise import NoiseModel


@dataclass
class DataConfig:
    """Where the samples come from. source "simulator": generated and cached; "bags": recorded
    bags with ViewEstimate topics and a `ground_truth` topic (train_bags / val_bags)."""

    source: str = "simulator"
    train_samples: int = 16000
    val_samples: int = 1000
    num_cameras: int = 6
    seed: int = 1
    cache: Optional[str] = None
    train_bags: List[str] = field(default_factory=list)
    val_bags: List[str] = field(default_factory=list)
    noise: Dict[str, float] = field(default_factory=dict)
    view_model: str = "simulated"  # simulator views: "simulated" (sim/views.py) | "landmarks" (sim/landmark_views.py)
    # landmarks only: add sequences rendered and run through the real landmark encoder (sim/rendered_views.py)
    rendered_sequences: int = 0
    rendered_val_sequences: int = 0
    rendered_seconds: float = 4.0
    rendered_fps: float = 10.0
    rendered_max_side: int = 480


VIEW_MODELS = ("simulated", "landmarks")


@dataclass
class StageConfig:
    """One training stage: Adam with these settings and loss weights."""

    epochs: int = 20
    batch_size: int = 64
    lr: float = 3e-5
    weight_decay: float = 0.0
    samples: Optional[int] = None  # SRN: number of training samples to precompute maps for (None: all)
    loss_weights: Dict[str, float] = field(default_factory=dict)


@dataclass
class TrainConfig:
    seed: int = 0
    output: str = "runs/fusion"
    threads: int = 1
    body_model_path: Optional[str] = None
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    jrn: StageConfig = field(default_factory=lambda: StageConfig(loss_weights={"smplx": 1.0, "joint2d": 1.0, "jrn": 0.1}))
    srn: StageConfig = field(default_factory=lambda: StageConfig(loss_weights={"smplx": 1.0, "surface": 1.0}))

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)


_LOSSES = {"jrn": {"smplx", "joint2d", "jrn"}, "srn": {"smplx", "surface"}}


def _build(cls, values: Any, where: str):
    if values is None:
        return cls()
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(values).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(values) - set(known)
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)} (allowed: {sorted(known)})")
    return cls(**values)


def parse_train_config(values: Dict[str, Any], where: str = "train config") -> TrainConfig:
    """TrainConfig from a dict (the YAML's content), validated."""
    values = dict(values or {})
    sections = {
        "data": _build(DataConfig, values.pop("data", None), f"{where}: data"),
        "model": ModelConfig.from_dict(values.pop("model", None) or {}),
    }
    defaults = TrainConfig()
    for stage in ("jrn", "srn"):
        raw = dict(values.pop(stage, None) or {})
        base = getattr(defaults, stage)
        weights = {**base.loss_weights, **(raw.pop("loss_weights", None) or {})}
        bad = set(weights) - _LOSSES[stage]
        if bad:
            raise ValueError(f"{where}: {stage}.loss_weights: unknown losses {sorted(bad)} (allowed: {sorted(_LOSSES[stage])})")
        sections[stage] = _build(StageConfig, {**raw, "loss_weights": weights}, f"{where}: {stage}")
    config = _build(TrainConfig, {**values, **sections}, where)
    if config.data.source not in ("simulator", "bags"):
        raise ValueError(f"{where}: data.source must be 'simulator' or 'bags', got {config.data.source!r}")
    if config.data.source == "bags" and not config.data.train_bags:
        raise ValueError(f"{where}: data.source is 'bags' but data.train_bags is empty")
    if config.data.view_model not in VIEW_MODELS:
        raise ValueError(f"{where}: data.view_model must be one of {', '.join(VIEW_MODELS)}, got {config.data.view_model!r}")
    d = config.data
    if min(d.rendered_sequences, d.rendered_val_sequences) < 0 or d.rendered_seconds <= 0 or d.rendered_fps <= 0 \
            or d.rendered_max_side < 64:
        raise ValueError(f"{where}: data.rendered_*: need sequences >= 0, seconds > 0, fps > 0, max_side >= 64; got "
                         f"{d.rendered_sequences}, {d.rendered_val_sequences}, {d.rendered_seconds}, {d.rendered_fps}, "
                         f"{d.rendered_max_side}")
    if (d.rendered_sequences or d.rendered_val_sequences) and d.view_model != "landmarks":
        raise ValueError(f"{where}: data.rendered_sequences needs data.view_model 'landmarks' (the images go through "
                         f"the landmark encoder), got {d.view_model!r}")
    if config.data.view_model == "landmarks":
        from muc_ros.sim.landmark_views import LandmarkNoise

        LandmarkNoise.from_dict(config.data.noise)  # validates the keys
    else:
        NoiseModel.from_dict(config.data.noise)  # validates the keys
    for stage in ("jrn", "srn"):
        s = getattr(config, stage)
        if s.epochs < 0 or s.batch_size < 1 or s.lr <= 0:
            raise ValueError(f"{where}: {stage}: need epochs >= 0, batch_size >= 1, lr > 0; got {s.epochs}, {s.batch_size}, {s.lr}")
    if config.threads < 1:
        raise ValueError(f"{where}: threads must be >= 1, got {config.threads}")
    return config


def load_train_config(path: str) -> TrainConfig:
    """Read and validate a training YAML file."""
    try:
        with open(path, encoding="utf-8") as f:
            values = yaml.safe_load(f)
    except OSError as exc:
        raise ValueError(f"cannot read training config {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ValueError(f"training config {path} is not valid YAML: {exc}") from exc
    return parse_train_config(values or {}, where=path)
