"""SMPLer-X (Cai et al., NeurIPS 2023) in plain torch, loading the official checkpoints.

    from muc_ros.encoder.smplerx import load_checkpoint
    model, report = load_checkpoint("smpler_x_b32.pth.tar")   # size read from the file
    out = model(crops)   # (B, 3, 512, 384) RGB in [0, 1] -> SmplerXOutput

The ROS-facing backend (person boxes, crops, ViewEstimate) is muc_ros.encoder.smplerx_backend.
"""

from muc_ros.encoder.smplerx.checkpoint import CheckpointError, LoadReport, load_checkpoint, save_checkpoint
from muc_ros.encoder.smplerx.config import SIZES, SmplerXSize, get_size
from muc_ros.encoder.smplerx.model import SmplerX, SmplerXOutput, build_model

__all__ = [
    "CheckpointError",
    "LoadReport",
    "SIZES",
    "SmplerX",
    "SmplerXOutput",
    "SmplerXSize",
    "build_model",
    "get_size",
    "load_checkpoint",
    "save_checkpoint",
]
