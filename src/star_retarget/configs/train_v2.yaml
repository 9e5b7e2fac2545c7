# star_v2: the `code` recipe (Decision 7) with a shape code that tells bodies apart and shape
# augmentation (issue: the network must see the target's build).
losses: code            # configs/losses_code.yaml: λ_con 0.01, λ_lp 40 (= 4 x 10), λ_tc 1, λ_j 1, twist 10
epochs: 75
batch_size: 16
window_frames: 60
lr: 0.001
betas: [0.5, 0.999]
lr_milestones: [50]     # epochs; MultiStepLR, gamma 0.1
lr_gamma: 0.1
grad_clip: 25.0
self_prob: 0.5          # B := A with this probability (the code's implicit L_rec)
seed: 42
augment_bodies: 24      # augmented bodies per seen character (data.build), drawn once, seeded
augment_prob: 0.75      # a cross pair's target is one of them with this probability
val_bodies: 2           # held-out augmented bodies per seen character, validation only
val_windows: 32
build_range:            # fractions of each part's radius, along the normals
  body: [-0.35, 0.35]   # one amount for the whole body
  torso: [-0.1, 0.2]    # added on the hips and spine
  jitter: 0.2           # per part, left and right alike
model:
  shape_encoder: descriptor   # data.build's 11 values; "pct" with shape_feature_dim 1024
  shape_feature_dim: 11
  token_channels: 64
  hidden_channels: 64
  embed_channels: 32
  dropout: 0.2
