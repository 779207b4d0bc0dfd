# The shipped default model's recipe (motion_synth_node/pretrained/default.safetensors, since 2026-12-25):
# the Attention WGAN-GP recipe of attention_wgan_gp.yaml (the paper's model with issue 9's levers; the
# default before) with a generator small enough for issue 9's speed condition: tokens of 3 consecutive
# frames (frames_per_token: 3), 64 channels, temporal kernels of 3 and no self-attention (98,805
# parameters; attention_wgan_gp.yaml's 353,233), trained twice as long (9,000 steps, 6,000 of them
# warm-up), training seed 2. Against the LSTM baseline (benchmarks/issue9_fast_generator.md): 10.4-12.8x
# faster per 1 s horizon, held-out MPJPE ahead at every horizon for each of 3 training seeds; served, this
# seed meets every realism target in as many rows as the Attention WGAN-GP default it replaced or more.
# motion-synth train config/train/default.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {hidden: 64, layers: 2, kernel_size: 3, attention: false, noise_dim: 8, residual: true,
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
  steps: 9000                 # about 15 min on the shared 2-core machine
  warmup_steps: 6000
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
  seed: 2                     # of the three seeds measured, the one shipped (docs/MODEL_CARD.md)
  num_threads: 1              # 2 threads thrash when the 2 cores are shared (measured 15x slower)
  checkpoint_every: 250
  sample_every: 500
predictor:
  reproject_bones: true
