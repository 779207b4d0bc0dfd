# The default model: Attention WGAN-GP (paper section II) with the lessons of DESIGN.md built in:
# canonical frame + dataset normalizer, residual generator conditioned on the label, MSE warm-up then a
# decaying reconstruction term, 2-window autoregressive rollouts, a cheap critic (n_critic 1, lr 4x,
# betas (0, 0.9)) with label projection, bone-length re-projection at inference. Since issue 9 two
# departures from the paper's form (config/train/attention_wgan_gp_paper.yaml keeps it): the generator's
# output is added to the seed's walk and turn carried on (prior: turn, docs/training.md), and the blend
# term pulls the first frame onto the constant-velocity continuation instead of onto the last seed frame
# (blend_form: velocity). Since 2026-12-22 (issue 9, lever I) the network does not see the seed's travel
# (travel_input: false) and the prior carries half of the seed's mean walk on (travel_gain: 0.5); the
# network renews the rest from the poses, so a long rollout's travel cannot build up. Held-out MPJPE
# 80 ms / 1 s: paper form 35.5 / 197 mm, turn prior 16.9 / 62.3 mm (attention_wgan_gp_turn.yaml), this
# 17.7 / 114 mm; bare 30 s energy ratio 0.79 / 2.99 / 1.09 (docs/model_history.md). Since 2026-12-23 (levers J + N)
# half the generator's rows learn to recover from a tipped or lifted seed, outside the critic's view: the
# bare 30 s rollouts stay in the energy band on a user's own capture too (benchmarks/issue9_adversarial.md).
# motion-synth train config/train/attention_wgan_gp.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {hidden: 128, layers: 2, kernel_size: 5, attention: true, noise_dim: 8, residual: true,
              prior: turn, travel_input: false, travel_gain: 0.5}
  critic: {hidden: 64, layers: 2, kernel_size: 5, attention: true, label_projection: true}
  classifier: {hidden: 64, layers: 2, kernel_size: 5}
loss:
  gp_weight: 10.0
  adversarial: 1.0
  skeleton: 10.0
  skeleton_form: length
  blend: 10.0
  blend_form: velocity
  class: 0.1
  reconstruction: 100.0
  reconstruction_final: 10.0
  reconstruction_decay_steps: 1000
  velocity: 1000.0            # velocity MSE: keeps frame-to-frame motion as smooth as real motion
training:
  steps: 4500                 # about 20 min on the shared 2-core machine
  warmup_steps: 3000
  batch_size: 64
  n_critic: 1
  n_generator: 1
  lr_generator: 1.0e-3
  lr_generator_final: 1.0e-4
  lr_critic: 8.0e-4
  lr_classifier: 1.0e-3
  betas: [0.0, 0.9]
  rollout_windows: 2
  recovery_fraction: 0.5      # lever J: half the generator rows start tipped (<= 45 deg) / lifted (<= 0.2 m)
  recovery_lift_m: 0.2        # ... and their future recovers onto the real motion
  adversarial_real_seeds_only: true   # lever N: those rows keep the supervised terms, not the critic's
  seed: 0
  num_threads: 1              # 2 threads thrash when the 2 cores are shared (measured 15x slower)
  checkpoint_every: 250
  sample_every: 500
predictor:
  reproject_bones: true
