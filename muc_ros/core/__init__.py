"""The node cores without rclpy: parameter specs, diagnostics, encoder and fusion cores, offline replay."""
