"""The one interface every single-view encoder backend implements (no rclpy)."""

from __future__ import annotations

import abc
from typing import Dict, List, Optional, Sequence

from muc_ros.types import ImageFrame, ViewEstimate


class EncoderUnavailable(RuntimeError):
    """The backend cannot start here (missing checkpoint, missing optional package, ...).

    The message says what to supply and where.
    """


class EncoderBackend(abc.ABC):
    """Image(s) in, ViewEstimate(s) out.

    Backends that share one model serve several cameras in one batched call. A frame whose image
    holds no person yields None (counted by the caller, never published).
    """

    #: short name published in ViewEstimate.encoder_name
    name: str = ""
    #: version of code + weights published in ViewEstimate.encoder_version
    version: str = ""

    @property
    @abc.abstractmethod
    def token_shapes(self) -> Dict[str, tuple]:
        """{'task_tokens': (T, D), 'hand_tokens': (H, Dh)}: what this backend's tokens look like."""

    @abc.abstractmethod
    def estimate(self, frames: Sequence[ImageFrame]) -> List[Optional[ViewEstimate]]:
        """One estimate (or None when no person is found) per frame, in the same order."""

    def close(self) -> None:
        """Release models and devices. Default: nothing to release."""


_REGISTRY: Dict[str, str] = {
    # backend name -> "module:ClassName", imported lazily so optional dependencies stay optional
    "simulated": "muc_ros.encoder.simulated:SimulatedEncoder",
    "smplerx": "muc_ros.encoder.smplerx_backend:SmplerXEncoder",
    "landmarks": "muc_ros.encoder.landmarks:LandmarkEncoder",
}


def backend_names() -> List[str]:
    return sorted(_REGISTRY)


def create_backend(name: str, **options) -> EncoderBackend:
    """Instantiate a backend by name; options are the backend's own keyword arguments."""
    import importlib

    if name not in _REGISTRY:
        raise ValueError(f"unknown encoder backend '{name}' (allowed: {', '.join(backend_names())})")
    module_name, class_name = _REGISTRY[name].split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(**options)
