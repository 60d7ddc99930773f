"""The "landmarks" encoder backend: MediaPipe BlazePose landmarks fitted to SMPL-X (see backend.py)."""

from muc_ros.encoder.landmarks.backend import LandmarkEncoder

__all__ = ["LandmarkEncoder"]
