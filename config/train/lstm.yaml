# Baseline: single-layer LSTM (encoder, LSTM, decoder; Fragkiadaki et al. 2015) trained with MSE on its
# own frame-by-frame rollouts over 2 windows, residual (velocity) output, label input at every frame.
# motion-synth train config/train/lstm.yaml
data: ../data/pybullet.yaml
model:
  kind: lstm
  lstm: {hidden: 256, residual: true}
loss:
  skeleton: 0.0
  blend: 0.0
  reconstruction: 100.0
  velocity: 0.0              # plain MSE on positions, as in the paper's baseline
training:
  steps: 1000
  lr_generator_final: 1.0e-4
  batch_size: 64
  lr_generator: 1.0e-3
  betas: [0.9, 0.999]
