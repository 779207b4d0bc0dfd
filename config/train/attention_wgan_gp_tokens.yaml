# The default recipe (attention_wgan_gp.yaml) with a faster generator: it reads the seed and writes the
# future in tokens of 3 consecutive frames (frames_per_token: 3) with temporal kernels of 3, so every
# convolution and the attention run over 10 steps instead of 30 (issue 9's speed condition; not shipped).
# Measured (benchmarks/issue9_tokens.md, 3 training seeds, the 74 held-out windows): MPJPE 80 / 160 / 320
# / 400 / 560 / 1000 ms 18.7 / 37.4 / 56.6 / 61.7 / 78.3 / 122 mm (3-seed mean; the default recipe 19.1 mm
# at 80 ms and 106 mm at 1 s, the LSTM baseline 20.9 / ... / 155), ahead of the LSTM at every horizon for
# each seed; 7.0-7.4x the LSTM's speed per 1 s horizon (the shipped model 5.2-5.4x in the same runs; batch
# 1, one thread, traced); bare 30 s energy ratio 0.92-1.09. Its served realism is not measured.
# motion-synth train config/train/attention_wgan_gp_tokens.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {hidden: 128, layers: 2, kernel_size: 3, attention: true, noise_dim: 8, residual: true,
              prior: turn, travel_input: false, travel_gain: 0.5, frames_per_token: 3}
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
