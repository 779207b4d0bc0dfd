# The paper's form of the Attention WGAN-GP recipe: the default model until issue 9 (shipped until
# 2026-12-15), kept as a comparison row. The generator's output is added to the last seed frame (prior:
# last) and the blend term is eq. 10 as printed, ||x_T - z_0||^2 (blend_form: pose). Otherwise the same
# as config/train/attention_wgan_gp.yaml, with the lessons of DESIGN.md built in:
# canonical frame + dataset normalizer, residual generator conditioned on the label, MSE warm-up then a
# decaying reconstruction term, 2-window autoregressive rollouts, a cheap critic (n_critic 1, lr 4x,
# betas (0, 0.9)) with label projection, bone-length re-projection at inference.
# motion-synth train config/train/attention_wgan_gp_paper.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {hidden: 128, layers: 2, kernel_size: 5, attention: true, noise_dim: 8, residual: true,
              prior: last}
  critic: {hidden: 64, layers: 2, kernel_size: 5, attention: true, label_projection: true}
  classifier: {hidden: 64, layers: 2, kernel_size: 5}
loss:
  gp_weight: 10.0
  adversarial: 1.0
  skeleton: 10.0
  skeleton_form: length
  blend: 10.0
  blend_form: pose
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
