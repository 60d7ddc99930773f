"""The ROS 2 edge: the only package that imports rclpy (nodes, node parameters, bringup).

Modules named *_core, params and diagnostics are plain Python (no rclpy) and hold the nodes'
logic, so it is tested without DDS; encoder_node, fusion_node, node_params, spin and bringup are
the thin rclpy adapters around them.
"""
