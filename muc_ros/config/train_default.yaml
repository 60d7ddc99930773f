# Training recipe of the shipped fusion checkpoint (muc_ros/data/fusion_default.pt).
#   muc-ros train --config muc_ros/config/train_default.yaml            (~17 min of CPU time on 2 cores; see the model card)
#   muc-ros train --config muc_ros/config/train_default.yaml --resume   (continue from <output>/last.pt)
# The final checkpoint is <output>/fusion.pt; copy it to muc_ros/data/fusion_default.pt to ship it.
seed: 0
output: runs/fusion_default
threads: 1                   # torch threads (2 shared cores: 1 thread is faster whenever anything else runs)
body_model_path: null        # null: the embedded model; or a folder / SMPLX_NEUTRAL.npz

data:
  source: simulator          # simulator | bags (see muc_ros/config/train_bags.yaml)
  train_samples: 5000        # independent multi-view samples (random body, shape, rig)
  val_samples: 300
  num_cameras: 6             # views per sample; each batch keeps a random subset of 1..6
  seed: 1                    # training seed; validation uses seed + 1000; `muc-ros eval` uses 777
  cache: runs/fusion_default/data   # simulated tensors are cached here, one file per view model version, noise, tokens and body model
  noise: {}                  # NoiseModel overrides (muc_ros/sim/noise.py), e.g. {gross_prob: 0.1}

model:
  task_tokens: [31, 32]      # must match the encoder (the simulated one: 31 x 32, hands 2 x 32)
  hand_tokens: [2, 32]
  jrn_hidden: 128
  consensus: true            # the views' agreement as JRN cues, flips undone, outliers masked (fusion/consensus.py)
  robust_iterations: 3       # reweighting around the fused rotation, learnt residual scale per joint (fusion/jrn.py)
  srn_map_size: 32
  srn_channels: [16, 32, 64]   # U-Net widths: ~1.2 M SRN parameters, a few ms per view on a CPU
  srn_hidden: 512

# lr: the paper fine-tunes with 3e-5 next to a pretrained encoder. Here both networks start from
# scratch on CPU with a 30-minute budget, so the shipped recipe uses 1e-3 (3e-5 needs ~30x more
# steps to reach the same loss). The code's default stays the paper's 3e-5.
jrn:
  epochs: 15
  batch_size: 128
  lr: 1.0e-3
  # L_JRN (KL to the inverse-depth target) is off: on the simulator it cost the fused pose ~2 mm
  # (validation joint error 31.9 with it at weight 0.1, 29.8 without, both after 8 JRN epochs)
  loss_weights: {smplx: 1.0, joint2d: 1.0, jrn: 0.0}

srn:
  epochs: 5
  batch_size: 64
  lr: 1.0e-3
  samples: 3000              # training samples whose UV maps are precomputed for the SRN stage
  loss_weights: {smplx: 1.0, surface: 1.0}
