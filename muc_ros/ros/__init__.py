"""The ROS 2 edge: the only package that imports rclpy (nodes, node parameters, bringup).

The nodes' logic is plain Python in muc_ros.core (parameter specs, diagnostics, encoder and fusion
cores), tested without DDS; encoder_node, fusion_node, node_params, spin and bringup are the thin
rclpy adapters around it, convert / markers the message edge, bag_play / bag_record live bags.
"""
