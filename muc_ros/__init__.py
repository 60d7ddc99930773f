"""muc_ros: one expressive SMPL-X body from several uncalibrated cameras (MUC, AAAI 2025)."""

__version__ = "0.1.0"
