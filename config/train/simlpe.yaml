# siMLPe (Guo et al., WACV 2023, "Back to MLP"): the orthonormal DCT over time of the seed window, a
# spatial FC layer, blocks of (temporal FC over the DCT coefficients + LayerNorm over channels +
# residual), a spatial FC layer, the inverse DCT, added to the last seed frame; all but the input layer
# start at ~0 (the zero-velocity baseline). 12 blocks, not the paper's 48, and lr 3e-3: with this
# budget (3000 steps, not the paper's 40k) and data, 12 blocks learnt faster (pilot, 300 steps each:
# 2-window training loss 0.28 m with 12 blocks at lr 3e-3, 0.32 at 1e-3, 0.34 with 48 blocks at 1e-3)
# and cost a quarter of the inference time. The label is concatenated to the DCT coefficients as extra
# features. Loss as in the paper: mean per-joint distance on positions + on frame-to-frame velocities
# (loss.distance euclidean), here over 2-window autoregressive rollouts like the other models.
# motion-synth train config/train/simlpe.yaml
data: ../data/pybullet.yaml
model:
  kind: simlpe
  simlpe: {hidden: 64, layers: 12, init_gain: 1.0e-8}
loss:
  skeleton: 0.0
  blend: 0.0
  distance: euclidean
  reconstruction: 1.0
  velocity: 1.0
training:
  steps: 3000
  batch_size: 64
  lr_generator: 3.0e-3
  lr_generator_final: 1.0e-5
  betas: [0.9, 0.999]
  rollout_windows: 2
  num_threads: 1
