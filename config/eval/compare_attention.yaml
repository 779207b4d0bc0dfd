# The Attention WGAN-GP group of config/eval/compare.yaml alone (3 seeds, the default's schedule at half
# length), with the shipped default evaluated beside it: what benchmarks/issue9_compare_jn.md measured
# for the recipe of 2026-12-23 (levers J + N) (~30 min on 2 cores); its three runs were then reused in
# results/compare (the same config).
#   motion-synth compare config/eval/compare_attention.yaml
out: results/compare_attention
data: config/data/pybullet.yaml
seeds: [0, 1, 2]
jobs: 2
train_set:
  training.num_threads: 1
  training.sample_every: 0
  training.checkpoint_every: 750
models:
  attention_wgan_gp:
    config: config/train/attention_wgan_gp.yaml
    set: {training.steps: 2250, training.warmup_steps: 1500}
checkpoints: [default=default]
baselines: [zero_velocity]
evaluation:
  config: config/eval/default.yaml
  set: {}
report:
  title: 'The Attention WGAN-GP group of config/eval/compare.yaml with the recipe of 2026-12-23 (levers J + N), 3 seeds'
