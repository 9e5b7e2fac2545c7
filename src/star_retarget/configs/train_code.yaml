# Decision 7 `code` preset: the released STaR code's recipe on the Decision 12 training set.
losses: code            # configs/losses_code.yaml: λ_con 0.01, λ_lp 40 (= 4 x 10), λ_tc 1, λ_j 1, twist 10
epochs: 50
batch_size: 16
window_frames: 60
lr: 0.001
betas: [0.5, 0.999]
lr_milestones: [30]     # epochs; MultiStepLR, gamma 0.1
lr_gamma: 0.1
grad_clip: 25.0
self_prob: 0.5          # B := A with this probability (the code's implicit L_rec)
seed: 42
model:                  # Decision 3: 376,224 trainable parameters
  token_channels: 64
  hidden_channels: 64
  embed_channels: 32
  dropout: 0.2
