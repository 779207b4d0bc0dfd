# The whole comparison of issue 6 in one command (paper Section III-C: the ablations and the LSTM):
#   motion-synth compare config/eval/compare.yaml          (or: bash benchmarks/eval_compare.sh)
# Every model kind is trained once per seed with `motion-synth train` on the same data and splits,
# then all checkpoints and the baselines are evaluated together and reported (mean ± std over seeds).
# 6 kinds x 3 seeds: the GANs with the default model's schedule at half length (2250 steps: 1500 warm-up
# steps, then adversarial), the LSTM 2250 steps, siMLPe 3000 steps; 2 trainings at once. Measured here
# (results/compare, 2026-12-24, the shipped recipe with levers J + N, on the mirror-fixed data): siMLPe
# 113-167 s, GANs 436-666 s, LSTM 797-953 s per training, 84 min of wall time for the 18 (beside
# lighter work); evaluation of the 20 runs (realism included) 10 min.
# `evaluation.set` can trim the realism evaluation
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
  simlpe:                          # siMLPe (Guo et al. 2023) with its own recipe (3000 cheap steps)
    config: config/train/simlpe.yaml
  simlpe_wgan_gp:                  # the GAN recipe above with the siMLPe network as generator backbone
                                   # (its prior is model.simlpe.prior, 'last': the recipe's turn prior and
                                   # travel levers are the conv backbone's and do not apply; a warning says so)
    config: config/train/attention_wgan_gp.yaml
    set: {model.generator.backbone: simlpe, training.steps: 2250, training.warmup_steps: 1500}
checkpoints: [default=default]     # also evaluate the shipped model as it is (its own group)
baselines: [zero_velocity]
evaluation:
  config: config/eval/default.yaml
  set: {}
report:
  title: 'Comparison: Attention WGAN-GP, ablations, LSTM and zero-velocity (3 seeds each)'
