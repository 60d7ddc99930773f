"""MUC fusion (no rclpy): JRN (per-joint view weights), SRN (betas / expression weights), mixing of
rotations (axis-angle or SO(3)), smoothing, the model and its checkpoints (model.py), and
FusionPipeline (pipeline.py), the entry point of the fusion node and of offline replay. Inference
only: training is muc_ros.train."""
