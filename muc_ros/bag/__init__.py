"""rosbag2 MCAP bags without ROS: read, write, message bytes <-> plain data (no rclpy), nothing else.

    typestore.py       rosbags type store: ROS 2 Jazzy + muc_msgs (installed share/ or source tree)
    convert.py         rosbags messages <-> muc_ros.geometry.types (and sensor_msgs Image / CameraInfo)
    io.py              BagReader / BagWriter: rosbag2 directory or single .mcap, atomic output
    zstd_level.py      rosbag2's zstd compression level for the mcap writer
    info.py            `muc-ros bag info` summary

Synthetic bags: muc_ros.sim.sim_bag; offline replay: muc_ros.core.replay; live play and record
(rclpy): muc_ros.ros.bag_play / bag_record; the commands: muc_ros.cli.
"""
