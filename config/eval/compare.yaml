# The whole comparison of issue 6 in one command (paper Section III-C: the ablations and the LSTM):
#   motion-synth compare config/eval/compare.yaml          (or: bash benchmarks/eval_compare.sh)
# Every model kind is trained once per seed with `motion-synth train` on the same data and splits,
# then all checkpoints and the baselines are evaluated together and reported (mean ± std over seeds).
# Sized for < 2 hours on 2 CPU cores: 4 kinds x 3 seeds x 2250 steps (the GANs with the default model's
# schedule at half length: 1500 warm-up steps, then adversarial), 2 trainings at once. Measured here
# (results/compare, 2026-12-13): 490-1070 s per training, 80 min of wall time for all 12 (the first
# 40 min beside a CI run on the same 2 cores), evaluation 1 min. The realism evaluation (issue 9, the
# `realism` block of default.yaml) adds about 20 s per evaluated run (shipped GAN: 19-22 s, zero-velocity 12 s,
# measured on these 2 cores at a load of 14), i.e. about 5 min for the 14 runs; `evaluation.set` can trim it
# (realism.seconds=[10]: ~5 s per run; realism.matrix_seconds=[]; realism.enabled=false).
out: results/compare
data: config/data/pybullet.yaml
seeds: [0, 1, 2]
jobs: 2                            # trainings at once: one per core (each uses 1 thread)
train_set:                         # applied to every training run
  training.num_threads: 1
  training.sample_every: 0
  training.checkpoint_every: 750
models:                            # group name (as the report knows it) -> training config + overrides
  attention_wgan_gp:
    config: config/train/attention_wgan_gp.yaml
    set: {training.steps: 2250, training.warmup_steps: 1500}
  wgan_gp:
    config: config/train/wgan_gp_no_attention.yaml
    set: {training.steps: 2250, training.warmup_steps: 1500}
  attention_wgan_gp_no_skel_blend:
    config: config/train/attention_wgan_gp_no_skel_blend.yaml
    set: {training.steps: 2250, training.warmup_steps: 1500}
  lstm:
    config: config/train/lstm.yaml
    set: {training.steps: 2250}
checkpoints: [default=default]     # also evaluate the shipped model as it is (its own group)
baselines: [zero_velocity]
evaluation:
  config: config/eval/default.yaml
  set: {}
report:
  title: 'Comparison: Attention WGAN-GP, ablations, LSTM and zero-velocity (3 seeds each)'
