# A long BVH capture of ONE label on another skeleton (20 joints once loaded, Mixamo-like names,
# centimetres, y-up, 60 fps): two takes of 90 s and 70 s made from the pybullet walking clips by
#   python benchmarks/own_mocap_capture.py --out data/own_mocap
# (see benchmarks/own_mocap.md). The shipped recipe unchanged, only the data differ:
#   motion-synth data prepare config/data/own_mocap_walk.yaml
#   motion-synth train config/train/attention_wgan_gp.yaml --set data=../data/own_mocap_walk.yaml
# Splits: walk_02 is held out whole as test; val is cut by time from walk_01 (train | gap | val).
sources:
  - ../../data/own_mocap
labels: {}
bvh_scale: 0.01            # the file is in centimetres (the guess would say so too)
rosbag_topic: null
fps: 30
seed_frames: 30
future_frames: 30
rollout_windows: 2
stride: 2
wrap_cyclic: true
pad_short: false
mirror_splits: [train]
split:
  seed: 0
  val_fraction: 0.15
  test_fraction: 0.15
  gap_frames: 30
  held_out_takes:
    val: []
    test: [walk_02]
