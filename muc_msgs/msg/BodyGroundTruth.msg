# The true body of a synthetic (or annotated) frame, in the world and in every camera's frame.

std_msgs/Header header                  # stamp: the frame's stamp; frame_id: the world frame
SmplxParams world_params                # body in the world frame (rad, metres)
string[] camera_ids                     # one entry per camera
SmplxParams[] camera_params             # body in each camera's optical frame, same order
geometry_msgs/Pose[] camera_poses       # each camera's optical frame in the world (world_T_camera)
