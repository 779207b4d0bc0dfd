# Ablation: the default model without the skeleton (eq. 9) and blend (eq. 10) losses.
# Bone re-projection at inference stays on, as in every model; --set predictor.reproject_bones=false
# shows the raw network. Everything else is the default recipe (config/train/attention_wgan_gp.yaml):
# the generator keys of lever I are stated here because the training defaults still carry the
# turn-prior recipe's (travel_input true, travel_gain 1), and those of levers J + N because the training
# defaults leave them off.
# motion-synth train config/train/attention_wgan_gp_no_skel_blend.yaml
data: ../data/pybullet.yaml
model:
  kind: gan
  generator: {prior: turn, travel_input: false, travel_gain: 0.5}
loss:
  skeleton: 0.0
  blend: 0.0
training: {recovery_fraction: 0.5, recovery_lift_m: 0.2, adversarial_real_seeds_only: true}
