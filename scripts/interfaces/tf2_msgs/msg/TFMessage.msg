# The transforms broadcast on /tf and /tf_static (field layout of tf2_msgs/msg/TFMessage)
geometry_msgs/TransformStamped[] transforms
