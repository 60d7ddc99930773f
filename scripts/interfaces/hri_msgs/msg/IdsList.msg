# A list of ROS4HRI ids (REP-155), e.g. the bodies currently tracked, on /humans/bodies/tracked
# (field layout of hri_msgs/msg/IdsList)
std_msgs/Header header
string[] ids
