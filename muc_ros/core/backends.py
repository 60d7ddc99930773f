"""The encoder backends by name, for the encoder core, the node and replay (no rclpy)."""

from __future__ import annotations

from typing import Dict, List

from muc_ros.encoder.base import EncoderBackend

_REGISTRY: Dict[str, str] = {
    # backend name -> "module:ClassName", imported lazily so optional dependencies stay optional
    "simulated": "muc_ros.sim.encoder:SimulatedEncoder",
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
