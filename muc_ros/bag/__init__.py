"""rosbag2 MCAP bags without ROS: read, write, synthetic recordings, offline replay (no rclpy).

    typestore.py       rosbags type store: ROS 2 Jazzy + muc_msgs (installed share/ or source tree)
    convert.py         rosbags messages <-> muc_ros.geometry.types (and sensor_msgs Image / CameraInfo)
    io.py              BagReader / BagWriter: rosbag2 directory or single .mcap, atomic output
    info.py            `muc-ros bag info` summary
    sim_bag.py         `muc-ros sim`: synthetic multi-view bags
    replay.py          `muc-ros replay`: the fusion node's core over a bag, bag time as the clock
    metrics.py         error table of replayed bodies against the bag's ground truth
    *_command.py       the CLI sub-commands (sim, replay, bag info|play|record)

Live play and record (rclpy) are in muc_ros.ros.bag_play / bag_record.
"""
