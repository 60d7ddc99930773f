"""Running the body layer on SmplxParams or on parameter tensors."""

from __future__ import annotations

from typing import Dict, Sequence

import torch

from muc_ros.geometry.types import SmplxParams, stack_params

def params_to_tensors(params: Sequence[SmplxParams], dtype: torch.dtype = torch.float32) -> Dict[str, torch.Tensor]:
    """Stack SmplxParams into body-layer keyword tensors (B, n)."""
    return {name: torch.as_tensor(value, dtype=dtype) for name, value in stack_params(params).items()}


def run_body(body_model, params: Sequence[SmplxParams]):
    """Body-layer output (BodyOutput) for a list of SmplxParams, batched, without gradients."""
    with torch.no_grad():
        return body_model(**params_to_tensors(params, body_model.dtype))
