# The pybullet data with windows of seed + 4 futures, for longer-rollout training (issue 9 lever D:
# training.rollout_windows up to 4). `motion-synth train config/train/attention_wgan_gp.yaml --set data=...`
sources: [pybullet]
fps: 30
seed_frames: 30
future_frames: 30
rollout_windows: 4         # K: windows hold seed + 4 futures
stride: 1
wrap_cyclic: true
pad_short: true
mirror_splits: [train]
mirror_labels: {turn_left: turn_right, turn_right: turn_left}
split:
  seed: 0
  val_fraction: 0.15
  test_fraction: 0.15
  gap_frames: 30
  held_out_takes:
    val: [turn_left1]
    test: [0walk_forward, turn_right1]
