# Ablation: the default model without self-attention in the generator and the critic.
# Everything else is the default recipe (config/train/attention_wgan_gp.yaml): the generator keys of
# lever I are stated here because the training defaults still carry the turn-prior recipe's
# (travel_input true, travel_gain 1), and those of levers J + N because the training defaults leave them
# off; the loss and schedule defaults are the default recipe's.
# motion-synth train config/train/wgan_gp_no_attention.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {attention: false, prior: turn, travel_input: false, travel_gain: 0.5}
  critic: {attention: false}
training: {recovery_fraction: 0.5, recovery_lift_m: 0.2, adversarial_real_seeds_only: true}
