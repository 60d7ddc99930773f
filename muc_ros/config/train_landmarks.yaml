# Training recipe of the fusion checkpoint for the "landmarks" encoder (muc_ros/data/fusion_landmarks.pt).
#   muc-ros train --config muc_ros/config/train_landmarks.yaml            (~6 min on 1 CPU core)
#   muc-ros train --config muc_ros/config/train_landmarks.yaml --resume   (continue from <output>/last.pt)
# The final checkpoint is <output>/fusion.pt; copy it to muc_ros/data/fusion_landmarks.pt to ship it.
#
# Views come from the landmark view model (muc_ros/sim/landmark_views.py): synthetic BlazePose
# landmarks, hand landmarks and face mesh with MediaPipe-like noise and misses, fitted by the
# backend's own estimator (body, hands, jaw + expression), so the tokens are exactly the ones the
# backend publishes (task 31 x 16, hands 2 x 16; token layout 2: hands and face carry found /
# residual / inside / estimated).
seed: 0
output: runs/fusion_landmarks_v2   # v2: hands and face estimated (the v1 cache has other tokens)
threads: 1                   # torch threads (shared 2-core machine)
body_model_path: null        # null: the embedded model; or a folder / SMPLX_NEUTRAL.npz

data:
  source: simulator
  view_model: landmarks      # simulated | landmarks
  train_samples: 6000        # independent multi-view samples (random body, shape, rig)
  val_samples: 500
  num_cameras: 4             # views per sample; each batch keeps a random subset of 1..4
  seed: 1                    # validation uses seed + 1000
  cache: runs/fusion_landmarks_v2/data
  noise: {}                  # LandmarkNoise overrides (muc_ros/sim/landmark_views.py), e.g. {gross_prob: 0.1}

model:
  task_tokens: [31, 16]      # the landmarks encoder's token shapes (muc_ros/encoder/landmarks/tokens.py)
  hand_tokens: [2, 16]
  jrn_hidden: 128
  srn_map_size: 32
  srn_channels: [32, 64, 128]

jrn:
  epochs: 10
  batch_size: 128
  lr: 1.0e-3
  loss_weights: {smplx: 1.0, joint2d: 1.0, jrn: 0.1}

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
