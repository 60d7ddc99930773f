# One camera's single-view SMPL-X estimate of one person (output of an encoder node).

std_msgs/Header header         # stamp: the source image's stamp; frame_id: that camera's optical frame
string camera_id               # the camera's id (unique within a rig, e.g. "cam0")

SmplxParams params             # the body in this camera's optical frame (rad, metres)

# Encoder camera estimate: translation of the body in the encoder's virtual crop camera,
# (tx, ty, tz) in metres (SMPLer-X: focal 5000 px, principal point (96, 128) in the 192 x 256 crop,
# tz = k * sigmoid(g)). A zero vector when the encoder has none.
float32[3] camera_estimate

# Encoder tokens, row-major. task_tokens_shape is [num_tokens, token_dim] (SMPLer-X: [31, D]);
# hand_tokens_shape is [num_tokens, token_dim]. Empty arrays with an empty shape when absent.
float32[] task_tokens
uint32[] task_tokens_shape
float32[] hand_tokens
uint32[] hand_tokens_shape

# Boxes in source-image pixels: [x_min, y_min, x_max, y_max]. All zeros when unknown.
float32[4] body_box
float32[4] left_hand_box
float32[4] right_hand_box
float32[4] face_box

uint32 image_width             # source image width, pixels
uint32 image_height            # source image height, pixels

# Per-joint confidence in [0, 1] for the 55 SMPL-X joints (smplx order); empty when the encoder
# has none. 0 means "not estimated" (e.g. hands of a body-only encoder).
float32[] joint_confidence

string encoder_name            # e.g. "smplerx_b32", "landmarks", "simulated"
string encoder_version         # version of the encoder code and weights
