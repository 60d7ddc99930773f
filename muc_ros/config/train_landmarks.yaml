# Training recipe of the fusion checkpoint for the "landmarks" encoder (muc_ros/data/fusion_landmarks.pt).
#   muc-ros train --config muc_ros/config/train_landmarks.yaml            (~6 min on 1 CPU core)
#   muc-ros train --config muc_ros/config/train_landmarks.yaml --resume   (continue from <output>/last.pt)
# The final checkpoint is <output>/fusion.pt; copy it to muc_ros/data/fusion_landmarks.pt to ship it.
#
# Views come from two sources, both through the backend's own estimator (body, hand and face fits,
# tokens: task 31 x 16, hands 2 x 16, token layout 2), so the tokens are exactly the ones the
# backend publishes:
# - the landmark view model (muc_ros/sim/landmark_views.py): synthetic BlazePose landmarks, hand
#   landmarks and face mesh with MediaPipe-like noise, misses and hidden difficulty;
# - rendered images (muc_ros/sim/rendered_views.py): sequences of the embedded body with random
#   shapes, motion and rigs, rendered per camera and run through MediaPipe itself, so these views'
#   errors are a real network's (rendered_* below; ~35 CPU-s per sequence, cached per sequence).
seed: 0
output: runs/fusion_landmarks_v3   # v3: consensus cues, reweighting, rendered views
threads: 1                   # torch threads (shared 2-core machine)
body_model_path: null        # null: the embedded model; or a folder / SMPLX_NEUTRAL.npz

data:
  source: simulator
  view_model: landmarks      # simulated | landmarks
  train_samples: 6000        # independent multi-view samples (random body, shape, rig)
  val_samples: 500
  num_cameras: 4             # views per sample; each batch keeps a random subset of 1..4
  seed: 1                    # validation uses seed + 1000
  cache: runs/fusion_landmarks_v3/data
  rendered_sequences: 24     # 4 s at 10 fps, 4 cameras each: ~960 frames of MediaPipe views (seeds (1, k))
  rendered_seconds: 4.0
  rendered_fps: 10.0
  rendered_max_side: 480
  noise: {}                  # LandmarkNoise overrides (muc_ros/sim/landmark_views.py), e.g. {gross_prob: 0.1}

model:
  task_tokens: [31, 16]      # the landmarks encoder's token shapes (muc_ros/encoder/landmarks/tokens.py)
  hand_tokens: [2, 16]
  jrn_hidden: 128
  consensus: true            # the views' agreement as JRN cues, flips undone, outliers masked (fusion/consensus.py)
  robust_iterations: 3       # reweighting around the fused rotation, learnt residual scale per joint (fusion/jrn.py)
  srn_map_size: 32
  srn_channels: [32, 64, 128]

jrn:
  epochs: 10
  batch_size: 128
  lr: 1.0e-3
  # L_JRN (KL to the inverse-depth target) is off: on the simulator it cost the fused pose ~2 mm
  # (validation joint error 31.9 with it at weight 0.1, 29.8 without, both after 8 JRN epochs)
  loss_weights: {smplx: 1.0, joint2d: 1.0, jrn: 0.0}

# The landmark backend publishes neutral betas in every view (any convex combination of them is
# the same zero vector) and estimates expression only where it found the face. The SRN stage is
# skipped: its weights stay at their initial values, so the fused expression is an untrained
# convex mix of the views' expressions (views without a face contribute zeros; the SRN sees the
# view token, not whether a view found the face). See muc_ros/data/fusion_landmarks.md.
srn:
  epochs: 0
  batch_size: 64
  lr: 1.0e-3
  samples: 64
  loss_weights: {smplx: 1.0, surface: 1.0}
