# Evaluation settings of `motion-synth evaluate` (the built-in defaults; every key is optional).
# motion-synth evaluate --checkpoint default --baseline zero_velocity \
#     --data config/data/pybullet.yaml --config config/eval/default.yaml --out results/default
split: test                      # held-out split with ground truth (short-horizon metrics)
reference_splits: [test, val, train]  # per label, the first split holding it gives seeds + real reference
reference_windows_per_label: 64  # cap on real reference windows per label
rollout_windows: 3               # ground truth of K horizons (3 x 1 s >= the 70 frames of Fig. 2)
include_mirrored: false          # mirror-augmented windows are not real takes: left out
max_windows: 512                 # cap on held-out windows (a random subsample that keeps one of each label)
angle_curve_frames: 70           # Fig. 2: mean joint angle over 70 generated frames
horizons_ms: [80, 160, 320, 400, 560, 1000]  # angle error and MPJPE reported here
long_seconds: [1, 10, 30]        # autoregressive rollout lengths (bone error, energy, NPSS)
long_seeds_per_label: 2          # real seeds per label for the long rollouts and control accuracy
npss_frames: 30                  # NPSS on the final second of each rollout vs 1 s crops of real motion
recognizer_stride: 10            # frames between recogniser windows on generated motion
switch_before_s: 2.0             # label switch: seconds under the seed's label ...
switch_after_s: 4.0              # ... then seconds under another label
switch_targets_per_label: 2      # switches per source label
diversity_samples: 4             # samples per seed and label for diversity
diversity_windows: 32            # held-out seeds used for diversity
sample_label: null               # label of the stored sample for pose strips / GIFs (null: walk if present)
timing_calls: 20                 # predict calls timed (batch 1, median)
batch_size: 256                  # motions per predict call
seed: 0                          # every random choice and every noise generator derives from it
recognizer:                      # action recogniser trained on real training windows (see recognizer.py)
  window_frames: 30
  channels: 64
  dropout: 0.2
  steps: 1500                    # per network; 600 x 3 reached 0.74-0.78 on the held-out takes, this 0.95-1.0
  batch_size: 64
  learning_rate: 0.002
  weight_decay: 0.0001
  seed: 0
  still_fraction: 0.15
  noise_m: 0.01
  ensemble: 5
realism:                         # the served path (Synthesizer.next_horizon) against real frames (docs/evaluation.md)
  enabled: true
  seconds: [10, 60]              # rollout lengths; each is measured on its last half (shorter = prefix of longest)
  switch_from: [walk, run, punch, dance_a]  # switch sources (those the data has); all = the L x L matrix
  switch_seconds: null           # lengths of the rollouts switched from switch_from (null: seconds)
  matrix_seconds: [10]           # the rest of the L x L switch matrix (every other source) at these lengths; [] off
  switch_lead_s: 2.0             # seconds under the source label (from its stored seed) before set_label
  synthesizer_options: {}        # keyword options of Synthesizer(...) for the served rows (run-time guards)
  variants:                      # extra rows: name -> options over synthesizer_options
    bare: {motion_matching: false}   # the network alone, run-time guards off (the paper-comparable rows)
  recognizer_stride: 10          # frames between recogniser windows on the last half
  targets:                       # issue 9's pass bounds: quantity -> [low, high] (null: unbounded)
    pose_mm: [null, 60]
    speed_ratio: [0.8, 1.2]
    pelvis_ratio: [0.9, 1.1]
    seam_ratio: [0.8, 1.2]
    recognizer_ratio: [0.9, null]
