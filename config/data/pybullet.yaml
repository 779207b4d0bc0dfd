# Prepared dataset from the humanoid DeepMimic clips shipped with pybullet
# (15 joints, 17 labels, about 34 s of motion). `motion-synth data prepare config/data/pybullet.yaml`
sources: [pybullet]        # files, folders, globs, or the word pybullet
labels: {}                 # take id (file stem) -> label, overriding the file-name rule
bvh_scale: null            # metres per BVH unit; null guesses from the skeleton size
rosbag_topic: null         # skeleton topic of rosbag2 sources; null: the only PoseArray/JointState one
fps: 30                    # every clip is resampled to this rate
seed_frames: 30            # 1 s of seed
future_frames: 30          # 1 s generated per step
rollout_windows: 2         # K: windows hold seed + K futures (multi-window rollout training)
stride: 1                  # frames between window starts
wrap_cyclic: true          # DeepMimic "Loop": wrap clips continue into their next cycle
pad_short: true            # kick/punch are shorter than a window: hold their first/last poses
mirror_splits: [train]     # left/right mirror augmentation
mirror_labels: {turn_left: turn_right, turn_right: turn_left}   # a mirrored left turn turns right
split:
  seed: 0
  val_fraction: 0.15
  test_fraction: 0.15
  gap_frames: 30
  # The clips are single takes of about 1-4 s, too short to cut by time, so
  # validation and test are whole held-out takes of the labels that have two:
  held_out_takes:
    val: [turn_left1]
    test: [0walk_forward, turn_right1]
