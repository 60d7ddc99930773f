"""The "landmarks" encoder backend: MediaPipe Holistic landmarks (pose, hands, face mesh) fitted to
SMPL-X (see backend.py)."""

from muc_ros.encoder.landmarks.backend import LandmarkEncoder

__all__ = ["LandmarkEncoder"]
