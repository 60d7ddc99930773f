# Train the fusion on your own multi-view recordings (e.g. RICH or Human3.6M run through an encoder).
#   muc-ros train --config muc_ros/config/train_bags.yaml
# Each bag holds the encoders' muc_msgs/ViewEstimate topics (one per camera) and a
# muc_msgs/BodyGroundTruth topic; views are matched to the ground truth of the same header stamp.
# model.task_tokens / hand_tokens must be the token shapes your encoder publishes.
seed: 0
output: runs/fusion_bags
threads: 2
body_model_path: null        # the SMPL-X model your ground truth uses (folder or SMPLX_NEUTRAL.npz)

data:
  source: bags
  train_bags: [recordings/train_a.mcap, recordings/train_b.mcap]
  val_bags: [recordings/val.mcap]

model:
  task_tokens: [31, 32]
  hand_tokens: [2, 32]

jrn:
  epochs: 20                 # the paper's schedule
  batch_size: 64
  lr: 3.0e-5                 # the paper's learning rate
srn:
  epochs: 20
  batch_size: 32
  lr: 3.0e-5
