"""Held-out test sets of the landmark encoder's views (`muc-ros eval --views landmarks|rendered`).

- landmarks: the landmark view model (sim/landmark_views.py): synthetic MediaPipe outputs with
  MediaPipe-like noise, fitted by the backend's own estimator;
- rendered: sequences of the embedded body rendered per camera and run through the real landmark
  encoder (sim/rendered_views.py), so the errors are MediaPipe's own.

Only samples in which every one of the first `cameras` views was found are kept (the evaluation
scores 1..cameras views of the same samples). Both are cached like the simulated test set.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Optional

if TYPE_CHECKING:  # torch stays out of `muc-ros eval --help`
    from muc_ros.fusion.data import FusionTensors

VIEW_SETS = ("simulated", "landmarks", "rendered")


def complete_samples(data: FusionTensors, cameras: int) -> FusionTensors:
    """The samples whose first `cameras` view slots are all valid."""
    keep = data["mask"][:, :cameras].all(1).nonzero().squeeze(1)
    return data.subset(keep)


def landmark_test_set(body_model, samples: int, cameras: int, seed: int, cache: Optional[str] = None,
                      progress: bool = False) -> FusionTensors:
    """`samples` landmark-view-model samples of `cameras` cameras, those with every view found."""
    from muc_ros.encoder.landmarks.tokens import token_shapes
    from muc_ros.fusion.data import FusionTensors, tensors_from_samples
    from muc_ros.sim.dataset import generate_samples
    from muc_ros.sim.landmark_views import LandmarkViewModel

    path = os.path.join(cache, f"test_landmarks_seed{seed}_n{samples}_v{cameras}.pt") if cache else None
    if path and os.path.isfile(path):
        data = FusionTensors.load(path)
    else:
        samples_iter = generate_samples(body_model, samples, cameras, seed, progress=progress,
                                        view_model=LandmarkViewModel(body_model))
        data = tensors_from_samples(samples_iter, body_model, cameras, token_shapes())
        if path:
            os.makedirs(cache, exist_ok=True)
            data.save(path)
    return complete_samples(data, cameras)


def rendered_test_set(body_model, sequences: int, cameras: int, seed: int, cache: Optional[str] = None,
                      progress: bool = False) -> FusionTensors:
    """Every frame of `sequences` rendered sequences (the training recipe's length, rate and image
    size) in which the landmark encoder found the person in all `cameras` views."""
    from muc_ros.encoder.landmarks.tokens import token_shapes
    from muc_ros.sim.rendered_views import DEFAULT_FPS, DEFAULT_SECONDS, rendered_tensors

    data = rendered_tensors(body_model, sequences, cameras, DEFAULT_SECONDS, DEFAULT_FPS, seed, token_shapes(),
                            cache=cache, progress=progress)
    out = complete_samples(data, cameras)
    if len(out) == 0:
        raise ValueError(f"rendered views: no frame of {sequences} sequences has all {cameras} views found")
    return out
