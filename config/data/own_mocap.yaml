# Template: a dataset from your own motion capture. Copy, point `sources` at your files, then
#   motion-synth data inspect ~/mocap            # check labels, units, skeleton
#   motion-synth data prepare my_mocap.yaml --out data/prepared/my_mocap
# All files must share one skeleton. Formats and conventions: docs/data.md.
sources:
  - ~/mocap                # folders (recursive), files, globs (~/mocap/**/*.bvh), rosbag2 folders
labels: {}                 # take id (file stem) -> label, where file names do not say the action
bvh_scale: null            # metres per BVH unit; null guesses (cm for a 170-unit skeleton)
rosbag_topic: null         # skeleton topic of rosbag2 sources; null: the only PoseArray/JointState one
fps: 30
seed_frames: 30
future_frames: 30
rollout_windows: 2
stride: 2                  # long recordings: every other frame is plenty
wrap_cyclic: true          # only clips marked cyclic (skeleton JSON "cyclic": true) wrap
pad_short: false           # real recordings are long enough; drop clips shorter than a window
mirror_splits: [train]
mirror_labels: {}         # label: label of its mirror image, e.g. {turn_left: turn_right}
split:
  seed: 0
  val_fraction: 0.15       # labels with one take are cut by time: train | gap | val | gap | test
  test_fraction: 0.15
  gap_frames: 30
  held_out_takes:          # or name whole takes (file stems) to hold out
    val: []
    test: []
