# SMPL-X parameters of one body.
#
# Every rotation is an axis-angle vector in radians: direction = rotation axis, norm = angle.
# Rotations and translation are expressed in the frame named by the header of the message that
# carries this one (a camera's optical frame: x right, y down, z forward, REP 103).
# Joint order follows the SMPL-X kinematic tree (smplx library order).
#
# Hand poses are the full per-joint rotations relative to the template's flat hand (what the
# smplx library calls flat_hand_mean=True). An encoder that predicts offsets from the model's mean
# hand pose (SMPLer-X does) adds hands_mean before publishing, so every producer means the same.

float32[3] global_orient       # root (pelvis) orientation, axis-angle, rad
float32[63] body_pose          # 21 body joints x 3 (left_hip ... right_wrist), axis-angle, rad
float32[45] left_hand_pose     # 15 left-hand joints x 3 (index1 ... thumb3), axis-angle, rad
float32[45] right_hand_pose    # 15 right-hand joints x 3 (index1 ... thumb3), axis-angle, rad
float32[3] jaw_pose            # axis-angle, rad
float32[3] leye_pose           # left eye, axis-angle, rad
float32[3] reye_pose           # right eye, axis-angle, rad
float32[] betas                # shape coefficients, unitless; length 10 by default, at most 300
float32[] expression           # expression coefficients, unitless; length 10 by default, at most 100
float32[3] transl              # root translation (smplx `transl`), metres
