# The pybullet data plus time-warped copies of the train clips (issue 9 lever E: tempos the data
# lacks, played 0.8x and 1.2x as fast); bodies are scaled at training time (training.body_scale).
sources: [pybullet]
fps: 30
seed_frames: 30
future_frames: 30
rollout_windows: 2
stride: 1
wrap_cyclic: true
pad_short: true
mirror_splits: [train]
mirror_labels: {turn_left: turn_right, turn_right: turn_left}
time_warp: [0.8, 1.2]      # train clips also played 0.8x and 1.2x as fast
split:
  seed: 0
  val_fraction: 0.15
  test_fraction: 0.15
  gap_frames: 30
  held_out_takes:
    val: [turn_left1]
    test: [0walk_forward, turn_right1]
