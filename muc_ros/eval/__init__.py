"""Evaluation (no rclpy): MPJPE / PA-MPJPE / PA-MPVPE (body, hands, face), the by-cameras table and
the fusion ablation, written as JSON, Markdown and PNG (`muc-ros eval`)."""
