# One SMPL-X body fused from several uncalibrated views (output of the fusion node).

std_msgs/Header header         # stamp: the synchronised set's stamp (the reference view's stamp when
                               # it is in the set, else the newest stamp of the set);
                               # frame_id: the reference camera's optical frame
SmplxParams params             # fused body in the reference camera's optical frame (rad, metres)

string reference_camera_id     # camera whose frame the body is expressed in
string[] camera_ids            # views used, in the order of the weight rows below
builtin_interfaces/Time[] view_stamps   # stamp of each used view, same order as camera_ids

# Joint Reweighting Network weights, row-major (num_views, num_weight_joints), each column sums
# to 1 over views. Joints: 21 body joints, then 15 left-hand, 15 right-hand, then jaw (52).
uint32 num_weight_joints
float32[] joint_weights

# Surface Reweighting Network weights, row-major (num_views, len(params.betas)) and
# (num_views, len(params.expression)); each column sums to 1 over views.
float32[] betas_weights
float32[] expression_weights

string fusion_mode             # e.g. "jrn+srn", "jrn", "average"
float32 latency_ms             # fusion compute time for this set, milliseconds
