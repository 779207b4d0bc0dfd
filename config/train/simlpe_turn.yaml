# siMLPe with the 'turn' prior: config/train/simlpe.yaml, but the predicted displacements are added to
# the last seed pose carried rigidly along the seed's mean walk (root velocity in the heading frame and
# heading rate over the whole 1 s seed) instead of to the last seed pose held still. The held-out error
# is mostly where the root goes (at 1 s the root accounts for ~210 of siMLPe's 233 mm); this continuation
# alone puts the root within ~65 mm at 1 s on the held-out takes, and the network learns the rest
# (benchmarks/simlpe/options.md: beats the LSTM baseline at every horizon, about 19x faster).
# motion-synth train config/train/simlpe_turn.yaml
data: ../data/pybullet.yaml
model:
  kind: simlpe
  simlpe: {hidden: 64, layers: 12, init_gain: 1.0e-8, prior: turn}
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
