# The default recipe shipped from 2026-12-15 to 2026-12-22 (issue 9): Attention WGAN-GP with the turn prior
# (the seed's walk and turn carried on, all of it) and the network seeing the seed's travel. The best
# predictor at 1 s (held-out MPJPE 80 ms / 1 s: 16.9 / 62.3 mm), but its bare long rollouts run away
# (energy ratio 2.99 at 30 s). `git show b1ff4fa:motion_synth_node/pretrained/default.safetensors` is its
# model. attention_wgan_gp.yaml (the default now) adds travel_input: false and travel_gain: 0.5.
# motion-synth train config/train/attention_wgan_gp_turn.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {hidden: 128, layers: 2, kernel_size: 5, attention: true, noise_dim: 8, residual: true,
              prior: turn}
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
  seed: 0
  num_threads: 1              # 2 threads thrash when the 2 cores are shared (measured 15x slower)
  checkpoint_every: 250
  sample_every: 500
predictor:
  reproject_bones: true
