"""The encoder backends by name, for the encoder core, the node and replay (no rclpy)."""

from __future__ import annotations

from typing import Dict, List, Optional

from muc_ros.encoder.base import EncoderBackend

_REGISTRY: Dict[str, str] = {
    # backend name -> "module:ClassName", imported lazily so optional dependencies stay optional
    "simulated": "muc_ros.sim.encoder:SimulatedEncoder",
    "smplerx": "muc_ros.encoder.smplerx_backend:SmplerXEncoder",
    "landmarks": "muc_ros.encoder.landmarks:LandmarkEncoder",
}


# backend name -> "module:function" giving its token shapes where they are fixed (SMPLer-X's depend on
# the checkpoint's size, known once the backend has read it)
_TOKEN_SHAPES: Dict[str, str] = {
    "simulated": "muc_ros.sim.tokens:token_shapes",
    "landmarks": "muc_ros.encoder.landmarks.tokens:token_shapes",
}


def backend_names() -> List[str]:
    return sorted(_REGISTRY)


def backend_token_shapes(name: str) -> Optional[Dict[str, tuple]]:
    """{'task_tokens': (T, D), 'hand_tokens': (H, Dh)} that backend `name` always produces, None where
    they depend on its model file."""
    import importlib

    if name not in _TOKEN_SHAPES:
        return None
    module_name, function = _TOKEN_SHAPES[name].split(":")
    return getattr(importlib.import_module(module_name), function)()


def create_backend(name: str, **options) -> EncoderBackend:
    """Instantiate a backend by name; options are the backend's own keyword arguments."""
    import importlib

    if name not in _REGISTRY:
        raise ValueError(f"unknown encoder backend '{name}' (allowed: {', '.join(backend_names())})")
    module_name, class_name = _REGISTRY[name].split(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    return cls(**options)
