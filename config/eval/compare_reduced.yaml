# A REDUCED comparison: 3 seeds per model kind, 400 training steps each (config/eval/compare.yaml trains
# 3 seeds x 2250; its report is the committed one, results/compare). Its time was not measured at this
# revision; compare.json in its output records it. Not committed.
#   motion-synth compare config/eval/compare_reduced.yaml
# Its numbers show the pipeline and early-training behaviour, not what fully trained models reach.
out: results/reduced
data: config/data/pybullet.yaml
seeds: [0, 1, 2]
jobs: 2                            # trainings at once: one per core (each uses 1 thread)
train_set:
  training.num_threads: 1
  training.sample_every: 0
  training.checkpoint_every: 1000
models:
  attention_wgan_gp:
    config: config/train/attention_wgan_gp.yaml
    set: {training.steps: 400, training.warmup_steps: 150}
  wgan_gp:
    config: config/train/wgan_gp_no_attention.yaml
    set: {training.steps: 400, training.warmup_steps: 150}
  attention_wgan_gp_no_skel_blend:
    config: config/train/attention_wgan_gp_no_skel_blend.yaml
    set: {training.steps: 400, training.warmup_steps: 150}
  lstm:
    config: config/train/lstm.yaml
    set: {training.steps: 400}
checkpoints: [default=default]     # also evaluate the shipped model as it is (its own group)
baselines: [zero_velocity]
evaluation:
  config: config/eval/default.yaml
  set: {}
report:
  title: 'REDUCED comparison (3 seeds x 400 training steps per model kind)'
  notes:
    - 'REDUCED RUN: every model was trained for only 400 steps (3 seeds each) on a shared 2-core machine; the full comparison is `motion-synth compare config/eval/compare.yaml` (3 seeds x 2250 steps, < 2 h on 2 cores). Read the verdicts as the state of short training, not as the final answer.'
