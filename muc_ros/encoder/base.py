"""The one interface every single-view encoder backend implements (no rclpy)."""

from __future__ import annotations

import abc
from typing import Dict, List, Optional, Sequence

from muc_ros.geometry.types import ImageFrame, ViewEstimate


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

    def notes(self, camera_id: str) -> Dict[str, str]:
        """States worth showing in a camera's diagnostics (e.g. persons in view). Default: none."""
        return {}

    def close(self) -> None:
        """Release models and devices. Default: nothing to release."""

