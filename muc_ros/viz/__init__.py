"""Visualisation helpers without rclpy: RViz marker geometry and its CDR serialisation."""
