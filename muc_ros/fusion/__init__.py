"""MUC fusion (no rclpy): JRN (per-joint view weights), SRN (betas / expression weights), mixing of
rotations (axis-angle or SO(3)), losses, the model and its checkpoints, training, and
FusionPipeline (pipeline.py), the entry point of the fusion node and of offline replay."""
