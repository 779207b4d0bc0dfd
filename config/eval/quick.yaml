# A fast evaluation for smoke tests and CI (seconds, not minutes); numbers are noisy.
# motion-synth evaluate --baseline zero_velocity --data config/data/pybullet.yaml \
#     --config config/eval/quick.yaml --out out/eval_quick
max_windows: 32
long_seconds: [1, 3]
long_seeds_per_label: 1
switch_before_s: 1.0
switch_after_s: 2.0
switch_targets_per_label: 1
diversity_samples: 2
diversity_windows: 4
timing_calls: 2
recognizer: {steps: 60, ensemble: 1}
# served rows only (variants: {} drops the default bare rows, for speed)
realism: {seconds: [4], switch_from: [walk], matrix_seconds: [], switch_lead_s: 1.0, recognizer_stride: 15,
          variants: {}}
